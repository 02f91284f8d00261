"""The sensor gateway: sensor streams on their own clocks -> input spikes on the mesh's step clock.

Step t covers the time [t0 + (t-1)·dt, t0 + t·dt). At each step the gateway holds the latest valid
sample of each stream (zero-order hold, never looking ahead) and asks its encoders which input
neurons fire. It is one more upstream actor of the mesh (``GatewaySource``), so the mesh never runs
ahead of its input.

Input policy (every case counted in ``counters``; nothing is silently reordered or invented):

  * odometry ω that is NaN or ±inf: the sample is dropped (``odom_nonfinite``); the previous value holds.
  * depth NaN: a dropout ray (``depth_nan_rays``); ±inf or beyond range_max: "nothing within range"
    (``depth_far_rays``); negative, or below range_min: invalid, treated as a dropout
    (``depth_invalid_rays``).
  * a scan whose length differs from the bearings: rejected with ``GatewayInputError`` (a push API
    caller gets the error; the frame is not used).
  * a stamp earlier than the previous one of its stream: the sample is dropped (``*_backwards``).
  * a stamp that is NaN or infinite: the sample is dropped (``*_bad_stamp``); it cannot be placed in time.
  * a gap longer than the stream's timeout: after the timeout the stream counts as stale — ω = 0 for
    odometry (``odom_stale_steps``), no depth evidence for scans (``scan_stale_steps``) — until data
    resume; a jump forward is otherwise fine (the hold covers it).
  * paced by the wall clock (``GatewaySource(realtime=True)``), how far the mesh lags the clock, in ms,
    the largest (``realtime_lag_max_ms``) and the last (``realtime_lag_end_ms``). In one process that is
    the time between a block's last step's due time and its encoding (the batch steps it at once). On
    processes the source leads the mesh, so it is measured as each block is encoded, and once more when
    the run ends, from the last step the receivers are known to have completed (their tokens come every
    16 steps: up to 16 ms more). A start-up delay leaves a constant lag of a few ms; a mesh slower than
    real time leaves a growing one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..mapping import Mapping
from ..network import Network
from ..runtime.source import Source
from .assemble import assemble
from .depth import DepthBins
from .encoders import PhaseEncoder, SignedRateEncoder, level_neurons
from .recording import Recording, stamp_span
from .streams import LiveStreams


class GatewayInputError(ValueError):
    pass


@dataclass(frozen=True)
class Pulse:
    """Drive ``ids`` of an input group at every step in [first, last] (e.g. an initial bump)."""

    group: str
    ids: tuple[int, ...]
    first: int
    last: int


@dataclass
class GatewayConfig:
    dt: float = 0.001  # seconds per step
    speed_unit: float = np.radians(5.0)  # radians of rotation per speed-cell spike
    sensory_period: int = 1  # the cycle (steps) of the sensory and inverse phases below
    sensory_phases: tuple[int, ...] = (0,)  # phases of that cycle at which sensory neurons fire while observed
    inverse_phases: tuple[int, ...] = (0,)
    place_period: int = 4
    place_phase: int = 1
    odom_timeout: float = 0.2  # s without odometry before ω counts as 0
    scan_timeout: float = 0.3  # s without a scan before depth counts as missing
    groups: dict[str, str] = field(
        default_factory=lambda: {"speed": "speed", "sensory": "sensory", "inverse": "inverse", "place": "place"}
    )
    # (role, phase) -> input group: at that phase the sensory or inverse spikes go to a group of their own
    # instead of ``groups[role]``. A network whose readers of the view listen at different phases gives each
    # phase its own input neurons, so a spike reaches only the synapses that can use it (a spike on an
    # axon reaches every synapse of that axon)
    phase_groups: dict[tuple[str, int], str] = field(default_factory=dict)
    pulses: tuple[Pulse, ...] = ()

    def __post_init__(self) -> None:
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ValueError(f"GatewayConfig.dt must be a positive number of seconds, got {self.dt}")
        for name in ("odom_timeout", "scan_timeout", "speed_unit"):
            v = getattr(self, name)
            if not (v > 0 and np.isfinite(v)):
                raise ValueError(f"GatewayConfig.{name} must be positive and finite, got {v}")
        if not (isinstance(self.sensory_period, int) and self.sensory_period >= 1):
            raise ValueError(f"GatewayConfig.sensory_period must be a positive integer, got {self.sensory_period}")
        for (role, phase), group in self.phase_groups.items():
            phases = {"sensory": self.sensory_phases, "inverse": self.inverse_phases}.get(role)
            if phases is None:
                raise ValueError(f"GatewayConfig.phase_groups: role {role!r} must be 'sensory' or 'inverse'")
            if phase not in phases:
                raise ValueError(f"GatewayConfig.phase_groups: {role} does not fire at phase {phase} "
                                 f"(its phases are {phases}); group {group!r} would never fire")  # fmt: skip


class _Stream:
    """One sensor stream's samples, consumed in stamp order with drop counting."""

    def __init__(self, t, name: str, counters: dict):
        self.t, self.name, self.counters = t, name, counters
        self.i = 0  # next sample
        self.last_t = -np.inf
        self.current: int | None = None  # index of the held sample

    def take(self, now: float, ok) -> tuple[np.ndarray, np.ndarray]:
        """Consume every sample with stamp <= now (``ok(i)`` filters invalid ones); return (stamps, indices)
        of the held sample before them followed by the accepted ones, for per-step lookups."""
        stamps, idx = ([self.last_t], [self.current]) if self.current is not None else ([], [])
        while self.i < len(self.t):
            i = self.i
            if not np.isfinite(self.t[i]):  # before the <= test, which a NaN would fail forever
                self.i += 1
                self.counters[f"{self.name}_bad_stamp"] += 1
                continue
            if self.t[i] > now:
                break
            self.i += 1
            if self.t[i] < self.last_t:
                self.counters[f"{self.name}_backwards"] += 1
                continue
            if not ok(i):
                continue
            self.last_t = self.t[i]
            self.current = i
            stamps.append(self.last_t)
            idx.append(i)
        return np.array(stamps, np.float64), np.array(idx, np.int64)

    @staticmethod
    def held(stamps: np.ndarray, now: np.ndarray, timeout: float) -> tuple[np.ndarray, np.ndarray]:
        """Per step: position (in ``stamps``) of the sample held at ``now`` (-1: none yet), and whether it is
        fresh (at most ``timeout`` old)."""
        k = np.searchsorted(stamps, now, side="right") - 1
        fresh = k >= 0
        fresh[fresh] = now[fresh] - stamps[k[fresh]] <= timeout
        return k, fresh


class SensorGateway:
    """Encodes a Recording into input spikes, step by step (see the module docstring for the policy)."""

    def __init__(self, net: Network, recording: Recording | LiveStreams, bins: DepthBins,
                 config: GatewayConfig | None = None, t0: float | None = None):  # fmt: skip
        """``recording``: a Recording, or LiveStreams filled while the mesh runs; ``t0`` is the sensor time at
        the start of step 1 (default: the recording's first stamp; for live streams, pass the clock's now)."""
        self.config = config = config or GatewayConfig()
        self.rec, self.bins, self.net = recording, bins, net
        g = config.groups
        for role, name in g.items():
            if name not in net.groups or not net.groups[name].is_input:
                raise ValueError(f"gateway: role {role!r} needs an input group {name!r} in the network")
        need = {"speed": 2, "sensory": bins.n_bins * bins.n_levels, "inverse": bins.n_bins * bins.n_levels}
        for role, n in need.items():
            if net.groups[g[role]].n != n:
                raise ValueError(f"gateway: input group {g[role]!r} ({role}) must have {n} neurons, has "
                                 f"{net.groups[g[role]].n}")  # fmt: skip
        for (role, phase), name in config.phase_groups.items():
            if name not in net.groups or not net.groups[name].is_input:
                raise ValueError(f"gateway: {role} at phase {phase} needs an input group {name!r} in the network")
            if net.groups[name].n != need[role]:
                raise ValueError(f"gateway: input group {name!r} ({role} at phase {phase}) must have {need[role]} "
                                 f"neurons, has {net.groups[name].n}")  # fmt: skip
        for p in config.pulses:
            if p.group not in net.groups or not net.groups[p.group].is_input:
                raise ValueError(f"gateway: pulse group {p.group!r} is not an input group of the network")
        self.counters = {k: 0 for k in ("odom_nonfinite", "odom_backwards", "scan_backwards", "odom_bad_stamp",
                                        "scan_bad_stamp", "depth_nan_rays", "depth_far_rays", "depth_invalid_rays",
                                        "odom_stale_steps", "scan_stale_steps", "realtime_lag_max_ms",
                                        "realtime_lag_end_ms")}  # fmt: skip
        self.t0 = t0 if t0 is not None else stamp_span(recording.odom_t, recording.scan_t)[0]
        self.speed = SignedRateEncoder(config.speed_unit, config.dt)
        self.place = PhaseEncoder(config.place_period, config.place_phase)
        self._odom = _Stream(recording.odom_t, "odom", self.counters)
        self._scan = _Stream(recording.scan_t, "scan", self.counters)
        self._encoded: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # scan index -> (sensory, inverse) ids
        # what assemble() needs that never changes: per phase of the view's cycle, the (role, group base) of
        # each role firing then (0: sensory, 1: inverse), and the pulses' gids
        base = {name: grp.base for name, grp in net.groups.items()}
        rules = [[(r, base[config.phase_groups.get((role, ph), g[role])]) for r, (role, phases)
                  in enumerate((("sensory", config.sensory_phases), ("inverse", config.inverse_phases)))
                  for p in phases if p == ph] for ph in range(config.sensory_period)]  # fmt: skip
        self._rules_ptr = np.cumsum([0] + [len(r) for r in rules]).astype(np.int64)
        self._rules = np.array([x for r in rules for x in r], np.int64).reshape(-1, 2)
        self._pulse_ptr = np.cumsum([0] + [len(q.ids) for q in config.pulses]).astype(np.int64)
        self._pulse_gids = np.array([base[q.group] + i for q in config.pulses for i in q.ids], np.int64)
        self._pulse_steps = np.array([(q.first, q.last) for q in config.pulses], np.int64).reshape(-1, 2)
        self._speed_base, self._place_base = base[g["speed"]], base[g["place"]]
        driven = {g[role] for role in ("speed", "sensory", "inverse", "place")}
        self._driven = sorted(driven | set(config.phase_groups.values()) | {q.group for q in config.pulses})

    # -------------------------------------------------------------- validation helpers
    def _odom_ok(self, i: int) -> bool:
        if not np.isfinite(self.rec.odom_omega[i]):
            self.counters["odom_nonfinite"] += 1
            return False
        return True

    def _scan_ok(self, i: int) -> bool:
        self._check_length(self.rec.scans[i])
        return True

    def _check_length(self, scan) -> None:
        if self.rec.ray_bearings is None or np.shape(scan)[-1:] != self.rec.ray_bearings.shape:
            n = 0 if self.rec.ray_bearings is None else self.rec.ray_bearings.size
            raise GatewayInputError(f"gateway: scan has {np.shape(scan)[-1]} rays, the camera has {n} bearings")

    def _encode(self, scans: list[int]) -> None:
        """The sensory and inverse neurons of the scans ``scans`` (indices), discretised together: one scan
        at a time cost ~100 us of small numpy calls, most of the gateway's time in a free-running run."""
        levels = self.levels_of(np.stack([np.asarray(self.rec.scans[i], np.float64) for i in scans]))
        for i, lev in zip(scans, levels, strict=True):
            self._encoded[i] = level_neurons(lev, self.bins.n_levels)

    def levels_of(self, scan: np.ndarray) -> np.ndarray:
        """Validate a scan (policy above), or a stack of scans (one a row), and discretise it."""
        scan = np.asarray(scan, dtype=np.float64)
        self._check_length(scan)
        nan = np.isnan(scan)
        invalid = ~nan & ((scan < self.rec.range_min) | (scan == -np.inf))
        far = ~nan & ~invalid & (scan > self.rec.range_max)
        self.counters["depth_nan_rays"] += int(nan.sum())
        self.counters["depth_invalid_rays"] += int(invalid.sum())
        self.counters["depth_far_rays"] += int(far.sum())
        clean = np.where(invalid, np.nan, np.where(far, np.inf, scan))
        return self.bins.levels(clean, self.rec.ray_bearings)

    # -------------------------------------------------------------- the step
    def step_time(self, t: int) -> float:
        """Sensor time at the end of step t (the latest stamp step t may use)."""
        return self.t0 + t * self.config.dt

    def gids_block(self, t0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Which input neurons fire at steps t0 .. t0+n-1, as gids: (ptr (n+1,), gids sorted within each step).

        Blocks must follow each other (state: the streams' positions, the speed encoder). One step is a
        block of one; a free-running run asks for whole blocks, so the cost per step is a few numpy calls
        deciding what drives each step, and one compiled pass expanding that (assemble).
        """
        c = self.config
        steps = np.arange(t0, t0 + n, dtype=np.int64)
        now = self.t0 + steps * c.dt
        # odometry -> speed cells (zero-order hold; stale after the timeout)
        stamps, idx = self._odom.take(now[-1], self._odom_ok)
        k, fresh = _Stream.held(stamps, now, c.odom_timeout)
        omega = np.zeros(n)
        if fresh.any():
            held = idx[k[fresh]]
            om = self.rec.odom_omega  # an array (Recording) or a growing list (LiveStreams): index, don't copy
            omega[fresh] = om[held] if isinstance(om, np.ndarray) else [om[i] for i in held.tolist()]
        self.counters["odom_stale_steps"] += int((~fresh).sum())
        cells = self.speed.block(omega)
        speed = np.where(cells >= 0, self._speed_base + cells, -1)
        # depth -> sensory / inverse neurons at their phases, from the held scan
        self._encoded = {i: e for i, e in self._encoded.items() if i == self._scan.current}  # older ones are done
        stamps, idx = self._scan.take(now[-1], self._scan_ok)
        new = [i for i in idx.tolist() if i not in self._encoded]
        if new:
            self._encode(new)
        k, fresh = _Stream.held(stamps, now, c.scan_timeout)
        self.counters["scan_stale_steps"] += int((~fresh).sum())
        encoded = [a for i in idx.tolist() for a in self._encoded[i]]  # slot j: (sensory, inverse) of idx[j]
        enc_ptr = np.cumsum([0] + [len(a) for a in encoded]).astype(np.int64)
        enc_ids = np.concatenate(encoded).astype(np.int64) if encoded else np.zeros(0, np.int64)
        # the active place cell at its phase
        place = np.full(n, -1, np.int64)
        on = np.nonzero(steps % c.place_period == c.place_phase)[0]
        if len(on):
            places = np.asarray(self.rec.place_at(now[on]), np.int64)
            n_places = self.net.groups[c.groups["place"]].n
            bad = (places < 0) | (places >= n_places)
            if bad.any():
                raise GatewayInputError(
                    f"gateway: the recording's place {int(places[bad][0])} has no place cell (have {n_places})"
                )
            place[on] = self._place_base + places
        return assemble(speed, place, np.where(fresh, k, -1), steps % c.sensory_period, self._rules_ptr,
                        self._rules, enc_ptr, enc_ids, self._pulse_steps - t0, self._pulse_ptr,
                        self._pulse_gids)  # fmt: skip

    def block(self, t0: int, n: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """gids_block per input group: (step offsets, neuron ids), sorted by step, then id; only the groups
        with spikes."""
        ptr, gids = self.gids_block(t0, n)
        offs = np.repeat(np.arange(n), np.diff(ptr))
        out = {}
        for name in self._driven:
            grp = self.net.groups[name]
            m = (gids >= grp.base) & (gids < grp.base + grp.n)
            if m.any():
                out[name] = (offs[m], gids[m] - grp.base)
        return out

    def spikes_at(self, t: int) -> dict[str, np.ndarray]:
        """Input-group neuron ids that fire at step t (a block of one step)."""
        return {group: ids for group, (_, ids) in self.block(t, 1).items()}

    def gids_at(self, t: int) -> np.ndarray:
        return self.gids_block(t, 1)[1]


MESH_BLOCK = 64  # steps a free-running GatewaySource encodes at once for a mesh that asks one at a time


class GatewaySource(Source):
    """The gateway as the mesh's input actor. With ``realtime``, no step is encoded before the wall clock
    reaches its time (the start time + t·dt), so the mesh follows a live robot instead of running ahead of
    the data it has not received yet (free-running otherwise, e.g. for recordings).

    Paced, it still hands a fused batch (one process) blocks, of at most ``block_s`` (10 ms) of steps, each
    encoded once its last step is due. Stepping one step at a time paid the mesh's Python cost every
    millisecond and ran below real time here (880-999 steps/s, `neuromesh gateway --ros2`); a block pays
    it once. The price is latency: a block's first step is encoded up to ``block_s`` after its time, and a
    sample that arrives up to that late still counts for the steps it is stamped in.

    On a mesh of processes the source actor asks for one step at a time (``spikes_for``), and is served
    from a block encoded at once all the same: ``max_block`` steps paced, ``MESH_BLOCK`` free-running. One
    step at a time, the numpy calls that decide a block (their cost hardly depends on its length) took
    54 % of the gateway process's Python in ``neuromesh slam --workers 2 --gateway-process``."""

    def __init__(self, mapping: Mapping, n_gids: int, gateway: SensorGateway, realtime: bool = False,
                 block_s: float = 0.01):  # fmt: skip
        super().__init__(mapping, n_gids)
        if not (block_s > 0 and np.isfinite(block_s)):
            raise ValueError(f"GatewaySource.block_s must be a positive number of seconds, got {block_s}")
        self.gateway, self.realtime = gateway, realtime
        if realtime:
            self.max_block = max(1, int(round(block_s / gateway.config.dt)))
        self._start: float | None = None
        # the block spikes_for serves from: ptr, gids, its first step
        self._held = (np.zeros(1, np.int64), np.zeros(0, np.int64), 0)

    @property
    def paced(self) -> bool:  # Source.paced: its envelopes are never held for bundles
        return self.realtime

    def _pace(self, t: int) -> None:
        """Wait until step t is due, and count how late it is encoded."""
        now = time.monotonic()
        if self._start is None:
            self._start = now - t * self.gateway.config.dt
            if isinstance(self.gateway.rec, LiveStreams):  # live stamps are wall-clock: start with the mesh
                self.gateway.t0 = time.time() - t * self.gateway.config.dt
        due = self._start + t * self.gateway.config.dt
        if due > now:
            time.sleep(due - now)
        self._lag(now, t if self.receivers_done is None else self.receivers_done())

    def _lag(self, now: float, step: int) -> None:
        """Count how late ``step`` is at ``now`` (see the module's lag counters)."""
        c = self.gateway.counters
        lag_ms = max(0, round((now - self._start - step * self.gateway.config.dt) * 1000))
        c["realtime_lag_end_ms"], c["realtime_lag_max_ms"] = lag_ms, max(lag_ms, c["realtime_lag_max_ms"])

    def caught_up(self) -> None:
        if self.realtime and self._start is not None and self.receivers_done is not None:
            self._lag(time.monotonic(), self.receivers_done())

    def block(self, t0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        if self.realtime:
            self._pace(t0 + n - 1)
        ptr, gids = self.gateway.gids_block(t0, n)
        return ptr, self.lut[gids]

    def spikes_for(self, t: int) -> np.ndarray:
        ptr, gids, first = self._held
        i = t - first
        if not 0 <= i < len(ptr) - 1:  # the next block (the mesh asks for steps in order)
            n = self.max_block if self.realtime else MESH_BLOCK
            if self.last is not None:
                n = max(1, min(n, self.last - t + 1))
            if self.realtime:
                self._pace(t + n - 1)
            ptr, gids = self.gateway.gids_block(t, n)
            self._held, i = (ptr, gids, t), 0
        return gids[ptr[i] : ptr[i + 1]]

    def stats(self) -> dict[str, int]:
        return dict(self.gateway.counters)
