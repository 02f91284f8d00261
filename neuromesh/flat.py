"""The network as flat integer arrays indexed by global id: what the simulators and the mapper eat.

This is the single place where the human-facing description (prototypes, names, sign modes) is turned
into the integers Loihi stores (shifted thresholds, actual weights, child links), so the reference
simulator and the core compiler cannot disagree about what a parameter means.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import fixedpoint as fx
from .model.compartment import NOISE_OFF, NOISE_TARGETS, STACK_OUT, THR_MODES
from .model.dendrite import JOIN_OPS
from .network import TRACE_NAMES, Connection, Network

# rows of Flat.params, in the order the core kernel reads them
PARAM_ROWS = (
    "du",
    "dv",
    "vth",
    "bias",
    "refract",
    "vmin",
    "vmax",
    "thr_mode",
    "stack_out",
    "noise_target",
    "noise_exp",
    "noise_off",
    "join_op",
    "child_a",
    "child_b",
    "is_root",
)
P = {name: i for i, name in enumerate(PARAM_ROWS)}


@dataclass
class LearningSpec:
    """A learning connection's rules and traces in integer form."""

    conn: int  # index into Flat.connections
    rules: dict[str, np.ndarray]  # target 'w' | 'd' | 't' -> encoded product table (learning_rule.encode)
    t_epoch: int
    trace_decay: np.ndarray  # (5,) per-step decay in 1/65536 for x1 x2 y1 y2 y3
    trace_impulse: np.ndarray  # (5,) integer impulse
    trace_frac: np.ndarray  # (5,) fractional impulse in 1/128
    stochastic: bool


@dataclass(frozen=True)
class GroupSpan:
    name: str
    base: int
    n: int
    cx_per_neuron: int
    is_input: bool
    new_core: bool = False


@dataclass
class Flat:
    n: int
    seed: int
    groups: list[GroupSpan]
    params: np.ndarray  # (len(PARAM_ROWS), n) int64
    is_input: np.ndarray  # (n,) bool
    level: np.ndarray  # (n,) tree depth: leaves 0, parent = 1 + max(children)
    core_key: list  # per gid: settings that must be equal on one core (None for inputs)
    neuron_of: np.ndarray  # (n,) gid of the root of the tree the compartment belongs to
    # synapses, one entry per synapse id
    pre: np.ndarray
    post: np.ndarray
    w: np.ndarray  # mantissa
    w_act: np.ndarray
    delay: np.ndarray
    conn: np.ndarray  # connection index of each synapse
    connections: list[Connection]
    learning: list[LearningSpec]

    @property
    def n_syn(self) -> int:
        return len(self.pre)

    @property
    def max_delay(self) -> int:
        return int(self.delay.max()) if self.n_syn else 0


def flatten(net: Network) -> Flat:
    n = net.n_gids
    params = np.zeros((len(PARAM_ROWS), n), dtype=np.int64)
    params[P["child_a"]] = params[P["child_b"]] = -1
    is_input = np.zeros(n, bool)
    level = np.zeros(n, np.int64)
    neuron_of = np.arange(n, dtype=np.int64)
    core_key: list = [None] * n
    for g in net.groups.values():
        if g.is_input:
            is_input[g.base : g.base + g.n] = True
            continue
        order = g.neuron.order
        pos = {name: i for i, name in enumerate(order)}
        C = len(order)
        lev = {}
        for name in order:  # children first, so their levels are known
            j = g.neuron.joins.get(name)
            kids = [] if j is None else [c for c in (j.a, j.b) if c is not None]
            lev[name] = 1 + max(lev[c] for c in kids) if kids else 0
        for name in order:
            cx = g.neuron.compartments[name]
            gid = g.base + np.arange(g.n) * C + pos[name]
            j = g.neuron.joins.get(name)
            col = {
                "du": cx.du,
                "dv": cx.dv,
                "vth": fx.threshold(cx.vth),
                "bias": fx.bias(cx.bias, cx.bias_exp),
                "refract": cx.refract,
                "vmin": fx.vmin_of(cx.vmin_exp),
                "vmax": fx.vmax_of(cx.vmax_exp),
                "thr_mode": THR_MODES[cx.thr_mode],
                "stack_out": STACK_OUT[cx.stack_out],
                "noise_target": NOISE_OFF if cx.noise is None else NOISE_TARGETS[cx.noise.target],
                "noise_exp": 0 if cx.noise is None else cx.noise.exp,
                "noise_off": 0 if cx.noise is None else cx.noise.mant_offset,
                "join_op": 0 if j is None else JOIN_OPS[j.op],
                "is_root": int(name == g.neuron.root),
            }
            for k, v in col.items():
                params[P[k], gid] = v
            if j is not None:
                params[P["child_a"], gid] = gid - pos[name] + pos[j.a]
                if j.b is not None:
                    params[P["child_b"], gid] = gid - pos[name] + pos[j.b]
            level[gid] = lev[name]
            neuron_of[gid] = g.base + np.arange(g.n) * C + pos[g.neuron.root]
            for i in gid:
                core_key[i] = cx.core_key()

    conns = list(net.connections.values())
    pre = [net.pre_gids(c) for c in conns]
    post = [net.post_gids(c) for c in conns]
    learning = []
    for ci, c in enumerate(conns):
        if c.learning is not None:
            learning.append(_learning_spec(ci, c))
    cat = lambda xs: np.concatenate(xs).astype(np.int64) if xs else np.zeros(0, np.int64)  # noqa: E731
    return Flat(
        n=n,
        seed=net.seed,
        groups=[GroupSpan(g.name, g.base, g.n, g.cx_per_neuron, g.is_input, g.new_core) for g in net.groups.values()],
        params=params,
        is_input=is_input,
        level=level,
        core_key=core_key,
        neuron_of=neuron_of,
        pre=cat(pre),
        post=cat(post),
        w=cat([c.w for c in conns]),
        w_act=cat([c.w_act() for c in conns]),
        delay=cat([c.delay for c in conns]),
        conn=cat([np.full(len(c.pre), i) for i, c in enumerate(conns)]),
        connections=conns,
        learning=learning,
    )


def _learning_spec(ci: int, c: Connection) -> LearningSpec:
    from .model.learning_rule import encode

    lr = c.learning
    rules = lr.validate(f"connection {c.name!r}")
    traces = [getattr(lr, t) for t in TRACE_NAMES]
    return LearningSpec(
        conn=ci,
        rules={target: encode(r) for target, r in (("w", rules.dw), ("d", rules.dd), ("t", rules.dt)) if r is not None},
        t_epoch=lr.t_epoch,
        trace_decay=np.array([t.decay_fp for t in traces], np.int64),
        trace_impulse=np.array([t.impulse for t in traces], np.int64),
        trace_frac=np.array([t.impulse_frac for t in traces], np.int64),
        stochastic=lr.rounding == "stochastic",
    )
