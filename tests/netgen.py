"""Random networks for the property tests: every feature the engine has, in small sizes."""

from __future__ import annotations

import numpy as np

from neuromesh.inputs import SpikeSchedule
from neuromesh.model.compartment import Compartment, Noise
from neuromesh.model.dendrite import Join, Neuron
from neuromesh.network import Learning, Network, Trace

RULES = [
    "dw = 2^-2*x1*y0 - 2^-4*u1*w",
    "dw = 2^-4*x1*y0 - 2^-7*u2",
    "dw = 3*2^-3*y1*x0 - 2^-2*x1*y0",
    "dw = 2^-1*x1*y1*y0 - 2^-5*u0*(w + 2)",
    "dw = 2^-2*sgn(w - 40)*x0 + 2^-3*x2*y0",
    "dw = 2^-3*x1*y0*u1 + 2^-4*x2*y0*x0 - 2^-6*u2*y1*x0",  # dependencies that are factors too
]


def _cx(rng: np.random.Generator, forget: float = 0.0, **kw) -> Compartment:
    noise = None
    if rng.random() < 0.2:
        noise = Noise(
            target=str(rng.choice(["u", "v"])), exp=int(rng.integers(3, 10)), mant_offset=int(rng.integers(-1, 2))
        )
    args = dict(
        du=int(rng.choice([0, 1, 512, 1024, 2048, 4095, 4096])),
        dv=int(rng.choice([0, 1, 256, 1024, 4096])),
        vth=int(rng.integers(0, 60)),
        bias=int(rng.choice([0, 0, 0, rng.integers(-50, 50)])),
        bias_exp=int(rng.integers(0, 4)),
        refract=int(rng.integers(1, 5)),
        vmin_exp=int(rng.choice([23, 23, 12])),
        vmax_exp=int(rng.choice([7, 7, 1])),
        noise=noise,
    )
    if forget and rng.random() < forget:  # one that rests in one step (CoreBatch.lazym), some of them biased
        args.update(du=4096, dv=4096, bias=int(rng.choice([0, 0, rng.integers(-5, 6)])), refract=1, noise=None)
        if args["bias"] > 0 and rng.random() < 0.5:  # above threshold at rest: quiet only as an AND
            args.update(vth=0)
    args.update(kw)
    return Compartment(**args)


def _tree(rng: np.random.Generator, forget: float) -> Neuron:
    op = str(rng.choice(["ADD", "OR", "AND", "PASS", "BLOCK", "MIN", "MAX"]))
    a = _cx(rng, forget, thr_mode=str(rng.choice(["spike", "pass_v"])), stack_out=str(rng.choice(["v", "u"])))
    b = _cx(rng, forget, thr_mode=str(rng.choice(["spike", "pass_v"])))
    two = op in ("PASS", "BLOCK") or rng.random() < 0.5
    soma = _cx(rng, forget)
    if forget and rng.random() < forget / 2:  # a coincidence soma (transition, border cells): quiet only as an AND
        op, soma = "AND", _cx(rng, 1.0, bias=int(rng.integers(1, 6)), vth=0)
    comps = {"soma": soma, "a": a}
    if two:
        comps["b"] = b
        if rng.random() < 0.4:  # a deeper tree: b has its own child
            comps["bb"] = _cx(rng, forget, thr_mode="pass_v")
            return Neuron(comps | {}, {"soma": Join(op, "a", "b"), "b": Join("ADD", "bb")})
    return Neuron(comps, {"soma": Join(op, "a", "b" if two else None)})


def random_network(seed: int, learning: bool = True, neurons: int = 7,
                   forget: float = 0.0) -> tuple[Network, SpikeSchedule, int]:  # fmt: skip
    """(network, input schedule, steps) drawn from ``seed``; each group has 1 .. ``neurons`` - 1 neurons;
    ``forget``: the share of compartments drawn to rest in one step (0: as drawn, ~0.5 %); a third of them
    biased (resting at their bias when it is quiet: CoreBatch.rests_in_one_step)."""
    rng = np.random.default_rng(seed)
    net = Network(name=f"rand{seed}", seed=int(rng.integers(0, 2**31)))
    net.input("in", int(rng.integers(1, 6)))
    n_groups = int(rng.integers(1, 4))
    for gi in range(n_groups):
        proto = _tree(rng, forget) if rng.random() < 0.5 else _cx(rng, forget)
        net.group(f"g{gi}", int(rng.integers(1, neurons)), proto)
    names = [g for g in net.groups]
    targets = []
    for g in names[1:]:
        cx = list(net.groups[g].neuron.compartments)
        targets += [(g, c) for c in cx]
    t_epoch = int(rng.choice([1, 1, 2, 4]))  # core-wide on Loihi-1, so one per network keeps mapping legal
    n_conn = int(rng.integers(2, 7))
    for _ in range(n_conn):
        src = str(rng.choice(names))
        dst, dcx = targets[int(rng.integers(len(targets)))]
        n_src, n_dst = net.groups[src].n, net.groups[dst].n
        mode = str(rng.choice(["exc", "inh", "mixed"]))
        lo, hi = {"exc": (0, 255), "inh": (-256, 0), "mixed": (-256, 254)}[mode]
        kind = str(rng.choice(["dense", "sparse", "one_to_one", "edges"]))
        if kind == "one_to_one" and n_src != n_dst:
            kind = "edges"
        kw = {}
        if kind in ("dense", "sparse"):
            w = rng.integers(lo, hi + 1, (n_src, n_dst))
            if kind == "sparse":
                w[rng.random(w.shape) < 0.5] = 0
            d = rng.integers(0, 6, w.shape)
        elif kind == "one_to_one":
            w, d = rng.integers(lo, hi + 1, n_src), rng.integers(0, 6, n_src)
        else:
            m = int(rng.integers(1, 12))
            kw = dict(pre=rng.integers(0, n_src, m), post=rng.integers(0, n_dst, m))
            w, d = rng.integers(lo, hi + 1, m), rng.integers(0, 6, m)
        lrn = None
        if learning and mode == "exc" and rng.random() < 0.4:
            tr = lambda: Trace(int(rng.integers(0, 60)), int(rng.integers(0, 128)), float(rng.choice([2.0, 5.0, 20.0])))  # noqa: E731
            lrn = Learning(
                dw=str(rng.choice(RULES)),
                t_epoch=t_epoch,
                x1=tr(),
                x2=tr(),
                y1=tr(),
                y2=tr(),
                rounding=str(rng.choice(["stochastic", "floor"])),
            )
        net.connect(
            src,
            (dst, dcx),
            w=w,
            delay=d,
            kind=kind,
            sign_mode=mode,
            num_weight_bits=int(rng.choice([8, 8, 6, 3])),
            weight_exp=int(rng.integers(-3, 4)),
            learning=lrn,
            **kw,
        )
    steps = int(rng.integers(20, 60))
    sched = SpikeSchedule()
    k = int(rng.integers(5, 40))
    sched.add(net, "in", rng.integers(1, steps + 1, k), rng.integers(0, net.groups["in"].n, k))
    return net, sched, steps


def probe_everything(net: Network) -> None:
    for g in net.groups.values():
        net.probe(g.name, "spikes")
        if g.is_input:
            continue
        for c in g.neuron.compartments:
            net.probe(g.name, "u", compartment=c)
            net.probe(g.name, "v", compartment=c)
    for c in net.connections.values():
        if c.learning is not None:
            net.probe(c.name, "w")
