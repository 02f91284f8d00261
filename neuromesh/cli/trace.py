"""Inspect spike traces: summary, rasters, state plots, rate heatmaps, export, and a live tap.

Examples:

    neuromesh trace info runs/r1
    neuromesh trace raster runs/r1 --group lif --from 1 --to 2000 --ids 0:499 --out r1_lif.png
    neuromesh trace state runs/r1 --group g0 --var v --ids 0,1,2 --out v.png
    neuromesh trace rates runs/r1 --group lif --bin 50 --out rates.png
    neuromesh trace export runs/r1 --out r1.npz            # or --out r1_csv/ --format csv
    neuromesh trace tap --run RUN_ID --group lif --connect tcp/127.0.0.1:7447 --png live.png

A run directory is what ``run_local(..., trace_dir=DIR)`` or ``neuromesh run --out DIR`` writes
(docs/trace-format.md). Windows (``--from``/``--to``) and id ranges (``A:B``) are inclusive. Bad
input (missing or unreadable run directory, unknown group, window outside the run) is one line on
stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

from ..trace import LINK_COUNTERS, Trace, TraceError
from ..trace import open as open_trace


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    sub = parser.add_subparsers(dest="trace_command", required=True, metavar="ACTION")

    def run_dir(p):
        p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the run directory (holds manifest.json)")

    def window(p):
        p.add_argument("--from", dest="t0", type=int, default=None, help="first step (default: the run's first)")
        p.add_argument("--to", dest="t1", type=int, default=None, help="last step (default: the last recorded)")

    def out(p, what):
        p.add_argument("--out", type=Path, default=None, help=f"PNG to write (default RUN_DIR/plots/{what}-GROUP.png)")

    p = sub.add_parser("info", help="summary table: run, files (where each ends), probes, counters")
    run_dir(p)
    p = sub.add_parser("raster", help="spike raster PNG of a group")
    run_dir(p)
    p.add_argument("--group", required=True)
    window(p)
    p.add_argument("--ids", default=None, help="neuron id range A:B (default: the whole group)")
    out(p, "raster")
    p = sub.add_parser("state", help="u or v of chosen neurons over time, PNG")
    run_dir(p)
    p.add_argument("--group", required=True)
    p.add_argument("--var", choices=["u", "v"], default="v")
    p.add_argument("--compartment", default=None, help="compartment (default: the root)")
    p.add_argument("--ids", default=None, help="A:B or a comma list of neuron ids (default: the first 8 probed)")
    window(p)
    out(p, "state")
    p = sub.add_parser("rates", help="rate heatmap PNG of a group (neurons x time bins)")
    run_dir(p)
    p.add_argument("--group", required=True)
    p.add_argument("--bin", type=int, default=None, help="bin width in steps (default: window / 100)")
    p.add_argument("--ids", default=None, help="neuron id range A:B (default: the whole group)")
    window(p)
    out(p, "rates")
    p = sub.add_parser("export", help="every probe and counter to one .npz or a directory of CSV files")
    run_dir(p)
    p.add_argument("--out", type=Path, required=True, help="a .npz file, or a directory for --format csv")
    p.add_argument("--format", choices=["npz", "csv"], default=None, help="default: from --out's suffix")
    p = sub.add_parser("tap", help="subscribe to a running mesh: live spike counts, rasters, an updating PNG")
    p.add_argument("--run", required=True,
                   help="the run id, or the run directory of a 'neuromesh run' in progress (its mesh.json names "
                        "the run and every worker's endpoint)")  # fmt: skip
    p.add_argument("--group", required=True)
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="a peer of the run to connect to (repeatable: peers do not route for each other, so name "
                        "every worker; default: from mesh.json, else tcp/127.0.0.1:7447)")  # fmt: skip
    p.add_argument("--config", default=None, help="a zenoh JSON5 config laid under (TLS, credentials)")
    p.add_argument("--png", type=Path, default=None, help="PNG raster of the last --window steps, kept updated")
    p.add_argument("--window", type=int, default=1000, help="steps in the PNG raster (default 1000)")
    p.add_argument("--every", type=int, default=100, help="print one line per this many steps (default 100)")
    p.add_argument("--steps", type=int, default=None, help="stop after this many whole steps")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")


def run(args: argparse.Namespace) -> int:
    try:
        return ACTIONS[args.trace_command](args)
    except (TraceError, ValueError, OSError) as e:
        print(f"neuromesh trace {args.trace_command}: error: {e}", file=sys.stderr)
        return 2


# ---------------------------------------------------------------------- helpers
def _window(tr: Trace, t0: int | None, t1: int | None) -> tuple[int, int]:
    if tr.end_step < tr.first_step:
        raise TraceError(f"run {tr.run_id} holds no complete step ({'; '.join(tr.ends())})")
    lo, hi = tr.first_step, tr.end_step
    t0, t1 = lo if t0 is None else t0, hi if t1 is None else t1
    if t0 > t1:
        raise TraceError(f"window {t0}-{t1} is empty: --from {t0} is after --to {t1}")
    if t0 < lo or t1 > hi:
        raise TraceError(f"window {t0}-{t1} is outside run {tr.run_id}'s recorded steps {lo}-{hi}")
    return t0, t1


def _id_range(spec: str | None, n: int, group: str) -> tuple[int, int]:
    if spec is None:
        return 0, n - 1
    m = re.fullmatch(r"(\d+):(\d+)", spec)
    if not m:
        raise TraceError(f"--ids must be A:B (inclusive), got {spec!r}")
    a, b = int(m[1]), int(m[2])
    if not 0 <= a <= b < n:
        raise TraceError(f"ids {a}:{b} are outside group {group!r} (ids 0:{n - 1})")
    return a, b


def _out(args, what: str) -> Path:
    return args.out if args.out is not None else args.run_dir / "plots" / f"{what}-{args.group}.png"


def _spikes_in(tr: Trace, group: str, t: tuple[int, int], i: tuple[int, int]):
    steps, ids = tr.spikes(group)
    m = (steps >= t[0]) & (steps <= t[1]) & (ids >= i[0]) & (ids <= i[1])
    return steps[m], ids[m]


# ---------------------------------------------------------------------- actions
def _info(args) -> int:
    tr = open_trace(args.run_dir)
    m = tr.manifest
    net = m.get("network", {})
    print(f"run {tr.run_id}: {tr.status}; network {net.get('name')!r} sha256 {str(net.get('hash'))[:12]}, "
          f"{m.get('steps')} steps asked, complete through step {tr.end_step}")  # fmt: skip
    print(f"  started {m.get('started')}, ended {m.get('ended')}; command: {' '.join(m.get('command', []))}")
    if m.get("error"):
        print(f"  error: {m['error']}")
    if net.get("file"):
        try:
            tr.network_bytes()
            print(f"  network file {net['file']}: sha256 matches the manifest")
        except TraceError as e:
            print(f"  network file: {e}")
    place = m["placement"]
    print(f"  {m['mapping']['n_cores']} cores, {len(place['actors'])} actors ({place['batching']} batching), "
          f"{len(tr.files)} worker files")  # fmt: skip
    print("files:")
    for f, line in zip(tr.files, tr.ends(), strict=True):
        print(f"  {line} ({f.size / 1024:.1f} KiB)")
    print("probes:")
    rows = [("probe", "kind", "ids", "recorded")]
    span = max(1, tr.end_step - tr.first_step + 1)
    for name, d in tr.probes.items():
        if d.probe.var == "spikes":
            rate = len(d.spike_steps) / span / max(1, len(d.ids)) * 1000
            rec = f"{len(d.spike_steps)} spikes ({rate:.2f} per 1000 steps per neuron)"
        else:
            rec = f"{len(d.steps)} samples (every {d.probe.every} steps)"
        rows.append((name, d.probe.var, str(len(d.ids)), rec))
    _table(rows)
    c = tr.counters
    if c is not None and len(c.steps):
        print(f"counters at step {int(c.steps[-1])} (cumulative; {len(c.steps)} samples):")
        rows = [("core", *c.core_names)]
        for core in range(c.core.shape[1]):
            v = c.core[-1, core]
            rows.append((str(core), *("?" if x < 0 else str(x) for x in v)))
        _table(rows)
        rows = [("actor", "cores", "packets", "bytes", "barrier wait s")]
        for a, actor in enumerate(c.actors):
            lk = c.link[-1, a]
            rows.append(
                (str(actor), _cores(c.actor_cores[a]), str(lk[0]), str(lk[1]), f"{c.barrier_wait_s[-1, a]:.3f}")
            )
        _table(rows)
    return 0


def _cores(cs: list[int]) -> str:
    if not cs:
        return "- (input)"
    if cs == list(range(cs[0], cs[-1] + 1)) and len(cs) > 2:
        return f"{cs[0]}..{cs[-1]}"
    return ",".join(map(str, cs[:6])) + (f",... ({len(cs)})" if len(cs) > 6 else "")


def _table(rows: list[tuple[str, ...]]) -> None:
    widths = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    for r in rows:
        print("  " + "  ".join(x.ljust(w) for x, w in zip(r, widths, strict=True)).rstrip())


def _raster(args) -> int:
    from ..trace import plots

    tr = open_trace(args.run_dir)
    n = tr.group(args.group)["n"]
    t, i = _window(tr, args.t0, args.t1), _id_range(args.ids, n, args.group)
    steps, ids = _spikes_in(tr, args.group, t, i)
    path = _out(args, "raster")
    plots.raster(path, steps, ids, title=f"Spikes of group {args.group!r} (run {tr.run_id})", t_range=t, id_range=i)
    print(f"wrote {path}: {len(steps)} spikes")
    return 0


def _state(args) -> int:
    from ..trace import plots

    tr = open_trace(args.run_dir)
    steps, ids, values = tr.state(args.group, args.var, args.compartment)
    t = _window(tr, args.t0, args.t1)
    if args.ids is None:
        cols = np.arange(min(8, len(ids)))
    else:
        want = _state_ids(args.ids, tr.group(args.group)["n"], args.group)
        pos = {int(x): k for k, x in enumerate(ids)}
        missing = [w for w in want if w not in pos]
        if missing:
            raise TraceError(f"neuron ids {missing[:5]} of group {args.group!r} are not probed for {args.var}")
        cols = np.array([pos[w] for w in want], np.int64)
    m = (steps >= t[0]) & (steps <= t[1])
    if not m.any():
        raise TraceError(f"probe of {args.var} on {args.group!r} has no sample in steps {t[0]}-{t[1]}")
    cx = f".{args.compartment}" if args.compartment else ""
    path = _out(args, "state")
    plots.series(path, steps[m], values[m][:, cols], [f"neuron {int(ids[k])}" for k in cols], var=args.var,
                 title=f"{args.var} of group {args.group!r}{cx} (run {tr.run_id}), steps {t[0]}-{t[1]}")  # fmt: skip
    print(f"wrote {path}: {len(cols)} neurons x {int(m.sum())} samples")
    return 0


def _state_ids(spec: str, n: int, group: str) -> list[int]:
    if ":" in spec:
        a, b = _id_range(spec, n, group)
        return list(range(a, b + 1))
    try:
        want = [int(x) for x in spec.split(",")]
    except ValueError:
        raise TraceError(f"--ids must be A:B or a comma list of integers, got {spec!r}") from None
    bad = [w for w in want if not 0 <= w < n]
    if bad:
        raise TraceError(f"ids {bad[:5]} are outside group {group!r} (ids 0:{n - 1})")
    return want


def _rates(args) -> int:
    from ..trace import plots

    tr = open_trace(args.run_dir)
    n = tr.group(args.group)["n"]
    t, i = _window(tr, args.t0, args.t1), _id_range(args.ids, n, args.group)
    bin_steps = args.bin if args.bin is not None else max(1, (t[1] - t[0] + 1) // 100)
    if bin_steps < 1:
        raise TraceError(f"--bin must be a positive number of steps, got {bin_steps}")
    steps, ids = _spikes_in(tr, args.group, t, i)
    path = _out(args, "rates")
    plots.rates(path, steps, ids, title=f"Spike rates of group {args.group!r} (run {tr.run_id})", t_range=t,
                id_range=i, bin_steps=bin_steps)  # fmt: skip
    print(f"wrote {path}: {len(steps)} spikes in bins of {bin_steps} steps")
    return 0


def _key(d) -> str:
    """A probe's export name: ``<target>[_<compartment>]_<var>``, reduced to [A-Za-z0-9_]."""
    where = d.probe.name.rsplit(":", 1)[0]
    return f"{re.sub(r'[^A-Za-z0-9_]+', '_', where).strip('_')}_{d.probe.var}"


def _export(args) -> int:
    tr = open_trace(args.run_dir)
    fmt = args.format or ("npz" if args.out.suffix == ".npz" else "csv")
    arrays: dict[str, np.ndarray] = {}
    for d in tr.probes.values():
        k = _key(d)
        if d.probe.var == "spikes":
            arrays[f"{k}_steps"], arrays[f"{k}_ids"] = d.spike_steps, d.spike_ids
        else:
            arrays[f"{k}_steps"], arrays[f"{k}_ids"] = d.steps, d.ids
            arrays[f"{k}_values"] = d.values if d.values is not None else np.zeros((0, len(d.ids)), np.int64)
    c = tr.counters
    if c is not None:
        arrays |= {"counters_steps": c.steps, "counters_core": c.core, "counters_link": c.link,
                   "counters_actors": np.array(c.actors, np.int64)}  # fmt: skip
    if fmt == "npz":
        args.out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.out, manifest=np.array(json.dumps(tr.manifest)), **arrays)
        print(f"wrote {args.out}: {len(arrays)} arrays through step {tr.end_step}")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    files = 0
    for d in tr.probes.values():
        k = _key(d)
        if d.probe.var == "spikes":
            _csv(args.out / f"{k}.csv", ["step", "id"], np.stack([d.spike_steps, d.spike_ids], 1))
        elif d.values is not None:
            _csv(args.out / f"{k}.csv", ["step"] + [f"id{int(x)}" for x in d.ids], np.column_stack([d.steps, d.values]))
        files += 1
    if c is not None:
        k, n_cores, _ = c.core.shape
        core_rows = np.column_stack(
            [np.repeat(c.steps, n_cores), np.tile(np.arange(n_cores), k), c.core.reshape(-1, len(c.core_names))]
        )
        _csv(args.out / "counters_cores.csv", ["step", "core", *c.core_names], core_rows)
        n_act = len(c.actors)
        link_rows = np.column_stack(
            [np.repeat(c.steps, n_act), np.tile(c.actors, k), c.link.reshape(-1, len(LINK_COUNTERS))]
        )
        _csv(args.out / "counters_actors.csv", ["step", "actor", *LINK_COUNTERS], link_rows)
        files += 2
    (args.out / "manifest.json").write_text(json.dumps(tr.manifest, indent=1))
    print(f"wrote {files} CSV files and manifest.json to {args.out} through step {tr.end_step}")
    return 0


def _csv(path: Path, header: list[str], rows: np.ndarray) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows.astype(np.int64).tolist())


# ---------------------------------------------------------------------- live tap
SHADES = " .:-=+*#%@"


def spark(ids: np.ndarray, n: int, width: int = 60) -> str:
    """One terminal row of a raster: spikes per id bin, as shades."""
    if n <= 0:
        return ""
    h = np.bincount(np.minimum(ids * width // n, width - 1), minlength=width) if len(ids) else np.zeros(width, int)
    top = max(1, int(h.max()))
    return "".join(SHADES[min(len(SHADES) - 1, int(np.ceil(x / top * (len(SHADES) - 1))))] for x in h)


class _TapView:
    """What the tap shows: a terminal line per ``every`` whole steps, a PNG of the last ``window`` steps."""

    def __init__(self, args):
        self.args = args
        self.received = 0
        self.recent: list = []  # TapSteps of the PNG window
        self.line: list = []  # TapSteps of the next terminal line
        self.png_at = 0.0

    def add(self, steps: list, n: int) -> None:
        for st in steps:
            self.received += 1
            self.line.append(st)
            if len(self.line) >= self.args.every:
                self.print_line(n)
        self.recent = (self.recent + steps)[-self.args.window :]

    def print_line(self, n: int) -> None:
        if not self.line:
            return
        k = sum(len(st.ids) for st in self.line)
        ids = np.concatenate([st.ids for st in self.line])
        print(f"steps {self.line[0].step}-{self.line[-1].step}: {k} spikes ({k / len(self.line):.2f}/step) "
              f"|{spark(ids, n)}|", flush=True)  # fmt: skip
        self.line = []

    def png(self, n: int, force: bool = False) -> None:
        if self.args.png is None or not self.recent or not (force or time.monotonic() - self.png_at >= 1.0):
            return
        from ..trace import plots

        steps = np.concatenate([np.full(len(st.ids), st.step, np.int64) for st in self.recent])
        ids = np.concatenate([st.ids for st in self.recent])
        plots.raster(self.args.png, steps, ids, title=f"Live spikes of group {self.args.group!r} (run {self.args.run})",
                     t_range=(self.recent[0].step, self.recent[-1].step), id_range=(0, max(1, n) - 1))  # fmt: skip
        self.png_at = time.monotonic()


def _run_endpoints(run: str) -> tuple[str, list[str]]:
    """``run`` as given, or, for a run directory, its run id and the workers' endpoints from mesh.json."""
    mesh = Path(run) / "mesh.json"
    if not Path(run).is_dir():
        return run, []
    if not mesh.exists():
        raise TraceError(f"{run}: no mesh.json (is it the run directory of a 'neuromesh run'?)")
    try:
        doc = json.loads(mesh.read_text())
        return doc["run_id"], list(doc["workers"].values())
    except (OSError, ValueError, KeyError, AttributeError) as e:
        raise TraceError(f"{mesh}: unreadable ({type(e).__name__}: {e})") from None


def _tap(args) -> int:
    from ..trace.tap import TapSubscriber
    from ..transport.session import session
    from ..transport.zenoh_config import mesh_config

    for name, v in (("--window", args.window), ("--every", args.every)):
        if v < 1:
            raise TraceError(f"{name} must be a positive number of steps, got {v}")
    args.run, found = _run_endpoints(args.run)
    cfg = mesh_config(connect=args.connect or found or ["tcp/127.0.0.1:7447"], base=args.config)
    view = _TapView(args)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    with session(cfg) as s:
        sub = TapSubscriber(s, args.run, args.group)
        print(f"tap: run {args.run}, group {args.group!r}: waiting for spikes (Ctrl-C stops)", flush=True)
        try:
            while not sub.done and (t_end is None or time.monotonic() < t_end):
                if args.steps is not None and view.received >= args.steps:
                    break
                time.sleep(0.05)
                view.add(sub.poll(), sub.group_size or 0)
                view.png(sub.group_size or 0)
            view.add(sub.poll(), sub.group_size or 0)
        except KeyboardInterrupt:
            pass
        finally:
            sub.close()
    view.print_line(sub.group_size or 0)
    view.png(sub.group_size or 0, force=True)
    end = "the stream ended" if sub.done else "stopped"
    print(f"tap: {view.received} whole steps received, {sub.incomplete} incomplete; {end}", flush=True)
    return 0


ACTIONS = {"info": _info, "raster": _raster, "state": _state, "rates": _rates, "export": _export, "tap": _tap}
