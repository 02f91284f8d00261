"""One SLAM run: world -> gateway -> mesh -> decoders -> metrics (the ``neuromesh slam`` command's engine)."""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from neuromesh.arrays import unique
from neuromesh.gateway.gateway import GatewaySource, SensorGateway
from neuromesh.gateway.recording import Recording
from neuromesh.gateway.streams import LiveStreams
from neuromesh.inputs import SpikeSchedule
from neuromesh.machine import physical_memory
from neuromesh.runtime.actor import EarlyStop
from neuromesh.runtime.local import RunResult, run_local, warm_up

from . import decode
from .gateway_process import FACTORY, GatewaySpec
from .net.build import build_slam_network
from .net.params import SlamParams
from .world.geometry import Environment, load_environment, rasterise
from .world.sim import SimConfig, simulate

GROUPS = ("hd", "t_up", "t_down", "border", "border_free", "map", "map_free", "ol", "iol", "bi")

# A run keeps every recorded spike in memory for its decoders (as narrow ints, and a merged int64 copy at the
# end), so its peak memory grows with its length: measured 256 MB at 10 s, 306 MB at 40 s and 490 MB at 120 s
# of env 2 with every group recorded (the CLI's run), ~2.3 MB per robot-second over ~240 MB of compiled
# kernels and network.
MEMORY_BASE_B, MEMORY_PER_S_B = 240e6, 2.3e6


def check_duration(duration_s: float, window_s: float = 0.1, what: str = "duration") -> None:
    """Refuse, before anything runs, a run too short to decode (under one heading window: no estimate at
    all) or one whose records cannot fit in this machine's memory (it would die of it near the end, with
    nothing written)."""
    if not (np.isfinite(duration_s) and duration_s >= window_s):
        raise ValueError(f"{what} must be a finite number of seconds, at least the heading decoder's window "
                         f"({window_s:g} s), got {duration_s:g}")  # fmt: skip
    need = MEMORY_BASE_B + MEMORY_PER_S_B * duration_s
    have = physical_memory()
    if have is not None and need > have:
        raise ValueError(f"{what} {duration_s:g} s: a run keeps every spike for its decoders, about "
                         f"{need / 1e9:.1f} GB for this long, and this machine has {have / 1e9:.1f} GB; "
                         f"split it into runs under {(have - MEMORY_BASE_B) / MEMORY_PER_S_B:.0f} s")  # fmt: skip


@dataclass
class SlamRun:
    """``wall_s`` is the time spent stepping the network (in one process from the first step, on a mesh the
    slowest worker's from the start barrier), so that steps per second mean the same in both; ``setup_s``
    is the rest: building the cores, and on a mesh starting the workers and shipping them the network (with
    the gateway's spikes for the whole run, encoded first, unless the gateway runs in a process of its own)."""

    env: Environment | None  # None for a recorded run without a known world (no map score)
    recording: Recording
    params: SlamParams
    result: RunResult
    steps: int
    wall_s: float
    window: int
    t0: float = 0.0  # sensor time at the start of step 1
    t: np.ndarray = field(default=None)  # window centre times (s, recording clock)
    heading: np.ndarray = field(default=None)  # decoded (rad)
    truth: np.ndarray = field(default=None)  # ground truth at t (rad)
    error_deg: np.ndarray = field(default=None)
    map_levels: list = field(default_factory=list)  # per place: learned level per direction (-1 unlearned)
    map_grid: np.ndarray = field(default=None)
    true_grid: np.ndarray = field(default=None)
    bayes: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    setup_s: float = 0.0
    correction: list = field(default_factory=list)  # steps (first, last) with the visual correction on


def run_slam(
    env: str | None = "2",
    seed: int = 0,
    duration: float | None = None,
    *,
    visual: bool = True,
    params: SlamParams | None = None,
    sim: SimConfig | None = None,
    recording: Recording | None = None,
    live: LiveStreams | None = None,
    window_s: float = 0.1,
    correct_after_s: float | None = None,
    workers: int = 1,
    gateway_process: bool = False,
    realtime: bool = False,
    record_all: bool = False,
    trace_dir=None,
    on_step: Callable[[int], None] | None = None,
    threads: int | None = None,
    stop: EarlyStop | None = None,
    block_s: float = 0.01,
) -> SlamRun:
    """Simulate ``env`` (or take ``recording``, e.g. from a ROS bag, its first ``duration`` seconds if
    given; ``env`` is then optional and only used to score the map), run the network, decode and score it.

    ``live``: sensor streams filled while the network runs (e.g. by a ROS 2 source); the run then lasts
    ``duration`` seconds of wall-clock time, the gateway paced by the clock.
    ``correct_after_s``: the visual correction (BI -> HD) is enabled at a place once that place's map exists,
    after this long at it (by default one nominal revolution; ``net.build.correction_windows``).
    ``visual=False`` removes it entirely (the odometry-only comparison).
    ``workers`` > 1 splits the network over that many worker processes on a loopback zenoh mesh; the
    gateway then encodes the whole (recorded) input first and ships it with the job, or, with
    ``gateway_process``, runs in one more process of its own that publishes the spikes step by step
    (paced by the wall clock with ``realtime``). ``threads``: how many threads step the network in one
    process (default: the machine's cores; 1 when paced by the clock, live or ``realtime``), or in each
    worker process (default 1); the spikes do not depend on it. ``stop``: in one process, a request (e.g.
    Ctrl-C on a live run) ends the run early and it is decoded up to there. On a mesh the launcher handles
    Ctrl-C itself (the workers are aborted and report what they ran); given ``stop``, such a run is
    decoded up to the last step every worker completed (``stop.at``) instead of raising MeshError.
    ``block_s``: paced, the most time a block of steps covers (GatewaySource, in one process or in the
    gateway's process): the input's latency, against the Python cost paid once a block.
    """
    environment = None if env is None else load_environment(env)
    if threads is None and (realtime or live is not None):
        # paced, one thread keeps real time ~10x over, and a second one only waits for the next block,
        # spinning: 1.2 CPU-seconds a robot second on two threads against 0.26 on one (env 2, 10 s)
        threads = 1
    if live is not None:
        if duration is None:
            raise ValueError("a live run needs a duration")
        check_duration(duration, window_s)
        recording = live
    elif recording is None:
        if environment is None:
            raise ValueError("run_slam needs an environment to simulate or a recording")
        sim = replace(sim or SimConfig(), duration=duration) if duration is not None else (sim or SimConfig())
        check_duration(sim.resolved_duration(len(environment.places)), window_s)
        recording = simulate(environment, sim, seed=seed)
    else:
        if duration is not None and duration < recording.duration:
            recording = recording.first(duration)
        check_duration(recording.duration, window_s)
    place_ids = getattr(recording, "place_id", None)
    n_places = len(environment.places) if environment is not None else (
        int(place_ids.max()) + 1 if place_ids is not None else 1)  # fmt: skip
    p = params or SlamParams(n_places=n_places)
    if p.n_places < n_places:
        p = replace(p, n_places=n_places)
    if live is not None:
        t0, steps = time.time(), int(round(duration / p.dt))
        if correct_after_s is None:
            correct_after_s = min(2 * np.pi / 0.4, duration / 2)
    else:
        t0 = recording.start
        steps = int(round(recording.duration / p.dt))
    if correct_after_s is None:
        w = np.abs(recording.odom_omega)
        w = w[np.isfinite(w)]
        omega = (float(np.median(w)) if w.size else 0.0) or 0.4  # the nominal speed for a robot that does not turn
        correct_after_s = min(2 * np.pi / omega, recording.duration / 2)
    net = build_slam_network(p, visual=visual, seed=seed)
    for g in GROUPS if record_all else ("hd", "ol", "bi"):
        net.probe(g, "spikes")
    for c in ("place->map", "place->map_free"):
        net.probe(c, "w", every=max(1, steps // 100))
    known_start = live is None and recording.gt_t is not None
    spec = GatewaySpec(GatewaySpec.params_dict(p), visual, seed, steps, float(t0),
                       float(recording.heading_at([t0])[0]) if known_start else 0.0, int(correct_after_s / p.dt),
                       realtime or live is not None, block_s)  # fmt: skip
    gateway = spec.gateway(net, recording)
    if workers == 1 and not gateway_process:
        # load the compiled kernels (~1 s; the first run after an install compiles them, ~40 s) before the
        # clock starts, so steps_per_s is the network's speed; a gateway of its own feeds the two steps
        warm_up(net, threads, lambda m: GatewaySource(m, net.n_gids, spec.gateway(net, recording)))
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    if workers > 1 or gateway_process:
        if live is not None:
            raise ValueError("a live run uses one process; use workers=1")
        if realtime and not gateway_process:
            raise ValueError("realtime on worker processes needs gateway_process=True: the gateway's process "
                             "paces the mesh (the shipped schedule of a plain mesh run has no clock)")  # fmt: skip
        from neuromesh.runtime.launcher import MeshError, run_processes

        try:
            if gateway_process:
                with tempfile.TemporaryDirectory(prefix="neuromesh-gateway-") as tmp:
                    recording.save(Path(tmp) / "recording.npz")
                    spec = replace(spec, recording=str(Path(tmp) / "recording.npz"))
                    result = run_processes(net, steps, workers=workers, source=FACTORY, gateway_worker=True,
                                           env=spec.to_env(), out_dir=trace_dir, on_step=on_step,
                                           threads=threads or 1)  # fmt: skip
            else:
                result = run_processes(net, steps, workers=workers, schedule=_schedule(net, gateway, steps),
                                       out_dir=trace_dir, on_step=on_step, threads=threads or 1)  # fmt: skip
        except MeshError as e:  # Ctrl-C at the launcher, every worker reported: stopped early, if asked to
            if stop is None or not e.result.interrupted or e.result.steps * p.dt < window_s:
                raise
            result = e.result
            stop.at = result.steps
    else:
        kw = {"trace_dir": trace_dir} if trace_dir is not None else {}
        gateway_source = lambda m: GatewaySource(m, net.n_gids, gateway, realtime=spec.realtime, block_s=block_s)  # noqa: E731
        result = run_local(net, steps, source=gateway_source, on_step=on_step, threads=threads, stop=stop, **kw)
    total = time.perf_counter() - t_wall
    cpu = getattr(result, "cpu_s", None) or (time.process_time() - t_cpu)  # a mesh reports all its workers
    if live is not None:
        recording, t0 = live.to_recording(gateway.t0), 0.0
    steps = result.steps  # fewer when asked to stop early
    run = SlamRun(environment, recording, p, result, steps, result.wall_s, int(round(window_s / p.dt)), t0,
                  setup_s=max(0.0, total - result.wall_s))  # fmt: skip
    enable = [(q.first, q.last) for q in gateway.config.pulses if q.group == "bi_enable"]  # the gateway's windows
    run.correction = [(a, min(b, steps)) for a, b in enable if a <= steps] if visual else []
    run.metrics["gateway"] = dict(gateway.counters)
    if gateway_process:  # the gateway that ran is the gateway process's: its counters came with its result
        run.metrics["gateway"] = next(w["source"] for w in result.workers if w.get("source"))
    run.metrics["recording"] = json.loads(json.dumps(recording.meta, default=str))  # what ran: world, seed, config
    run.metrics["cpu_s"] = round(cpu, 3)
    run.metrics["cpu_per_robot_s"] = round(cpu / max(steps * p.dt, 1e-9), 4)
    _score(run)
    return run


def _schedule(net, gateway: SensorGateway, steps: int) -> SpikeSchedule:
    """The gateway's spikes for every step, as a schedule to ship to worker processes."""
    ptr, gids = gateway.gids_block(1, steps)
    st = np.repeat(np.arange(1, steps + 1), np.diff(ptr))
    sched = SpikeSchedule()
    group_of = net.group_of_gid(gids)
    names = list(net.groups)
    for gi in unique(group_of).tolist():
        g = net.groups[names[gi]]
        m = group_of == gi
        sched.add(net, g.name, st[m], gids[m] - g.base)
    return sched


def _score(run: SlamRun) -> None:
    p, r, rec, t0 = run.params, run.result, run.recording, run.t0
    hd = r["hd:spikes"]
    centres, est = decode.heading(hd.spike_steps, hd.spike_ids, p.n_hd, run.steps, run.window)
    run.t = t0 + centres * p.dt
    run.heading = est
    m = {}
    if rec.gt_t is not None:
        run.truth = rec.heading_at(run.t)
        run.error_deg = np.degrees(np.abs(decode.wrap(est - run.truth)))
        e = run.error_deg[np.isfinite(run.error_deg)]
        m["heading_error_mean_deg"] = float(e.mean()) if e.size else float("nan")
        m["heading_error_std_deg"] = float(e.std()) if e.size else float("nan")
        m["heading_error_final_deg"] = float(e[-1]) if e.size else float("nan")
    samples = r["place->map:w"]  # every 1 % of the run: a run stopped early has its last one (or none yet)
    w = (samples.values[-1] if len(samples.values) else np.zeros(len(samples.ids), np.int64)).reshape(p.n_places, -1)
    run.map_levels = [decode.map_levels(w[k], p.n_levels, p.map_vth) for k in range(p.n_places)]
    m.update(_steps_and_resources(run))
    run.metrics.update(m)
    _score_bayes(run)
    if run.env is None:
        run.metrics["map_iou"] = float("nan")
        return
    _score_map(run)


def _score_map(run: SlamRun) -> None:
    """The learned map (every place's directions, drawn from that place) against the visible occupancy."""
    p = run.params
    m = {}
    pts = [decode.map_points(run.map_levels[k], p.bins, place) for k, place in enumerate(run.env.places)]
    n = 20
    run.map_grid = rasterise(np.concatenate(pts), run.env.bounds, n)
    reach = float(p.bins.level_edges[-1])
    run.true_grid = np.zeros((n, n), bool)
    for k in range(len(run.env.places)):
        run.true_grid |= run.env.visible_occupancy(k, n=n, max_range=reach)
    inter = (run.map_grid & run.true_grid).sum()
    union = (run.map_grid | run.true_grid).sum()
    m["map_iou"] = float(inter / union) if union else float("nan")
    run.metrics.update(m)


def _score_bayes(run: SlamRun) -> None:
    """Bayesian inference against the optimal product of the HD and OL Gaussians (eqs. 3-4)."""
    p, r, m = run.params, run.result, {}
    hd, ol, bi = r["hd:spikes"], r["ol:spikes"], r["bi:spikes"]
    win = 2 * run.window
    hd_c = decode.counts_in_windows(hd.spike_steps, hd.spike_ids, p.n_hd, run.steps, win)
    ol_c = decode.counts_in_windows(ol.spike_steps, ol.spike_ids, p.n_hd, run.steps, win)
    bi_c = decode.counts_in_windows(bi.spike_steps, bi.spike_ids, p.n_hd, run.steps, win)
    run.bayes = decode.bayes_check(hd_c, ol_c, bi_c)
    if run.bayes:
        dm = [abs(float(decode.wrap(opt.mean - got.mean))) for _, opt, got, *_ in run.bayes]
        ds = [abs(opt.std - got.std) for _, opt, got, *_ in run.bayes]
        m["bi_mean_diff_deg"] = float(np.degrees(np.mean(dm)))
        m["bi_std_diff_deg"] = float(np.degrees(np.mean(ds)))
    else:
        m["bi_mean_diff_deg"] = m["bi_std_diff_deg"] = float("nan")
    run.metrics.update(m)


def _steps_and_resources(run: SlamRun) -> dict:
    r, p, m = run.result, run.params, {}
    m["steps"] = run.steps
    m["wall_s"] = round(run.wall_s, 3)
    m["setup_s"] = round(run.setup_s, 3)
    m["steps_per_s"] = round(run.steps / run.wall_s, 1) if run.wall_s else None
    m["realtime_factor"] = round(run.steps * p.dt / run.wall_s, 2) if run.wall_s else None
    m["resources"] = {
        "compartments": int(len(r.mapping.core_of) - sum(len(r.mapping.cores_gids[c])
                                                         for c in range(r.mapping.n_cores, r.mapping.n_total))),
        "synapses": int(r.mapping.n_syn.sum()),
        "cores": int(r.mapping.n_cores),
    }  # fmt: skip
    return m
