"""The resource report: what a mapped network uses of each core, and where the cores run.

``resource_report(net, mapping, placement)`` returns plain data (JSON-ready) and ``format_report``
the same as a text table: totals; per core its groups, compartments, input axons, output axons and
synapse memory against the Loihi-1 limits (``mapping.limits``), with utilisation in percent; per
worker its cores and load. Input ports (the sensor gateway's entry points) are listed apart: they
are not chip cores.
"""

from __future__ import annotations

import numpy as np

from .mapping import Mapping
from .network import Network
from .placement import core_graph, envelopes


def _pct(used: int, limit: int) -> float:
    return round(100.0 * used / limit, 1)


def resource_report(net: Network, mapping: Mapping, placement=None) -> dict:
    """``placement``: worker of each chip core (None: everything on worker 0)."""
    lim = mapping.limits
    out_axons = mapping.out_axon_counts()
    worker = np.zeros(mapping.n_cores, np.int64) if placement is None else np.asarray(placement, np.int64)
    cores = []
    for c in range(mapping.n_cores):
        cx, ia, oa = len(mapping.cores_gids[c]), len(mapping.in_axons[c]), int(out_axons[c])
        bits = int(mapping.syn_bits[c])
        cores.append({
            "core": c,
            "worker": int(worker[c]),
            "groups": list(mapping.core_groups[c]) if c < len(mapping.core_groups) else [],
            "compartments": cx,
            "synapses": int(mapping.n_syn[c]),
            "input_axons": ia,
            "output_axons": oa,
            "synapse_bits": bits,
            "util_pct": {"compartments": _pct(cx, lim.max_cx), "input_axons": _pct(ia, lim.max_in_axons),
                         "output_axons": _pct(oa, lim.max_out_axons), "synapse_memory": _pct(bits, lim.max_syn_bits)},
        })  # fmt: skip
    ports = [
        {"port": p, "group": mapping.core_groups[p][0] if p < len(mapping.core_groups) else "",
         "neurons": len(mapping.cores_gids[p]), "output_axons": int(out_axons[p])}
        for p in range(mapping.n_cores, mapping.n_total)
    ]  # fmt: skip
    workers = []
    for w in range(int(worker.max()) + 1 if worker.size else 1):
        mine = [c for c in cores if c["worker"] == w]
        workers.append({
            "worker": w,
            "cores": [c["core"] for c in mine],
            "compartments": sum(c["compartments"] for c in mine),
            "synapses": sum(c["synapses"] for c in mine),
            "input_source": w == 0 and bool(ports),
        })  # fmt: skip
    return {
        "network": net.name,
        "compartments": int(sum(len(mapping.cores_gids[c]) for c in range(mapping.n_cores))),
        "input_neurons": int(sum(p["neurons"] for p in ports)),
        "synapses": int(net.n_synapses),
        "cores": mapping.n_cores,
        "limits": {
            "max_cx": lim.max_cx,
            "max_in_axons": lim.max_in_axons,
            "max_out_axons": lim.max_out_axons,
            "max_syn_bits": lim.max_syn_bits,
        },  # fmt: skip
        "per_core": cores,
        "ports": ports,
        "workers": workers,
        # what a placement costs on the mesh: docs/deploy.md (the input source on worker 0)
        "envelopes_per_step": envelopes(worker, core_graph(mapping), len(workers)),
    }


def core_ranges(xs: list[int]) -> str:
    """[0, 1, 2, 5] -> '0-2,5'."""
    out, i = [], 0
    while i < len(xs):
        j = i
        while j + 1 < len(xs) and xs[j + 1] == xs[j] + 1:
            j += 1
        out.append(str(xs[i]) if i == j else f"{xs[i]}-{xs[j]}")
        i = j + 1
    return ",".join(out)


def format_report(rep: dict) -> str:
    lim = rep["limits"]
    lines = [
        f"network {rep['network']!r}: {rep['compartments']} compartments, {rep['input_neurons']} input neurons, "
        f"{rep['synapses']} synapses on {rep['cores']} cores ({len(rep['workers'])} workers)",
        f"limits per core: {lim['max_cx']} compartments, {lim['max_in_axons']} input axons, "
        f"{lim['max_out_axons']} output axons, {lim['max_syn_bits']} synapse bits",
        "",
        f"{'core':>5} {'worker':>6} {'compartments':>17} {'input axons':>16} {'output axons':>16} "
        f"{'synapse memory':>22} {'synapses':>9}  groups",
    ]
    for c in rep["per_core"]:
        u = c["util_pct"]
        lines.append(
            f"{c['core']:>5} {c['worker']:>6} {c['compartments']:>9} {u['compartments']:>6.1f}% "
            f"{c['input_axons']:>8} {u['input_axons']:>6.1f}% {c['output_axons']:>8} {u['output_axons']:>6.1f}% "
            f"{c['synapse_bits']:>13} b {u['synapse_memory']:>5.1f}% {c['synapses']:>9}  {','.join(c['groups'])}"
        )
    if rep["ports"]:
        lines += ["", "input ports (gateway entry points, on worker 0):"]
        for p in rep["ports"]:
            lines.append(f"  port {p['port']}: group {p['group']!r}, {p['neurons']} neurons, "
                         f"{p['output_axons']} output axons")  # fmt: skip
    lines += ["", f"{'worker':>6} {'cores':>6} {'compartments':>13} {'synapses':>9}  core ids"]
    for w in rep["workers"]:
        lines.append(f"{w['worker']:>6} {len(w['cores']):>6} {w['compartments']:>13} {w['synapses']:>9}  "
                     f"{core_ranges(w['cores'])}{'  + input source' if w['input_source'] else ''}")  # fmt: skip
    if len(rep["workers"]) > 1:
        lines.append(f"{rep['envelopes_per_step']} envelopes a step between workers (one for each pair of workers "
                     "(from, to) that some actor waits on)")  # fmt: skip
    return "\n".join(lines)
