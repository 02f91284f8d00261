"""Describing a network: groups of compartment trees, spike inputs, connections, learning, probes.

The description is plain data (Brian2-style separation of model description from execution): it
validates at the moment it is written, names the group, field and value in every error, flattens to
global integer ids for the mapper and the simulators, and saves to one file (``neuromesh.netfile``)
that other processes and hosts load unchanged.

Global ids (gids): groups are laid out in creation order; neuron i of a group with C compartments
per neuron owns gids ``base + i*C + c`` where c is the compartment's position in the tree's
children-before-parents order (the root, which sends the spikes, is last). An input group of n
virtual neurons owns ``base .. base+n-1``. Synapse ids are laid out per connection the same way.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from .model import fixedpoint as fx
from .model.compartment import Compartment
from .model.dendrite import Neuron

MAX_DELAY = 62
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
CONNECTION_KINDS = ("dense", "sparse", "one_to_one", "edges")
PROBE_VARS = ("spikes", "u", "v", "w")


def _check_name(kind: str, name) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"{kind} name must match {_NAME.pattern} (no dots), got {name!r}")
    return name


@dataclass(frozen=True)
class Trace:
    """A learning trace: +impulse (+impulse_frac/128, stochastically) per spike, x <- x·exp(-1/tau) per step.

    7-bit unsigned, saturating at 127 (loihi-model.md §3.2). ``tau = inf`` never decays.
    """

    impulse: int = 0
    impulse_frac: int = 0
    tau: float = math.inf

    def validate(self, owner: str) -> None:
        if not (isinstance(self.impulse, int) and 0 <= self.impulse <= 127):
            raise ValueError(f"{owner}: impulse must be an integer in [0, 127], got {self.impulse!r}")
        if not (isinstance(self.impulse_frac, int) and 0 <= self.impulse_frac <= 127):
            raise ValueError(
                f"{owner}: impulse_frac must be an integer in [0, 127] (units of 1/128), got {self.impulse_frac!r}"
            )
        if not (isinstance(self.tau, int | float) and self.tau > 0 and not math.isnan(self.tau)):
            raise ValueError(f"{owner}: tau must be > 0 steps (inf = no decay), got {self.tau!r}")

    @property
    def decay_fp(self) -> int:
        """Per-step decay factor in 1/65536: fixed here, once, so every host computes identical traces."""
        return 65536 if math.isinf(self.tau) else int(round(65536 * math.exp(-1.0 / self.tau)))


TRACE_NAMES = ("x1", "x2", "y1", "y2", "y3")


@dataclass(frozen=True)
class Learning:
    """On-chip learning on a connection (loihi-model.md §3): rules in Loihi's sum-of-products grammar.

    ``rounding="floor"`` replaces stochastic rounding (of trace decay, impulse fractions and the
    learned variables) by truncation, which makes rules hand-checkable.
    """

    dw: str | None = None
    dd: str | None = None
    dt: str | None = None
    t_epoch: int = 1
    x1: Trace = Trace()
    x2: Trace = Trace()
    y1: Trace = Trace()
    y2: Trace = Trace()
    y3: Trace = Trace()
    rounding: str = "stochastic"

    def validate(self, owner: str):
        from .model.learning_rule import parse_rules

        if not (isinstance(self.t_epoch, int) and 1 <= self.t_epoch <= 63):
            raise ValueError(f"{owner}: t_epoch must be an integer in [1, 63], got {self.t_epoch!r}")
        if self.rounding not in ("stochastic", "floor"):
            raise ValueError(f"{owner}: rounding must be 'stochastic' or 'floor', got {self.rounding!r}")
        for t in TRACE_NAMES:
            getattr(self, t).validate(f"{owner}, trace {t}")
        if self.dw is None and self.dd is None and self.dt is None:
            raise ValueError(f"{owner}: learning needs at least one of dw, dd, dt")
        try:
            return parse_rules(dw=self.dw, dd=self.dd, dt=self.dt)
        except ValueError as e:
            raise ValueError(f"{owner}: {e}") from e

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("dw", "dd", "dt", "t_epoch", "rounding")}
        for t in TRACE_NAMES:
            tr = getattr(self, t)
            d[t] = {"impulse": tr.impulse, "impulse_frac": tr.impulse_frac, "tau": tr.tau}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Learning:
        d = dict(d)
        for t in TRACE_NAMES:
            d[t] = Trace(**d[t])
        return cls(**d)


@dataclass
class Group:
    name: str
    n: int
    neuron: Neuron | None  # None: an input group (virtual neurons whose spikes are injected)
    base: int = 0  # first gid
    new_core: bool = False  # the mapper starts the group on a core of its own (Network.group)

    @property
    def is_input(self) -> bool:
        return self.neuron is None

    @property
    def cx_per_neuron(self) -> int:
        return 1 if self.neuron is None else len(self.neuron.compartments)

    @property
    def n_gids(self) -> int:
        return self.n * self.cx_per_neuron

    def gids(self, compartment: str | None = None, ids=None) -> np.ndarray:
        """Gids of one compartment (default: the root) of the given neurons (default: all)."""
        ids = np.arange(self.n) if ids is None else as_int(f"group {self.name!r}", "neuron ids", ids)
        if ids.size and (ids.min() < 0 or ids.max() >= self.n):
            raise ValueError(f"group {self.name!r}: neuron ids must be in [0, {self.n}), got {ids.min()}..{ids.max()}")
        if self.neuron is None:
            if compartment is not None:
                raise ValueError(f"group {self.name!r} is an input group and has no compartment {compartment!r}")
            return self.base + ids
        try:
            c = self.neuron.index(self.neuron.root if compartment is None else compartment)
        except ValueError as e:
            raise ValueError(f"group {self.name!r}: {e}") from None
        return self.base + ids * self.cx_per_neuron + c


@dataclass
class Connection:
    name: str
    src: str
    dst: str
    dst_cx: str | None  # compartment of the target neurons; None = root
    pre: np.ndarray  # neuron index in src
    post: np.ndarray  # neuron index in dst
    w: np.ndarray  # weight mantissa
    delay: np.ndarray
    sign_mode: str = "exc"
    num_weight_bits: int = 8
    weight_exp: int = 0
    learning: Learning | None = None
    syn_base: int = 0  # first synapse id

    @property
    def sign_code(self) -> int:
        return fx.SIGN_MODES[self.sign_mode]

    def w_act(self, w=None) -> np.ndarray:
        return fx.actual_weight(
            np.asarray(self.w if w is None else w, dtype=np.int64),
            self.num_weight_bits,
            self.weight_exp,
            self.sign_code,
        )


@dataclass(frozen=True)
class Probe:
    """What to record: spikes, u or v of a group's compartment (all neurons or ``ids``), or the
    weights of a connection every ``every`` steps (var="w", target = connection name)."""

    target: str
    var: str = "spikes"
    compartment: str | None = None
    ids: tuple[int, ...] | None = None
    every: int = 1

    @property
    def name(self) -> str:
        where = self.target if self.compartment is None else f"{self.target}.{self.compartment}"
        return f"{where}:{self.var}"


@dataclass
class Network:
    name: str = "net"
    seed: int = 0
    groups: dict[str, Group] = field(default_factory=dict)
    connections: dict[str, Connection] = field(default_factory=dict)
    probes: list[Probe] = field(default_factory=list)
    _next_gid: int = 0
    _next_syn: int = 0

    def __post_init__(self) -> None:
        _check_name("network", self.name)  # it names the network in manifests, reports and errors
        # the seed keys every random draw (model/rng.py) and reaches the kernels as an int64
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or not 0 <= s < 2**63:
            raise ValueError(f"network {self.name!r}: seed must be an integer in [0, 2^63), got {s!r:.40}")
        self.seed = int(s)

    # ------------------------------------------------------------------ building
    def group(self, name: str, n: int, neuron: Neuron | Compartment, *, new_core: bool = False) -> str:
        """Add n neurons built from one prototype (a Compartment is a one-compartment neuron).

        ``new_core``: the mapper starts this group on a core of its own instead of filling the previous
        group's last core. Then the group's cores line up with another group's: SLAM's inverse-likelihood
        group (IOL) starts a core, so that IOL neuron k lies on the core that matches the likelihood core of
        neuron k, and a placement can keep each pair on one worker (docs/deploy.md)."""
        self._new_group_name(name)
        if not isinstance(new_core, bool):
            raise ValueError(f"group {name!r}: new_core must be True or False, got {new_core!r}")
        if isinstance(neuron, Compartment):
            neuron = Neuron.point(neuron)
        if not isinstance(neuron, Neuron):
            raise ValueError(f"group {name!r}: neuron must be a Neuron or Compartment, got {type(neuron).__name__}")
        self._check_count(name, n)
        for cname in neuron.compartments:
            _check_name(f"group {name!r} compartment", cname)
        neuron.validate(f"group {name!r}")
        return self._add_group(Group(name, n, neuron, new_core=new_core))

    def input(self, name: str, n: int) -> str:
        """Add n virtual input neurons whose spikes arrive from outside (the sensor gateway, a schedule)."""
        self._new_group_name(name)
        self._check_count(name, n)
        return self._add_group(Group(name, n, None))

    def connect(
        self,
        src: str,
        dst: str | tuple[str, str],
        *,
        w,
        kind: str = "dense",
        delay=0,
        pre=None,
        post=None,
        sign_mode: str = "exc",
        num_weight_bits: int = 8,
        weight_exp: int = 0,
        learning: Learning | None = None,
        name: str | None = None,
    ) -> str:
        """Connect the somas (or input neurons) of ``src`` to a compartment of ``dst``.

        kind: "dense" (w: (n_src, n_dst) matrix, every pair a synapse), "sparse" (the non-zero entries
        of such a matrix), "one_to_one" (w scalar or (n,)), "edges" (explicit ``pre``, ``post`` lists).
        ``delay`` is a scalar or has w's shape. ``dst`` is a group name or (group, compartment).
        """
        if name is None:
            name = f"{src}->{dst if isinstance(dst, str) else '.'.join(dst)}"
            name = name if name not in self.connections else f"{name}#{len(self.connections)}"
        if not isinstance(name, str) or not name.strip():
            raise ValueError(f"connection name must be a non-empty string, got {name!r}")
        where = f"connection {name!r}"
        if name in self.connections:
            raise ValueError(f"{where}: a connection of that name exists")
        dst_group, dst_cx = (dst, None) if isinstance(dst, str) else dst
        s, d = self._get_group(where, "src", src), self._get_group(where, "dst", dst_group)
        if d.is_input:
            raise ValueError(f"{where}: dst {dst_group!r} is an input group; inputs receive no synapses")
        if dst_cx is not None and dst_cx not in d.neuron.compartments:
            raise ValueError(f"{where}: dst group {dst_group!r} has no compartment {dst_cx!r}; has {d.neuron.order}")
        if kind not in CONNECTION_KINDS:
            raise ValueError(f"{where}: kind must be one of {CONNECTION_KINDS}, got {kind!r}")
        if sign_mode not in fx.SIGN_MODES:
            raise ValueError(f"{where}: sign_mode must be one of {sorted(fx.SIGN_MODES)}, got {sign_mode!r}")
        for field_name, value, lo, hi in (
            ("num_weight_bits", num_weight_bits, 0, 8),
            ("weight_exp", weight_exp, -8, 7),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
                raise ValueError(f"{where}: {field_name} must be an integer in [{lo}, {hi}], got {value!r}")
        pre_a, post_a, w_a, d_a = _edges(where, kind, s.n, d.n, w, delay, pre, post)
        _check_int_array(where, "w", w_a, *fx.WEIGHT_RANGE[fx.SIGN_MODES[sign_mode]], f"for sign_mode {sign_mode!r}")
        _check_int_array(where, "delay", d_a, 0, MAX_DELAY)
        if learning is not None:
            if not isinstance(learning, Learning):
                raise ValueError(f"{where}: learning must be a Learning, got {type(learning).__name__}")
            learning.validate(where)
        c = Connection(
            name,
            src,
            dst_group,
            dst_cx,
            pre_a,
            post_a,
            w_a,
            d_a,
            sign_mode,
            num_weight_bits,
            weight_exp,
            learning,
            self._next_syn,
        )
        self._next_syn += len(pre_a)
        self.connections[name] = c
        return name

    def probe(
        self, target: str, var: str = "spikes", *, compartment: str | None = None, ids=None, every: int = 1
    ) -> str:
        where = f"probe on {target!r}"
        if var not in PROBE_VARS:
            raise ValueError(f"{where}: var must be one of {PROBE_VARS}, got {var!r}")
        if not (isinstance(every, int) and every >= 1):
            raise ValueError(f"{where}: every must be a positive integer, got {every!r}")
        if var == "w":
            if target not in self.connections:
                raise ValueError(f"{where}: no connection named {target!r}")
            if compartment is not None:
                raise ValueError(f"{where}: a weight probe takes no compartment")
            n = len(self.connections[target].pre)
        else:
            g = self._get_group(where, "target", target)
            if g.is_input and var != "spikes":
                raise ValueError(f"{where}: input group {target!r} has only spikes")
            g.gids(compartment)  # validates the compartment
            n = g.n
        if ids is not None:
            ids = tuple(as_int(where, "ids", ids).ravel().tolist())
            bad = [i for i in ids if not 0 <= i < n]
            if bad:
                raise ValueError(f"{where}: ids must be in [0, {n}), got {bad[:5]}")
        p = Probe(target, var, compartment, ids, every)
        if p in self.probes:
            raise ValueError(f"{where}: probe {p.name} already exists")
        self.probes.append(p)
        return p.name

    # ------------------------------------------------------------------ queries
    @property
    def n_gids(self) -> int:
        return self._next_gid

    @property
    def n_synapses(self) -> int:
        return self._next_syn

    def pre_gids(self, c: Connection) -> np.ndarray:
        return self.groups[c.src].gids(None, c.pre)

    def post_gids(self, c: Connection) -> np.ndarray:
        return self.groups[c.dst].gids(c.dst_cx, c.post)

    def group_of_gid(self, gids) -> np.ndarray:
        bases = np.array([g.base for g in self.groups.values()])
        return np.searchsorted(bases, np.asarray(gids), side="right") - 1

    # ------------------------------------------------------------------ internals
    def _new_group_name(self, name: str) -> None:
        _check_name("group", name)
        if name in self.groups:
            raise ValueError(f"group {name!r} already exists")

    @staticmethod
    def _check_count(name: str, n) -> None:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"group {name!r}: n must be a positive integer, got {n!r}")

    def _add_group(self, g: Group) -> str:
        g.n = int(g.n)
        g.base = self._next_gid
        self._next_gid += g.n_gids
        self.groups[g.name] = g
        return g.name

    def _get_group(self, where: str, role: str, name: str) -> Group:
        if name not in self.groups:
            raise ValueError(f"{where}: {role} group {name!r} does not exist; have {sorted(self.groups)}")
        return self.groups[name]


def _check_int_array(where: str, field_name: str, a: np.ndarray, lo: int, hi: int, why: str = "") -> None:
    if a.size and (a.min() < lo or a.max() > hi):
        bad = a[(a < lo) | (a > hi)][0]
        raise ValueError(f"{where}: {field_name} must be in [{lo}, {hi}] {why}, got {int(bad)}".replace("  ", " "))


def as_int(where: str, field_name: str, x) -> np.ndarray:
    """``x`` as int64, refusing what would be silently truncated (1.5, NaN) or is not a number at all."""
    a = np.asarray(x)
    if a.dtype.kind == "f":
        if not np.all(np.isfinite(a)) or not np.all(a == np.round(a)):
            bad = a[~np.isfinite(a) | (a != np.round(a))][0]
            raise ValueError(f"{where}: {field_name} must hold integers, got {bad}")
    elif a.dtype.kind not in "iub":
        raise ValueError(f"{where}: {field_name} must be numeric, got dtype {a.dtype}")
    return a.astype(np.int64)  # a copy: a connection must not change when the caller reuses its array


def _edges(where: str, kind: str, n_src: int, n_dst: int, w, delay, pre, post):
    """Normalise every connection kind to explicit (pre, post, w, delay) int64 arrays."""
    w = as_int(where, "w", w)
    delay = as_int(where, "delay", delay)
    if kind in ("dense", "sparse"):
        if pre is not None or post is not None:
            raise ValueError(f"{where}: pre/post are only for kind='edges'")
        w = np.broadcast_to(w, (n_src, n_dst)) if w.ndim == 0 else w
        if w.shape != (n_src, n_dst):
            raise ValueError(f"{where}: w must have shape (n_src, n_dst) = {(n_src, n_dst)}, got {w.shape}")
        try:
            delay = np.broadcast_to(delay, w.shape)
        except ValueError:
            raise ValueError(f"{where}: delay must be a scalar or of shape {w.shape}, got {delay.shape}") from None
        mask = np.ones(w.shape, bool) if kind == "dense" else w != 0
        pre_a, post_a = np.nonzero(mask)
        return pre_a, post_a, w[mask], delay[mask]
    if kind == "one_to_one":
        if n_src != n_dst:
            raise ValueError(f"{where}: one_to_one needs equal group sizes, got {n_src} and {n_dst}")
        pre_a = post_a = np.arange(n_src)
    else:
        if pre is None or post is None:
            raise ValueError(f"{where}: kind='edges' needs pre and post")
        pre_a, post_a = as_int(where, "pre", pre).ravel(), as_int(where, "post", post).ravel()
        if pre_a.shape != post_a.shape:
            raise ValueError(f"{where}: pre and post must have equal length, got {pre_a.shape} and {post_a.shape}")
        _check_int_array(where, "pre", pre_a, 0, n_src - 1)
        _check_int_array(where, "post", post_a, 0, n_dst - 1)
    m = len(pre_a)
    try:
        w_a = np.broadcast_to(w, (m,)).copy()
        d_a = np.broadcast_to(delay, (m,)).copy()
    except ValueError:
        raise ValueError(f"{where}: w and delay must be scalars or have one entry per synapse ({m})") from None
    return pre_a.astype(np.int64), post_a.astype(np.int64), w_a, d_a
