"""zenoh session configs for the mesh: peers on explicit endpoints, nothing discovered by multicast.

Every session of a run is a zenoh *peer* with multicast scouting off and explicit ``listen`` /
``connect`` endpoints (``tcp/127.0.0.1:<free port>`` for local runs), so a run never talks to anything
it was not told about and two runs on one machine never meet. Gossip is off by default: the launcher
wires the full mesh itself (worker k connects to the launcher and to workers 0..k-1). Runs across hosts
may turn gossip on so that workers joining through one rendezvous peer find each other
(docs/deploy.md). Settings, measured in ../shared/notes/zenoh.md §5:

* ``lease`` decides how fast a silent peer (SIGSTOP, link down) is declared lost; keep_alive 4.
* BLOCK congestion control can freeze a ``put`` towards a stalled peer for ``wait_before_close``
  (5 s by default), so it is cut to half the lease: a hung peer cannot hold the event loop past the
  moment its liveliness token expires.
* zenoh's threads are not set here but by ``session.session`` (ZENOH_RUNTIME, read when a process
  opens its first session): every runtime handed over to an app pool of two threads.
* connect retries every 50-200 ms (default 1-4 s) so that workers started in any order link up
  quickly, and ``open`` returns at once instead of waiting 0.5 s for peers not up yet (measured): the
  run's own start-up barrier (liveliness tokens) is what waits.
"""

from __future__ import annotations

import json
import re
import socket
from collections.abc import Iterable
from pathlib import Path

import zenoh

DEFAULT_LEASE_MS = 2000
KEEP_ALIVE = 4
RETRY = {"period_init_ms": 50, "period_max_ms": 200, "period_increase_factor": 1.5}


def free_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """``n`` distinct TCP ports that were free a moment ago (all held open together while choosing)."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            socks.append(s)
            s.bind((host, 0))
        return [s.getsockname()[1] for s in socks]
    except OSError as e:  # "[Errno 99] Cannot assign requested address" names neither the host nor why
        raise OSError(f"cannot listen on host {host!r} ({e.strerror}): is it an address of this machine?") from None
    finally:
        for s in socks:
            s.close()


def tcp(host: str, port: int) -> str:
    return f"tcp/{host}:{port}"


def read_config(path: str | Path) -> zenoh.Config:
    """A zenoh JSON5 config file; a missing or malformed one is a one-line ValueError naming it (zenoh's
    own error spans lines and ends with a place in zenoh's Rust source, which says nothing to the user)."""
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as e:
        msg = str(e)
        pos, expected = re.search(r"--> (\d+):(\d+)", msg), re.search(r"= (.+?)( at \S+\.rs:\d+)?\.?$", msg, re.M)
        if pos and expected:  # a JSON5 syntax error
            why = f"line {pos[1]}, column {pos[2]}: {expected[1]}"
        else:
            why = re.sub(r" at \S+\.rs:\d+\.?$", "", msg.strip().splitlines()[-1])
        raise ValueError(f"zenoh config {path}: {why}") from None


def mesh_config(
    *,
    listen: Iterable[str] = (),
    connect: Iterable[str] = (),
    lease_ms: int = DEFAULT_LEASE_MS,
    gossip: bool = False,
    base: str | Path | None = None,
    shm: bool = True,
    extra: dict | None = None,
) -> zenoh.Config:
    """A peer config. ``base`` is a zenoh JSON5 file (e.g. deploy/secure/*.json5: TLS, credentials,
    ACL); the mesh settings are laid over it. Endpoints given here replace the file's; without a file
    and without endpoints the session listens nowhere (zenoh's default would be every interface)."""
    if not isinstance(lease_ms, int) or lease_ms < 100:
        raise ValueError(f"lease must be an integer >= 100 ms, got {lease_ms!r}")
    cfg = read_config(base) if base is not None else zenoh.Config()
    listen, connect = list(listen), list(connect)
    settings: dict = {
        "mode": "peer",
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": gossip,
        "transport/link/tx/lease": lease_ms,
        "transport/link/tx/keep_alive": KEEP_ALIVE,
        "transport/link/tx/queue/congestion_control/block/wait_before_close": lease_ms * 500,  # µs
        "connect/retry": RETRY,
        "listen/retry": RETRY,
        "open/return_conditions": {"connect_scouted": False, "declares": False},
    }
    if listen or base is None:
        settings["listen/endpoints"] = listen
    if connect or base is None:
        settings["connect/endpoints"] = connect
    if not shm:
        settings["transport/shared_memory/enabled"] = False
    settings.update(extra or {})
    for key, value in settings.items():
        cfg.insert_json5(key, json.dumps(value))
    return cfg
