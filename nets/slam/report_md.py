"""``report.md``: the evaluation's tables (every number also in results.json) and figures, with the caveats."""

from __future__ import annotations

import math
from pathlib import Path

from neuromesh.energy import PAPER

from .report import BASELINES, LABELS, METHODS, PAPER_ERROR_DEG, SNN_METHODS, ReportConfig


def _f(x, fmt=".1f") -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, fmt)


def _pm(d: dict, fmt=".1f") -> str:
    if not d or d.get("n", 0) == 0:
        return "n/a"
    return _f(d["mean"], fmt) if d["n"] == 1 else f"{_f(d['mean'], fmt)} ± {_f(d['std'], fmt)}"


def si(x, unit: str) -> str:
    """3 significant digits with an SI prefix: 0.00123 W -> '1.23 mW'."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0:
        return f"0 {unit}"
    for f, p in ((1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"), (1e-12, "p")):
        if abs(x) >= f:
            return f"{x / f:.3g} {p}{unit}"
    return f"{x:.3g} {unit}"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out + [""]


def write_markdown(cfg: ReportConfig, data: dict, path: Path) -> None:
    S, ov, envs = data["summary"], data["overall"], cfg.envs
    n_seeds = cfg.seeds
    L: list[str] = []
    add = L.append
    add("# Evaluation: spiking 1-D SLAM (Tang, Shah & Michmizos, IROS 2019) against GMapping and references")
    add("")
    add(f"Environments {', '.join(envs)}; {n_seeds} seed(s) each (seeds 0-{n_seeds - 1}); {cfg.duration:g} s of "
        f"robot time per run, 1 ms per SNN step. Every method ran on the same simulated recording per "
        f"(environment, seed). Machine: {data['machine']['processor']} ({data['machine']['cpus']} CPUs), "
        f"{data['workers']} worker process(es), {data['wall_s']:.0f} s in all.")  # fmt: skip
    add("")
    add(f"**CPU energy method:** {data['cpu_energy']['description']}.")
    add("")
    add("Methods: " + "; ".join(f"**{LABELS[m]}** (`{m}`)" for m in METHODS) + ".")
    add("")

    add("## Heading error (paper Fig. 4)")
    add("")
    add("Mean over seeds ± standard deviation across seeds of each run's mean circular error |heading - truth| "
        "(deg). The paper's values are read off its Fig. 4 (5 runs of 120 s).")  # fmt: skip
    add("")
    rows = [[LABELS[m]] + [_pm(S[e].get(m, {}).get("heading_error_mean_deg")) for e in envs] for m in METHODS]
    rows.append(["paper: SNN (Fig. 4)"] + [_f(PAPER_ERROR_DEG.get(e, (math.nan,) * 2)[0]) for e in envs])
    rows.append(["paper: GMapping (Fig. 4)"] + [_f(PAPER_ERROR_DEG.get(e, (math.nan,) * 2)[1]) for e in envs])
    L += _table(["method"] + [f"env {e}" for e in envs], rows)
    for e in envs:
        add(f"![heading error, environment {e}](heading_env{e}.png)")
    add("")

    add("## Per environment: error, map, compute, energy")
    add("")
    add("Error: mean ± std across seeds of the run mean; *within-run std* is the spread of the error over time. "
        "Map IoU: 20 x 20 grid against the cells visible within the SNN's reach (the last level edge), every "
        "method's map restricted to that reach (known-map: the true map, rasterised). Compute: CPU seconds per "
        "robot-second on this machine (for the SNN: the emulator; its Loihi time is in the energy section). "
        "Energy per run and power: for the SNN the Loihi core-only estimate (a lower bound); for the baselines "
        "CPU energy by the method above.")  # fmt: skip
    add("")
    for e in envs:
        add(f"### Environment {e}")
        add("")
        rows = []
        for m in METHODS:
            s = S[e].get(m)
            if s is None:
                continue
            rows.append([LABELS[m], _pm(s["heading_error_mean_deg"]), _pm(s["heading_error_std_deg"]),
                         _pm(s["heading_error_final_deg"]), _pm(s["map_iou"], ".2f"),
                         _pm(s["cpu_s_per_robot_s"], ".3g"), si(s["energy_J"]["mean"], "J"),
                         si(s["power_W"]["mean"], "W"), "Loihi estimate" if m in SNN_METHODS else "CPU"])  # fmt: skip
        L += _table(["method", "error (deg)", "within-run std (deg)", "final error (deg)", "map IoU",
                     "CPU s / robot-s", "energy per run", "power", "energy from"], rows)  # fmt: skip

    add("## Maps (paper Fig. 3)")
    add("")
    add("Map IoU, mean ± std across seeds (the paper reports no map metric). GMapping maps out to the camera's "
        "range; its IoU against everything visible within that range is the last row.")  # fmt: skip
    add("")
    rows = []
    for m in METHODS:
        if m != "odometry":
            name = LABELS[m] + (" (given the true map)" if m == "known_map" else "")
            rows.append([name] + [_pm(S[e].get(m, {}).get("map_iou"), ".2f") for e in envs])
    rows.append(["GMapping-1D, full range"] + [_pm(S[e].get("gmapping", {}).get("map_iou_full_range"), ".2f")
                                               for e in envs])  # fmt: skip
    L += _table(["method"] + [f"env {e}" for e in envs], rows)
    add("![maps](maps.png)")
    add("")

    add("## Bayesian inference against the optimal product (paper Fig. 6)")
    add("")
    add("Per 0.2 s window with BI activity, the HD and OL spike counts around the HD bump are summarised as "
        "Gaussians N1, N2; their optimal product N3 (paper eqs. 3-4) is compared with the BI Gaussian. Mean over "
        "windows of |mean difference| and |std difference| (deg), mean ± std across seeds; the paper reports "
        "< 5 deg for both.")  # fmt: skip
    add("")
    rows = [[f"env {e}", _pm(S[e].get("snn", {}).get("bi_mean_diff_deg"), ".2f"),
             _pm(S[e].get("snn", {}).get("bi_std_diff_deg"), ".2f")] for e in envs]  # fmt: skip
    L += _table(["environment", "mean difference BI vs N3 (deg)", "std difference BI vs N3 (deg)"], rows)
    add("![Bayesian inference](bayes.png)")
    add("")

    add("## Energy and power (paper Fig. 7)")
    add("")
    add("All environments and seeds pooled. Dynamic power is energy over the robot's wall-clock time (the "
        "paper's definition: running minus idle). Energy per 120 s run = power x 120 s.")  # fmt: skip
    add("")
    rows = []
    for m in METHODS:
        if m not in ov:
            continue
        o = ov[m]
        src = "Loihi estimate, core-only" if m in SNN_METHODS else f"this CPU ({data['cpu_energy']['method']})"
        rows.append([LABELS[m], si(o["power_W"]["mean"], "W"), si(o["energy_J_per_paper_run"]["mean"], "J"),
                     _f(o["cpu_s_per_robot_s"]["mean"], ".3g"), src])  # fmt: skip
        if m == "snn":
            rows.append(["SNN on Loihi + fitted overhead", si(o["loihi_calibrated_power_W"]["mean"], "W"),
                         si(o["loihi_calibrated_energy_J_per_paper_run"]["mean"], "J"), "",
                         "core-only + per-step overhead fitted to the paper's 9 mW"])  # fmt: skip
    pe = data["paper"]["energy_J_per_120s"]
    rows.append(["paper: Loihi (measured)", si(PAPER["loihi_dynamic_W"], "W"), si(pe["loihi"], "J"),
                 "", f"idle {PAPER['loihi_idle_W']} W, running {PAPER['loihi_running_W']} W"])  # fmt: skip
    rows.append(["paper: GMapping (measured)", si(PAPER["cpu_dynamic_W"], "W"), si(pe["cpu"], "J"),
                 "", f"{PAPER['cpu']}: idle {PAPER['cpu_idle_W']} W, running {PAPER['cpu_running_W']} W"])  # fmt: skip
    L += _table(["method", "dynamic power", "energy per 120 s", "CPU s / robot-s", "source"], rows)
    r = data.get("power_ratio") or {}
    if r:
        add(f"GMapping-1D / SNN dynamic power: **{_f(r['gmapping_over_snn_core_only'], '.0f')}x** with the core-only "
            f"Loihi estimate, {_f(r['gmapping_over_snn_calibrated'], '.0f')}x with the fitted overhead; the paper "
            f"measured {_f(r['paper'], '.0f')}x.")  # fmt: skip
        add("")
    if "snn" in ov:
        add("### The Loihi estimate")
        add("")
        rows = []
        for e in envs:
            s = S[e].get("snn")
            if s is None:
                continue
            t = s["loihi_power_terms_W"]
            rows.append([f"env {e}"] + [si(t[k]["mean"], "W") for k in t]
                        + [si(s["power_W"]["mean"], "W"), si(s["loihi_time_per_step_s"]["mean"], "s"),
                           _f(s["loihi_busy_s_per_s"]["mean"], ".3g")])  # fmt: skip
        terms = list(next(iter(S[e]["snn"]["loihi_energy_terms_J"] for e in envs if "snn" in S[e])))
        L += _table(["SNN"] + [k.replace("_", " ") for k in terms] + ["total", "time per step", "Loihi s / robot-s"],
                    rows)  # fmt: skip
        res = next(S[e]["snn"]["resources"] for e in envs if "snn" in S[e])
        add(f"Network: {res['compartments']} compartments, {res['synapses']} synapses on {res['cores']} cores "
            f"(the paper: {PAPER['compartments']}, {PAPER['synapses']}, {PAPER['cores']} cores). The paper's Loihi "
            f"ran {PAPER['loihi_busy_s_per_s']} s per robot-second, I/O included.")  # fmt: skip
        add("")
        g = ov["snn"].get("loihi_by_group_J")
        if g:
            add("Core-only energy by sub-network (cores; a core shared by groups is listed under all of them), "
                "mean per run:")  # fmt: skip
            add("")
            L += _table(["cores of", "energy per run", "power"],
                        [[k, si(v, "J"), si(ov["snn"]["loihi_by_group_W"][k], "W")] for k, v in g.items()])  # fmt: skip
    add("![energy and power](energy.png)")
    add("")

    mz = data.get("maze")
    if mz is not None:
        add("## Double-T maze (paper Fig. 5)")
        add("")
        add(f"One SNN run (seed {mz['seed']}, {mz['robot_s']:.0f} s, {mz['places_visited']} place(s) visited): "
            f"heading error {_f(mz['heading_error_mean_deg'])} deg mean ({_f(mz['heading_error_std_deg'])} std); "
            f"2-D map IoU {_f(mz['map_iou'], '.2f')} against what the places can see within reach; Loihi "
            f"core-only estimate {si(mz['power_W'], 'W')}. The visual correction at a place waits for the "
            "place's first turn (its map): with one turn at each place and no revisit (the default) it "
            "never runs, and the heading is odometry's (docs/slam.md).")  # fmt: skip
        add("")
        add("![double-T maze](maze.png)")
        add("")

    add("## Caveats")
    add("")
    add("* **Loihi energy is a core-only lower bound**: Davies et al. 2018 Table 2 per-operation figures "
        "(pre-silicon SDF/SPICE at 0.75 V; 23.6 pJ is a *minimum*) times the emulator's event counters. Static "
        "power, the embedded x86 SNIPs that encode and decode, host I/O and board overheads are absent. The "
        "'fitted overhead' row adds a per-step energy chosen so that the paper's own network would cost its "
        "measured 9 mW: it is a one-point calibration, not a model.")  # fmt: skip
    add("* Loihi time per step is the busiest core's mean per-step work plus the barrier (Table 2): a lower "
        "bound on the mean of the per-step maximum.")  # fmt: skip
    add(f"* CPU energy: {data['cpu_energy']['description']}. The paper measured package power (running - idle) "
        "of the real GMapping (C++) on an i7-4850HQ; the baselines here are numpy ports on another CPU, so "
        "absolute CPU figures compare orders of magnitude, not watts.")  # fmt: skip
    add(
        "* The paper's error values are read off its Fig. 4 by eye; its environments are reconstructed "
        "(docs/environments.md), and its GMapping settings beyond resolution, beams and minimumScore unknown."
    )
    add("* SNN accuracy is that of the network in `nets/slam/net/` at the time of the run.")
    add("")
    add("Every number in these tables is in `results.json` (`summary`, `overall`, `runs`, `maze`).")
    path.write_text("\n".join(L) + "\n")


__all__ = ["write_markdown", "si", "BASELINES"]
