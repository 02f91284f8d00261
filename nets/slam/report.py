"""The evaluation: the paper's SNN-vs-GMapping comparison reproduced and extended (``neuromesh report``).

Every method runs on exactly the same simulated recording per (environment, seed):

  * ``snn``       - the spiking network with visual correction (the paper's method), emulated;
  * ``snn_novis`` - the same network without the BI -> HD correction (odometry through the attractor);
  * ``odometry``  - dead reckoning (lower bound);
  * ``histogram`` - grid Bayes filter with a learned polar map on the SNN's own discretisation;
  * ``known_map`` - the same filter given the true polar map (upper bound);
  * ``gmapping``  - GMapping-1D with the paper's simulation settings (0.1 m, 15 beams, minimumScore 10).

Scores (the same code for every method): circular heading error against ground truth; map IoU of the
20 x 20 grid over the 4 m x 4 m window around the place against the cells a robot there can see within the
SNN's reach (its last level edge), every method's map restricted to that reach; CPU time per robot-second;
energy: for the SNN the Loihi core-only estimate of ``neuromesh.energy`` (a lower bound), for the baselines
the CPU energy measured by ``CpuEnergyMeter`` (RAPL, or CPU time x a per-core figure; the method is
recorded). ``run_report(ReportConfig(...))`` runs it all (in a process pool), writes ``report.md``,
``results.json`` and the figures, and returns the results.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numba
import numpy as np

from neuromesh.arrays import unique
from neuromesh.energy import PAPER, RAPL_ROOT, CpuEnergyMeter, LoihiEnergyModel, energy_by_group
from neuromesh.jsonfile import write_json

from . import decode
from .baselines import heading_error, run_baseline
from .baselines.common import GRID_CELLS, GRID_EXTENT
from .net.params import SlamParams
from .run import check_duration
from .world.geometry import Environment, load_environment, rasterise
from .world.sim import SimConfig, simulate

SNN_METHODS = ("snn", "snn_novis")
BASELINES = ("odometry", "histogram", "known_map", "gmapping")
METHODS = SNN_METHODS + BASELINES
LABELS = {
    "snn": "SNN (visual correction)",
    "snn_novis": "SNN, no visual correction",
    "odometry": "odometry only",
    "histogram": "histogram filter (learned map)",
    "known_map": "known-map filter",
    "gmapping": "GMapping-1D",
}
# Fig. 4 of the paper, read off the figure (paper-and-baselines.md §2.3): mean heading error, deg
PAPER_ERROR_DEG = {"1": (8.0, 8.0), "2": (4.5, 1.5), "3": (10.0, 2.5), "4": (9.0, 1.5)}  # (SNN, GMapping)


@dataclass
class ReportConfig:
    out: Path
    seeds: int = 5
    envs: tuple[str, ...] = ("1", "2", "3", "4")
    duration: float = 120.0  # s of robot time per run
    jobs: int = 0  # worker processes; 0: one per CPU
    maze: bool = True
    maze_duration: float | None = None  # None: one turn at every place
    watts_per_core: float | None = None  # CPU fallback figure; None: the i7-4850HQ's TDP per core
    use_rapl: bool = True
    bin_s: float | None = None  # heading-error time bins for the figures; None: 0.5 s (0.1 s for short runs)
    methods: tuple[str, ...] = METHODS  # a subset, for quick looks (the tables leave the others out)
    rapl_root: str = RAPL_ROOT  # where RAPL's powercap tree is (tests point it at a fake one)
    rapl_idle_s: float = 5.0  # how long the idle package power is measured before the baselines (RAPL only)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.envs = tuple(str(e) for e in self.envs)
        if self.seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {self.seeds}")
        check_duration(self.duration)
        if self.maze_duration is not None:
            check_duration(self.maze_duration, what="maze_duration")
        if not self.envs:
            raise ValueError("no environments")
        for e in self.envs:
            load_environment(e)
        self.methods = tuple(self.methods)
        unknown = sorted(set(self.methods) - set(METHODS))
        if unknown or not self.methods:
            raise ValueError(f"unknown methods {unknown}; choose from {', '.join(METHODS)}")

    def meter_args(self, idle_W: float | None = None) -> dict:
        """CpuEnergyMeter arguments (plain data, for the worker processes)."""
        kw = dict(rapl_root=self.rapl_root, use_rapl=self.use_rapl, idle_W=idle_W)
        if self.watts_per_core is not None:
            kw["watts_per_core"] = self.watts_per_core
        return kw

    @property
    def baselines(self) -> tuple[str, ...]:
        return tuple(m for m in BASELINES if m in self.methods)

    @property
    def time_bin(self) -> float:
        return self.bin_s or (0.5 if self.duration >= 20 else 0.1)


# --- scoring helpers ---------------------------------------------------------------------------------------


def recording_for(env: str, seed: int, duration: float | None):
    return simulate(load_environment(env), SimConfig(duration=duration), seed=seed)


def true_profile(env: Environment, n_bins: int = 72, samples: int = 24) -> np.ndarray:
    """(n_places, n_bins) nearest obstacle per allocentric bin (bin m centred on m * 2pi/n): the map the
    known-map filter is given; +inf where nothing is in range."""
    w = 2 * np.pi / n_bins
    a = ((np.arange(n_bins)[:, None] + (np.arange(samples) + 0.5) / samples - 0.5) * w).ravel()
    return np.stack([env.polar_profile(k, a).reshape(n_bins, samples).min(axis=1) for k in range(len(env.places))])


def place_window(env: Environment, k: int) -> tuple[float, float, float, float]:
    x, y = env.places[k]
    h = GRID_EXTENT / 2
    return (x - h, y - h, x + h, y + h)


def place_truth(env: Environment, k: int, reach: float, n: int = GRID_CELLS, n_rays: int = 7200) -> np.ndarray:
    """(n, n) cells of the first hits seen from place k within ``reach``, on the 4 m window centred on it
    (the rule of ``Environment.visible_occupancy``, on the baselines' per-place window)."""
    angles = np.linspace(-np.pi, np.pi, n_rays, endpoint=False)
    origin = env.places[k]
    r = env.raycast(origin, angles)
    keep = np.isfinite(r) & (r <= reach)
    hits = origin + r[keep, None] * np.stack([np.cos(angles[keep]), np.sin(angles[keep])], axis=-1)
    return rasterise(hits, place_window(env, k), n)


def reach_mask(reach: float, n: int = GRID_CELLS, extent: float = GRID_EXTENT) -> np.ndarray:
    """Cells of the place-centred window whose centre lies within ``reach`` plus half a cell diagonal."""
    cell = extent / n
    c = -extent / 2 + (np.arange(n) + 0.5) * cell
    return np.hypot(c[None, :], c[:, None]) <= reach + cell / np.sqrt(2)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else float("nan")


def bin_series(t: np.ndarray, v: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean of the finite v in each [edges[i], edges[i+1]) bin (NaN where empty)."""
    ok = np.isfinite(v) & np.isfinite(t)
    idx = np.digitize(t[ok], edges) - 1
    good = (idx >= 0) & (idx < len(edges) - 1)
    s = np.bincount(idx[good], v[ok][good], minlength=len(edges) - 1)
    n = np.bincount(idx[good], minlength=len(edges) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def _error_stats(err_deg: np.ndarray) -> dict:
    e = err_deg[np.isfinite(err_deg)]
    if not e.size:
        return dict(heading_error_mean_deg=float("nan"), heading_error_std_deg=float("nan"),
                    heading_error_final_deg=float("nan"))  # fmt: skip
    return dict(heading_error_mean_deg=float(e.mean()), heading_error_std_deg=float(e.std()),
                heading_error_final_deg=float(e[-1]))  # fmt: skip


# --- jobs (run in worker processes; return plain picklable data) --------------------------------------------


def snn_job(env: str, seed: int, duration: float | None, visual: bool = True, place_points: bool = False) -> dict:
    """One SNN run on the (env, seed) recording: errors, map, BI check, Loihi energy estimate, CPU cost."""
    from .run import run_slam

    rec = recording_for(env, seed, duration)
    c0, w0 = time.process_time(), time.perf_counter()
    run = run_slam(env, seed, recording=rec, visual=visual)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    p, r = run.params, run.result
    t0 = rec.start
    model = LoihiEnergyModel()
    loihi = model.estimate(r.counters, rec.duration, steps=run.steps, dt=p.dt)
    err = run.error_deg if run.error_deg is not None else np.full(len(run.t), np.nan)
    out = dict(
        method="snn" if visual else "snn_novis",
        env=env,
        seed=seed,
        robot_s=float(rec.duration),
        t=np.asarray(run.t - t0, float),
        error_deg=np.asarray(err, float),
        **_error_stats(np.asarray(err, float)),
        map_iou=float(run.metrics["map_iou"]),
        map_grid=run.map_grid.copy(),
        true_grid=run.true_grid.copy(),
        reach_m=float(p.bins.level_edges[-1]),
        cpu_s=cpu,
        wall_s=wall,
        steps=int(run.steps),
        steps_per_s=float(run.metrics["steps_per_s"] or float("nan")),
        loihi=loihi,
        loihi_by_group=energy_by_group(model, r.counters, r.mapping.core_groups),
        energy_J=loihi["total_J"],
        power_W=loihi["power_W"],
        energy_method="Loihi estimate (core-only, Davies 2018 Table 2)",
        resources=run.metrics["resources"],
        bi_mean_diff_deg=float(run.metrics["bi_mean_diff_deg"]),
        bi_std_diff_deg=float(run.metrics["bi_std_diff_deg"]),
    )
    out["bayes"] = _bayes_data(run)
    if place_points:
        w = r["place->map:w"].values[-1].reshape(p.n_places, -1)
        out["place_points"] = [
            decode.map_points(decode.map_levels(w[k], p.n_levels, p.map_vth), p.bins, run.env.places[k])
            for k in range(len(run.env.places))
        ]
        out["places"] = np.asarray(run.env.places)
        out["bounds"] = tuple(run.env.bounds)
        out["places_visited"] = int(len(unique(rec.place_at(rec.scan_t))))
    return out


def _bayes_data(run) -> dict:
    """The BI check (paper Fig. 6): per window the optimal product of the HD and OL Gaussians and the
    decoded BI Gaussian (deg), and one snapshot of the HD, OL and BI activity (the window with most BI)."""
    p, r = run.params, run.result
    win = 2 * run.window
    rows = [(i, o.mean, o.std, b.mean, b.std) for i, o, b, *_ in run.bayes]
    a = np.array(rows, float).reshape(-1, 5)
    data = dict(
        window_s=win * p.dt,
        t=(a[:, 0] + 0.5) * win * p.dt,
        opt_mean_deg=np.degrees(a[:, 1]),
        opt_std_deg=np.degrees(a[:, 2]),
        bi_mean_deg=np.degrees(a[:, 3]),
        bi_std_deg=np.degrees(a[:, 4]),
        mean_diff_deg=np.degrees(np.abs(decode.wrap(a[:, 1] - a[:, 3]))),
        std_diff_deg=np.degrees(np.abs(a[:, 2] - a[:, 4])),
    )
    counts = {g: decode.counts_in_windows(r[f"{g}:spikes"].spike_steps, r[f"{g}:spikes"].spike_ids, p.n_hd,
                                          run.steps, win) for g in ("hd", "ol", "bi")}  # fmt: skip
    if run.bayes and counts["bi"].size:
        k = int(np.argmax(counts["bi"].sum(1)))
        i, opt, got, *_ = min(run.bayes, key=lambda b: abs(b[0] - k))
        data["snapshot"] = dict(
            t=(i + 0.5) * win * p.dt,
            angles_deg=np.degrees(np.arange(p.n_hd) * 2 * np.pi / p.n_hd),
            **{g: c[i].astype(float) for g, c in counts.items()},
            opt_gauss=(float(np.degrees(opt.mean)), float(np.degrees(opt.std))),
            bi_gauss=(float(np.degrees(got.mean)), float(np.degrees(got.std))),
        )
    return data


def baselines_job(
    env: str, seed: int, duration: float, meter_args: dict | None = None, methods: tuple[str, ...] = BASELINES
) -> list[dict]:
    """Every baseline on the (env, seed) recording, each timed and charged by ``CpuEnergyMeter(**meter_args)``."""
    rec = recording_for(env, seed, duration)
    environment = load_environment(env)
    bins = SlamParams().bins  # the SNN's discretisation, for the filters that share it
    reach = float(bins.level_edges[-1])
    meter = CpuEnergyMeter(**(meter_args or {}))
    t0 = rec.start
    h0 = float(rec.heading_at([t0])[0])
    n_bins = int(round(2 * np.pi / bins.bin_width))
    params = {
        "odometry": {},
        "histogram": {"bins": bins},
        "known_map": {"bins": bins, "profile": true_profile(environment, n_bins)},
        "gmapping": {"seed": seed},
    }
    truth = [place_truth(environment, k, reach) for k in range(len(environment.places))]
    mask = reach_mask(reach)
    out = []
    for name in methods:
        est, m = meter.measure(run_baseline, name, rec, initial_heading=h0, **params[name])
        err = np.degrees(heading_error(est, rec))
        row = dict(method=name, env=env, seed=seed, robot_s=float(rec.duration),
                   t=np.asarray(est.t - t0, float), error_deg=err,
                   **_error_stats(err), cpu_s=m.cpu_s, wall_s=m.wall_s, energy_J=m.energy_J,
                   power_W=m.energy_J / rec.duration, energy_method=m.method, reach_m=reach)  # fmt: skip
        if m.package_J is not None:
            row["rapl_package_J"], row["rapl_idle_W"] = m.package_J, m.idle_W
        if est.grid is not None:
            occ = np.nan_to_num(est.grid, nan=0.0) >= 0.5
            row["map_grid"] = occ[0] & mask
            row["true_grid"] = truth[0]
            row["map_iou"] = float(np.nanmean([iou(occ[k] & mask, truth[k]) for k in range(len(truth))]))
            if name == "gmapping":  # its own terms: everything it mapped, against all it could see
                full = [place_truth(environment, k, float(rec.range_max)) for k in range(len(truth))]
                row["map_iou_full_range"] = float(np.nanmean([iou(occ[k], full[k]) for k in range(len(truth))]))
        else:
            row["map_iou"] = float("nan")
        if name == "gmapping":
            row["gmapping_stats"] = {k: est.extras[k] for k in ("processed", "accepted", "resampled")}
        out.append(row)
    return out


# --- the orchestration ---------------------------------------------------------------------------------------


@dataclass
class Job:
    kind: str  # "snn", "snn_novis", "baselines", "maze"
    env: str
    seed: int
    fn: Callable
    args: tuple
    kwargs: dict = field(default_factory=dict)
    weight: float = 1.0  # expected cost, for the ETA

    @property
    def name(self) -> str:
        return f"{self.kind} env {self.env} seed {self.seed}"


def plan_jobs(cfg: ReportConfig, meter_args: dict | None, baselines_in_pool: bool) -> tuple[list[Job], list[Job]]:
    """(jobs for the pool, baseline jobs to run here one at a time afterwards)."""
    pool: list[Job] = []
    if cfg.maze:
        d = cfg.maze_duration or SimConfig().resolved_duration(len(load_environment("maze").places))
        pool.append(Job("maze", "maze", 0, snn_job, ("maze", 0, cfg.maze_duration, True, True), weight=d))
    for seed in range(cfg.seeds):
        for env in cfg.envs:
            for visual, kind in ((True, "snn"), (False, "snn_novis")):
                if kind in cfg.methods:
                    pool.append(Job(kind, env, seed, snn_job, (env, seed, cfg.duration, visual), weight=cfg.duration))
    later = []
    if cfg.baselines:
        for seed in range(cfg.seeds):
            for env in cfg.envs:
                job = Job("baselines", env, seed, baselines_job, (env, seed, cfg.duration, meter_args, cfg.baselines),
                          weight=0.1 * cfg.duration)  # fmt: skip
                (pool if baselines_in_pool else later).append(job)
    return pool, later


class Progress:
    def __init__(self, jobs: list[Job], stream=sys.stderr):
        self.total_w = sum(j.weight for j in jobs) or 1.0
        self.n, self.done_w, self.k, self.t0, self.stream = len(jobs), 0.0, 0, time.perf_counter(), stream

    def __call__(self, job: Job, summary: str) -> None:
        self.k += 1
        self.done_w += job.weight
        el = time.perf_counter() - self.t0
        left = el * (self.total_w - self.done_w) / self.done_w if self.done_w else float("nan")
        print(f"  [{self.k}/{self.n}] {job.name}: {summary} (elapsed {_hms(el)}, ~{_hms(left)} left)",
              file=self.stream, flush=True)  # fmt: skip


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def _summary_line(res) -> str:
    rows = res if isinstance(res, list) else [res]
    return ", ".join(f"{r['method']} {r['heading_error_mean_deg']:.1f} deg" for r in rows)


def run_report(cfg: ReportConfig, log: Callable[[str], None] | None = None) -> dict:
    """Run every method on every environment and seed, write ``cfg.out``, return the results."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    cfg.out.mkdir(parents=True, exist_ok=True)
    meter = CpuEnergyMeter(**cfg.meter_args())
    # RAPL sees the whole package: then the baselines run one at a time here, after the pool, charged the
    # package energy minus the idle power measured now; with the per-core figure (CPU time) they share the pool.
    baselines_in_pool = meter.method != "rapl"
    if not baselines_in_pool and cfg.baselines:
        meter.measure_idle(cfg.rapl_idle_s)
    pool_jobs, later = plan_jobs(cfg, cfg.meter_args(meter.idle_W), baselines_in_pool)
    n_workers = max(1, min(cfg.jobs or os.cpu_count() or 1, len(pool_jobs) or 1))
    n_jobs = len(pool_jobs) + len(later)
    log(f"neuromesh report: {len(cfg.envs)} environment(s) x {cfg.seeds} seed(s) x {cfg.duration:g} s"
        f"{' + the maze' if cfg.maze else ''}: {n_jobs} jobs on {n_workers} worker(s)")  # fmt: skip
    log(f"  CPU energy: {meter.describe()}")
    progress = Progress(pool_jobs + later)
    t_start = time.perf_counter()
    results: list = []
    if n_workers == 1 or len(pool_jobs) <= 1:
        for j in pool_jobs:
            results.append((j, j.fn(*j.args, **j.kwargs)))
            progress(j, _summary_line(results[-1][1]))
    else:
        ctx = multiprocessing.get_context("spawn")  # a clean interpreter per worker (no inherited threads)
        # the cores shared out: each run steps its network on its share (run_local takes numba's count)
        share = max(1, (os.cpu_count() or 1) // n_workers)
        with cf.ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=numba.set_num_threads,
                                    initargs=(share,)) as pool:  # fmt: skip
            futures = {pool.submit(j.fn, *j.args, **j.kwargs): j for j in pool_jobs}
            for fut in cf.as_completed(futures):
                results.append((futures[fut], fut.result()))
                progress(futures[fut], _summary_line(results[-1][1]))
    for j in later:
        results.append((j, j.fn(*j.args, **j.kwargs)))
        progress(j, _summary_line(results[-1][1]))
    runs, maze = [], None
    for j, res in results:
        if j.kind == "maze":
            maze = res
        else:
            runs.extend(res if isinstance(res, list) else [res])
    data = aggregate(cfg, runs, maze, meter)
    data["wall_s"] = time.perf_counter() - t_start
    data["workers"] = n_workers
    from .report_figures import write_figures
    from .report_md import write_markdown

    data["figures"] = [str(p.name) for p in write_figures(cfg, runs, maze, data)]
    write_json(cfg.out / "results.json", data, indent=1)
    write_markdown(cfg, data, cfg.out / "report.md")
    log(f"  wrote {cfg.out / 'report.md'}, {cfg.out / 'results.json'} and {len(data['figures'])} figures "
        f"in {_hms(data['wall_s'])}")  # fmt: skip
    return data


def _ms(values) -> dict:
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if not v.size:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}


def aggregate(cfg: ReportConfig, runs: list[dict], maze: dict | None, meter: CpuEnergyMeter) -> dict:
    """Per-run scalars, per (env, method) summaries and binned error curves, energy comparison: all the
    numbers of the report's tables and figures."""
    edges = np.arange(0.0, cfg.duration + cfg.time_bin / 2, cfg.time_bin)
    centres = (edges[:-1] + edges[1:]) / 2
    summary: dict = {}
    curves: dict = {}
    for env in cfg.envs:
        summary[env], curves[env] = {}, {}
        for method in METHODS:
            rs = sorted((r for r in runs if r["env"] == env and r["method"] == method), key=lambda r: r["seed"])
            if not rs:
                continue
            s = {
                "n_runs": len(rs),
                "heading_error_mean_deg": _ms(r["heading_error_mean_deg"] for r in rs),
                "heading_error_std_deg": _ms(r["heading_error_std_deg"] for r in rs),
                "heading_error_final_deg": _ms(r["heading_error_final_deg"] for r in rs),
                "map_iou": _ms(r.get("map_iou", float("nan")) for r in rs),
                "cpu_s_per_robot_s": _ms(r["cpu_s"] / r["robot_s"] for r in rs),
                "energy_J": _ms(r["energy_J"] for r in rs),
                "power_W": _ms(r["power_W"] for r in rs),
                "energy_method": rs[0]["energy_method"],
            }
            if method in SNN_METHODS:
                s["loihi_calibrated_power_W"] = _ms(r["loihi"]["calibrated"]["power_W"] for r in rs)
                s["loihi_time_per_step_s"] = _ms(r["loihi"]["time_per_step_s"] for r in rs)
                s["loihi_busy_s_per_s"] = _ms(r["loihi"]["busy_s_per_s"] for r in rs)
                terms = rs[0]["loihi"]["energy_J"]
                s["loihi_energy_terms_J"] = {k: _ms(r["loihi"]["energy_J"][k] for r in rs) for k in terms}
                s["loihi_power_terms_W"] = {k: _ms(r["loihi"]["energy_J"][k] / r["robot_s"] for r in rs) for k in terms}
                s["bi_mean_diff_deg"] = _ms(r["bi_mean_diff_deg"] for r in rs)
                s["bi_std_diff_deg"] = _ms(r["bi_std_diff_deg"] for r in rs)
                s["steps_per_s"] = _ms(r["steps_per_s"] for r in rs)
                s["resources"] = rs[0]["resources"]
            if method == "gmapping":
                s["map_iou_full_range"] = _ms(r.get("map_iou_full_range", float("nan")) for r in rs)
            summary[env][method] = s
            b = np.array([bin_series(r["t"], r["error_deg"], edges) for r in rs])
            with warnings.catch_warnings():  # all-NaN bins (no estimate yet) stay NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                curves[env][method] = {"mean": np.nanmean(b, axis=0), "std": np.nanstd(b, axis=0)}
    overall = {}
    for method in METHODS:
        rs = [r for r in runs if r["method"] == method]
        if rs:
            overall[method] = {
                "heading_error_mean_deg": _ms(r["heading_error_mean_deg"] for r in rs),
                "cpu_s_per_robot_s": _ms(r["cpu_s"] / r["robot_s"] for r in rs),
                "power_W": _ms(r["power_W"] for r in rs),
                "energy_J_per_paper_run": _ms(r["power_W"] * 120.0 for r in rs),
            }
            if method in SNN_METHODS:
                overall[method]["loihi_calibrated_power_W"] = _ms(r["loihi"]["calibrated"]["power_W"] for r in rs)
                overall[method]["loihi_calibrated_energy_J_per_paper_run"] = _ms(
                    r["loihi"]["calibrated"]["power_W"] * 120.0 for r in rs
                )
                overall[method]["loihi_busy_s_per_s"] = _ms(r["loihi"]["busy_s_per_s"] for r in rs)
                labels = sorted({k for r in rs for k in r["loihi_by_group"]})
                overall[method]["loihi_by_group_J"] = {
                    k: float(np.mean([r["loihi_by_group"].get(k, 0.0) for r in rs])) for k in labels
                }
                overall[method]["loihi_by_group_W"] = {
                    k: float(np.mean([r["loihi_by_group"].get(k, 0.0) / r["robot_s"] for r in rs])) for k in labels
                }
    ratio = {}
    if "snn" in overall and "gmapping" in overall:
        p_snn, p_gm = overall["snn"]["power_W"]["mean"], overall["gmapping"]["power_W"]["mean"]
        ratio = {
            "gmapping_over_snn_core_only": p_gm / p_snn if p_snn > 0 else float("nan"),
            "gmapping_over_snn_calibrated": p_gm / overall["snn"]["loihi_calibrated_power_W"]["mean"],
            "paper": PAPER["cpu_dynamic_W"] / PAPER["loihi_dynamic_W"],
        }
    scalars = [{k: v for k, v in r.items() if k not in _ARRAY_KEYS} for r in runs]
    maze_out = None
    if maze is not None:
        maze_out = {k: v for k, v in maze.items() if k not in _ARRAY_KEYS + ("place_points", "places")}
    return {
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()},
        "machine": {"platform": platform.platform(), "processor": _cpu_model(), "cpus": os.cpu_count()},
        "cpu_energy": {
            "method": meter.method,
            "description": meter.describe(),
            "reason": meter.reason,
            "watts_per_core": meter.watts_per_core,
            "idle_W": meter.idle_W,
        },  # fmt: skip
        "loihi_model": LoihiEnergyModel().figures(),
        "paper": {
            "power": PAPER,
            "energy_J_per_120s": {"loihi": PAPER["loihi_dynamic_W"] * 120, "cpu": PAPER["cpu_dynamic_W"] * 120},
            "heading_error_deg_fig4": {e: {"snn": a, "gmapping": b} for e, (a, b) in PAPER_ERROR_DEG.items()},
        },  # fmt: skip
        "summary": summary,
        "overall": overall,
        "power_ratio": ratio,
        "curves": {"t_s": centres, "bin_s": cfg.time_bin, "by_env": curves},
        "runs": scalars,
        "maze": maze_out,
    }


_ARRAY_KEYS = ("t", "error_deg", "map_grid", "true_grid", "bayes")


def _cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
