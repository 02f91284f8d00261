"""The SLAM run's pictures: heading vs ground truth, learned vs true map, Bayesian inference, raster."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import decode  # noqa: E402
from .run import GROUPS, SlamRun  # noqa: E402


def _unwrapped_line(deg: np.ndarray) -> np.ndarray:
    """deg in [0, 360) with NaN where it wraps, so a line is not drawn across the plot at 360 -> 0."""
    out = np.asarray(deg, dtype=float).copy()
    out[1:][np.abs(np.diff(out)) > 180] = np.nan
    return out


def odometry_alone(run: SlamRun) -> np.ndarray:
    """The heading at run.t by integrating the recorded angular speed from the true start: what odometry
    without vision gives (the comparison the heading plot draws)."""
    rec = run.recording
    ok = np.isfinite(rec.odom_t) & np.isfinite(rec.odom_omega)
    t, w = rec.odom_t[ok], rec.odom_omega[ok]
    angle = np.concatenate([[0.0], np.cumsum(w[:-1] * np.diff(t))])  # each sample held until the next
    return rec.heading_at([run.t0])[0] + np.interp(run.t, t, angle)


def correction_spans(run: SlamRun) -> list[tuple[float, float]]:
    """The times (s, on the heading plot's axis) when the visual correction was on: a place's first turn
    goes uncorrected (build.correction_windows)."""
    if not len(run.t):
        return []
    dt, start = run.params.dt, run.t[0]
    return [(run.t0 + (a - 1) * dt - start, run.t0 + b * dt - start) for a, b in run.correction]


def _mean(x: np.ndarray) -> float:
    """nanmean, quietly nan for a run stopped before its first decoding window (no samples)."""
    x = np.asarray(x, np.float64)
    return float(np.nanmean(x)) if np.isfinite(x).any() else float("nan")


def heading_plot(run: SlamRun, path: Path) -> None:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    t = run.t - run.t[0] if len(run.t) else run.t  # empty: stopped before one decoding window had run
    a1.plot(t, np.degrees(decode.wrap(run.heading)) % 360, ".", ms=2, label="SNN (HD population vector)")
    if run.truth is not None:
        a1.plot(t, _unwrapped_line(np.degrees(run.truth) % 360), "-", lw=1, color="k", label="ground truth")
        a2.plot(t, run.error_deg, lw=1, color="tab:red", label="SNN")
        a2.axhline(_mean(run.error_deg), ls="--", color="tab:red", lw=0.8,
                   label=f"SNN mean {_mean(run.error_deg):.1f} deg")  # fmt: skip
        odo = np.degrees(np.abs(decode.wrap(odometry_alone(run) - run.truth)))
        a2.plot(t, odo, lw=1, color="0.5", label=f"odometry alone (integrated), mean {_mean(odo):.1f} deg")
        for i, (x0, x1) in enumerate(correction_spans(run)):
            a2.axvspan(x0, x1, color="tab:green", alpha=0.12, lw=0, label="visual correction on" if i == 0 else None)
        a2.legend(loc="upper left", fontsize=8)
    a1.set_ylabel("heading (deg)")
    a1.set_ylim(0, 360)
    a1.legend(loc="upper right", fontsize=8)
    where = f"environment {run.env.name}" if run.env is not None else "recorded run"
    a1.set_title(f"Heading, {where} ({run.window} ms window)")
    a2.set_ylabel("|error| (deg)")
    a2.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def map_plot(run: SlamRun, path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.6))
    x0, y0, x1, y1 = run.env.bounds
    for ax, grid, title in ((axes[0], run.map_grid, f"learned (IoU {run.metrics.get('map_iou', np.nan):.2f})"),
                            (axes[1], run.true_grid, "ground truth (visible within range)")):  # fmt: skip
        ax.imshow(grid, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys", vmin=0, vmax=1)
        for seg in run.env.segments():
            ax.plot(seg[[0, 2]], seg[[1, 3]], color="tab:blue", lw=0.8)
        places = np.asarray(run.env.places)
        ax.plot(places[:, 0], places[:, 1], "o", color="tab:orange", ms=3)
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.suptitle(f"Map, environment {run.env.name} (20 x 20 grid)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def bayes_plot(run: SlamRun, path: Path) -> None:
    """OL and BI activity around one moment, with the optimal Gaussian product; differences over time."""
    p, r = run.params, run.result
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6.5))
    ang = np.degrees(np.arange(p.n_hd) * 2 * np.pi / p.n_hd)
    win = 2 * run.window
    counts = {g: decode.counts_in_windows(r[f"{g}:spikes"].spike_steps, r[f"{g}:spikes"].spike_ids, p.n_hd,
                                          run.steps, win) for g in ("hd", "ol", "bi")}  # fmt: skip
    k = int(np.argmax(counts["bi"].sum(1))) if counts["bi"].size else 0
    for g, c in counts.items():
        if len(c):  # HD wide and pale: BI sits on the HD bump and would hide a thin line
            a1.plot(ang, c[k] / max(1, c[k].max()), label=f"{g.upper()} (normalised)",
                    **({"lw": 4, "alpha": 0.45} if g == "hd" else {}))  # fmt: skip
    if run.bayes:
        _, opt, got, g1, g2 = min(run.bayes, key=lambda b: abs(b[0] - k))
        xs = np.linspace(0, 360, 721)
        for g, lab, st in ((opt, "optimal product N3", "--"), (got, "decoded BI", ":")):
            d = np.degrees(decode.wrap(np.radians(xs) - g.mean))
            a1.plot(xs, np.exp(-0.5 * (d / max(np.degrees(g.std), 1e-3)) ** 2), st, label=lab)
        dm = [np.degrees(abs(decode.wrap(o.mean - b.mean))) for _, o, b, *_ in run.bayes]
        ds = [np.degrees(abs(o.std - b.std)) for _, o, b, *_ in run.bayes]
        a2.plot(dm, label="|mean difference|")
        a2.plot(ds, label="|std difference|")
        a2.legend()
    a1.set_xlabel("heading (deg)")
    a1.set_ylabel("activity")
    if a1.get_legend_handles_labels()[0]:  # nothing to label when no window had BI activity
        a1.legend(fontsize=7)
    a1.set_title("Bayesian inference: HD x OL -> BI")
    a2.set_xlabel(f"window ({win} ms each, windows with BI activity)")
    a2.set_ylabel("deg")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def raster_plot(run: SlamRun, path: Path, seconds: float = 2.0) -> None:
    r, p = run.result, run.params
    last = run.steps
    first = max(1, last - int(seconds / p.dt))
    groups = [g for g in GROUPS if f"{g}:spikes" in r.probes]
    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 1.3 * len(groups) + 1), sharex=True)
    for ax, g in zip(np.atleast_1d(axes), groups, strict=True):
        d = r[f"{g}:spikes"]
        m = (d.spike_steps >= first) & (d.spike_steps <= last)
        ax.plot(d.spike_steps[m] * p.dt, d.spike_ids[m], "|", ms=2, color="k")
        ax.set_ylabel(g, rotation=0, ha="right")
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.suptitle(f"Spike raster, last {seconds:g} s")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_all(run: SlamRun, out: Path) -> list[Path]:
    """Every PNG of a run (the map only where the world is known)."""
    out.mkdir(parents=True, exist_ok=True)
    plots = {"heading.png": heading_plot, "bayes.png": bayes_plot, "raster.png": raster_plot}
    if run.env is not None:
        plots["map.png"] = map_plot
    for name, f in plots.items():
        f(run, out / name)
    return [out / n for n in plots]
