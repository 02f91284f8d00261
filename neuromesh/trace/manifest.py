"""The run directory's ``manifest.json``: what ran, where, with what, and whether it finished.

Written when the run starts (``status: "running"``) and rewritten when it ends (``"complete"``,
``"stopped"`` when asked to end early at ``last_step``, or ``"failed"`` with the error), each time
through a temporary file and ``os.replace``, so a reader always sees a whole manifest. A run that was
killed keeps ``"running"``; its trace files say how far each worker got. Fields: docs/trace-format.md.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import secrets
import sys
from pathlib import Path

import numpy as np

from ..network import Network, Probe
from .frames import TraceFormatError
from .probes import probe_ids
from .writer import worker_file

FORMAT = "neuromesh-run"
VERSION = 1
MANIFEST = "manifest.json"
NETWORK_FILE = "network.nmnet"
STATUSES = ("running", "complete", "stopped", "failed")


def new_run_id() -> str:
    """A run id that is a valid zenoh key chunk and sorts by start time."""
    return _dt.datetime.now().strftime("%Y%m%d-%H%M%S-") + secrets.token_hex(3)


def now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in ("neuromesh", "numpy", "msgpack", "numba", "eclipse-zenoh"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def probe_specs(net: Network) -> list[dict]:
    """The network's probes as plain data, with ``n`` (how many ids each reports) resolved."""
    return [{"name": p.name, "target": p.target, "var": p.var, "compartment": p.compartment,
             "ids": None if p.ids is None else list(p.ids), "every": p.every, "n": len(probe_ids(net, p))}
            for p in net.probes]  # fmt: skip


def probes_of(specs: list[dict]) -> tuple[list[Probe], list[np.ndarray]]:
    """Back from ``probe_specs``: the probes and the ids each reports."""
    probes, ids = [], []
    for s in specs:
        probes.append(Probe(s["target"], s["var"], s["compartment"], None if s["ids"] is None else tuple(s["ids"]),
                            s["every"]))  # fmt: skip
        ids.append(np.arange(s["n"]) if s["ids"] is None else np.array(s["ids"], np.int64))
    return probes, ids


def build_manifest(*, run_id: str, net: Network, network_hash: str, network_file: str | None, mapping, plan,
                   steps: int, batching: str, workers: list[int], trace: dict, seeds: dict | None = None,
                   meta: dict | None = None) -> dict:  # fmt: skip
    """Everything needed to know what a trace is a trace of (placement included: counters are per core)."""
    groups = {
        g.name: {"n": g.n, "input": g.is_input, "base": g.base, "compartments": [] if g.is_input else g.neuron.order}
        for g in net.groups.values()
    }
    return {
        "format": FORMAT,
        "version": VERSION,
        "run_id": run_id,
        "status": "running",
        "started": now(),
        "ended": None,
        "error": None,
        "steps": steps,
        "last_step": None,
        "command": list(sys.argv),
        "versions": versions(),
        "network": {
            "name": net.name,
            "hash": network_hash,
            "file": network_file,
            "n_gids": net.n_gids,
            "n_synapses": net.n_synapses,
        },  # fmt: skip
        "seeds": {"network": net.seed, **(seeds or {})},
        "groups": groups,
        "connections": {c.name: {"n": len(c.pre), "src": c.src, "dst": c.dst} for c in net.connections.values()},
        "probes": probe_specs(net),
        "mapping": {
            "n_cores": mapping.n_cores,
            "n_ports": mapping.n_ports,
            "core_groups": mapping.core_groups,
            "core_sizes": [len(mapping.cores_gids[c]) for c in range(mapping.n_total)],
        },  # fmt: skip
        "placement": {
            "batching": batching,
            "actors": [
                {
                    "actor": a,
                    "worker": int(plan.actor_worker[a]),
                    "cores": [int(c) for c in plan.actor_cores[a]],
                    "source": a == plan.source,
                }
                for a in range(plan.n_actors)
            ],  # fmt: skip
        },
        "trace": trace,
        "workers": [{"worker": w, "file": worker_file(w)} for w in workers],
        "meta": meta or {},
    }


def write_manifest(run_dir: str | Path, manifest: dict) -> Path:
    """Write (or replace) the manifest atomically."""
    run_dir = Path(run_dir)
    path = run_dir / MANIFEST
    tmp = run_dir / f".{MANIFEST}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(manifest, indent=1))
    os.replace(tmp, path)
    return path


def finish_manifest(run_dir: str | Path, manifest: dict, status: str, last_step: int | None, error: str | None = None):
    if status not in STATUSES:
        raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
    manifest.update(status=status, ended=now(), last_step=last_step, error=error)
    return write_manifest(run_dir, manifest)


def read_manifest(run_dir: str | Path) -> dict:
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise TraceFormatError(f"{run_dir}: no such run directory")
    if not run_dir.is_dir():
        raise TraceFormatError(f"{run_dir}: not a directory (a run directory holds {MANIFEST} and worker files)")
    path = run_dir / MANIFEST
    if not path.exists():
        raise TraceFormatError(f"{run_dir}: not a run directory (no {MANIFEST})")
    try:
        m = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise TraceFormatError(f"{path}: unreadable manifest ({e})") from None
    if not isinstance(m, dict) or m.get("format") != FORMAT:
        raise TraceFormatError(f"{path}: not a {FORMAT} manifest")
    if m.get("version") != VERSION:
        raise TraceFormatError(f"{path}: {FORMAT} version {m.get('version')!r}; this build reads version {VERSION}")
    missing = [k for k in ("run_id", "status", "probes", "groups", "workers", "mapping", "placement") if k not in m]
    if missing:
        raise TraceFormatError(f"{path}: manifest lacks {', '.join(missing)}")
    return m
