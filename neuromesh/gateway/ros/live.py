"""Live ROS 2 topics over zenoh, as rmw_zenoh carries them, delivered to plain Python callbacks.

What a sample must pass before a callback sees it (each failure is dropped and counted per topic in
``drops``): the key's type name must be the expected type (``wrong_type``) and its hash the type's
RIHS01 hash, or Humble's ``TypeHashNotSupported`` (``wrong_type_hash``); it must carry an rmw_zenoh
attachment (``no_attachment``, as rmw_zenoh itself drops those) that parses (``bad_attachment``); the
payload must decode as CDR (``decode_error``); its stamp must not go backwards (``backwards``, see
policy.py; an unset header stamp falls back to the attachment's source time, counted in
``stamp_fallbacks``); values must be usable (``nonfinite_omega``, ``invalid_orientation``,
``bad_camera_info``, ``bad_image``, ``no_camera_info`` for depth images before any CameraInfo). Gaps in
a publisher's sequence numbers are counted as ``lost_upstream``; a full queue (a callback slower than
the topic) as ``queue_full``; a callback that raised as ``callback_error``.

Threads: zenoh's callback thread only copies the sample into a bounded queue (zenoh forbids blocking
there); one worker thread decodes and calls the user callbacks, so callbacks never run concurrently and
never need locks among themselves. Times passed to callbacks are header stamps in seconds since the
Unix epoch (ROS time), unshifted: the gateway owns the step clock.

Discovery: the source declares a node (NN) token and one subscription (MS) token per topic, advertised
BEST_EFFORT + VOLATILE, so ROS 2 graphs list it and publishers that publish only to matched subscribers
(lazy drivers, rolling's buffer-aware path) send to it. Data routing itself needs no token.

Topology (shared/notes/ros.md §2.7): ``mode="client"`` connects to an rmw_zenohd router, which forwards
everything; use it from another container or host. ``mode="peer"`` (rmw_zenoh's own default) meets the
robot's nodes at the router and then links to them directly (gossip), because a router does not relay
between peers; use it on the robot's host, where the nodes' loopback locators are reachable. A peer
also listens on loopback (any free port) as rmw_zenoh nodes do. Multicast scouting is always off.

Topic names are fully qualified (``/robot1/odom``); ``namespace`` and ``node_name`` only place the
source itself in the ROS 2 graph.
"""

from __future__ import annotations

import functools
import json
import logging
import queue
import threading
from collections import Counter
from collections.abc import Callable, Sequence

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

from neuromesh.gateway.ros import rmw
from neuromesh.gateway.ros.decode import (
    CAMERA_INFO,
    DEFAULT_DEPTH_IMAGE,
    DEPTH_TYPES,
    IMAGE,
    LASER_SCAN,
    ODOMETRY,
    OMEGA_TYPES,
    POSE_TYPES,
    Camera,
    DepthImageOptions,
    RosInputError,
    ScanGeometry,
    angular_z,
    image_ranges,
    pose_yaw_xy,
    scan_ranges,
    stamp_ns,
)
from neuromesh.gateway.ros.policy import DropCounts, StampGate
from neuromesh.transport.session import close as close_session
from neuromesh.transport.session import open_session

log = logging.getLogger(__name__)

# where rmw_zenoh nodes expect the router (rmw_zenohd listens on port 7447)
ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
# peer mode's own listener: loopback, any free port
PEER_LISTEN = "tcp/127.0.0.1:0"

OdomCallback = Callable[[float, float], None]
ScanCallback = Callable[[float, np.ndarray, np.ndarray, float, float], None]
TruthCallback = Callable[[float, float], None]


def zenoh_config(mode: str, connect: Sequence[str] = (), listen: Sequence[str] = ()) -> zenoh.Config:
    """Session config with explicit endpoints only: multicast scouting would reach past the loopback."""
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"zenoh mode {mode!r}: use 'peer', 'client' or 'router'")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    return cfg


class Ros2LiveSource:
    """Subscribes to odometry, depth and (optionally) ground truth on a ROS 2 domain; see the module doc.

    ``odom_type`` is Odometry or Imu; ``scan_type`` LaserScan or Image (then ``info_topic``, default the
    sibling ``camera_info``, gives the intrinsics and ``image_options`` the row band and range limits);
    ``truth_type`` Odometry, PoseStamped or PoseWithCovarianceStamped. A role without a callback is not
    subscribed. Use as a context manager, or call ``close()``: an unclosed zenoh session with callback
    subscribers hangs the interpreter at exit.
    """

    def __init__(
        self,
        *,
        on_odom: OdomCallback | None = None,
        on_scan: ScanCallback | None = None,
        on_truth: TruthCallback | None = None,
        odom_topic: str = "/odom",
        odom_type: str = ODOMETRY,
        scan_topic: str = "/scan",
        scan_type: str = LASER_SCAN,
        info_topic: str | None = None,
        truth_topic: str = "/ground_truth",
        truth_type: str = ODOMETRY,
        image_options: DepthImageOptions = DEFAULT_DEPTH_IMAGE,
        domain: int = 0,
        mode: str = "peer",
        connect: Sequence[str] = (ROUTER_ENDPOINT,),
        listen: Sequence[str] | None = None,
        node_name: str = "neuromesh_gateway",
        namespace: str = "/",
        queue_size: int = 1024,
        typestore=None,
    ) -> None:
        for what, ty, allowed in (("odom", odom_type, OMEGA_TYPES), ("scan", scan_type, DEPTH_TYPES)):
            if ty not in allowed:
                raise ValueError(f"{what}_type {ty!r}: use one of {list(allowed)}")
        if truth_type not in POSE_TYPES:
            raise ValueError(f"truth_type {truth_type!r}: use one of {list(POSE_TYPES)}")
        roles: list[tuple[str, str, str]] = []  # (role, topic, type)
        if on_odom:
            roles.append(("omega", odom_topic, odom_type))
        if on_scan:
            roles.append(("depth", scan_topic, scan_type))
            if scan_type == IMAGE:
                roles.append(("camera_info", info_topic or scan_topic.rsplit("/", 1)[0] + "/camera_info", CAMERA_INFO))
        if on_truth:
            roles.append(("truth", truth_topic, truth_type))
        if not roles:
            raise ValueError("Ros2LiveSource needs at least one of on_odom, on_scan, on_truth")
        self._ts = typestore or get_typestore(Stores.ROS2_JAZZY)
        self._topics: dict[str, tuple[str, list[str]]] = {}  # topic -> (type, roles)
        for role, topic, ty in roles:
            known = self._topics.setdefault(topic, (ty, []))
            if known[0] != ty:
                raise ValueError(f"topic {topic} asked for as both {known[0]} and {ty}")
            known[1].append(role)
        self._hash = {ty: self._ts.hash_rihs01(ty) for ty, _ in self._topics.values()}
        self._callbacks = {"omega": on_odom, "depth": on_scan, "truth": on_truth}
        self._image_options = image_options
        self._domain, self._node, self._namespace = domain, node_name, namespace
        listen = (PEER_LISTEN,) if listen is None and mode == "peer" else (listen or ())
        self._config = zenoh_config(mode, connect, listen)
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._drops = DropCounts()
        self._gate = StampGate(self._drops)
        self._delivered: Counter = Counter()
        self._last_seq: dict[bytes, int] = {}
        self._camera: Camera | None = None
        self._rays: tuple[ScanGeometry, np.ndarray, np.ndarray] | None = None  # last geometry, its rays
        self._session: zenoh.Session | None = None
        self._worker: threading.Thread | None = None
        self._declared: list = []

    # -- lifecycle ------------------------------------------------------------------------------------

    def start(self) -> Ros2LiveSource:
        if self._session is not None:
            raise RuntimeError("Ros2LiveSource already started")
        self._worker = threading.Thread(target=self._work, name="ros2-live-source", daemon=True)
        self._worker.start()
        try:
            self._session = open_session(self._config)
            zid = str(self._session.info.zid())
            tokens = [rmw.node_token(self._domain, zid, 0, self._namespace, self._node)]
            for entity_id, (topic, (ty, _)) in enumerate(self._topics.items(), start=1):
                key = rmw.topic_key(self._domain, topic, "*", "*")
                self._declared.append(self._session.declare_subscriber(key, functools.partial(self._on_sample, topic)))
                tokens.append(
                    rmw.subscription_token(
                        self._domain, zid, 0, entity_id, self._namespace, self._node, topic, ty, self._hash[ty]
                    )
                )
            self._declared += [self._session.liveliness().declare_token(t) for t in tokens]
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """Undeclare everything, close the session, then let the worker finish what is queued."""
        if self._session is not None:
            for entity in self._declared:
                entity.undeclare()
            self._declared.clear()
            close_session(self._session)
            self._session = None
        if self._worker is not None:
            self._queue.put(None)
            self._worker.join()
            self._worker = None

    def __enter__(self) -> Ros2LiveSource:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- counters -------------------------------------------------------------------------------------

    @property
    def zid(self) -> str | None:
        """This source's zenoh id (the ``<zid>`` of its liveliness tokens) while started."""
        return str(self._session.info.zid()) if self._session is not None else None

    @property
    def drops(self) -> dict[str, dict[str, int]]:
        """{topic: {reason: count}} of everything not delivered (reasons in the module docstring)."""
        return self._drops.as_dict()

    @property
    def delivered(self) -> dict[str, int]:
        """{topic: messages passed to a callback (or, for CameraInfo, taken as the intrinsics)}."""
        return dict(self._delivered)

    @property
    def stamp_fallbacks(self) -> dict[str, int]:
        return dict(self._gate.fallbacks)

    # -- zenoh thread ---------------------------------------------------------------------------------

    def _on_sample(self, topic: str, sample: zenoh.Sample) -> None:
        att = sample.attachment
        item = (topic, str(sample.key_expr), sample.payload.to_bytes(), None if att is None else att.to_bytes())
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._drops.add(topic, "queue_full")

    # -- worker thread --------------------------------------------------------------------------------

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            self._handle(*item)

    def _handle(self, topic: str, key: str, payload: bytes, attachment: bytes | None) -> None:
        ty, roles = self._topics[topic]
        key_type, key_hash = key.rsplit("/", 2)[1:]
        reason = None
        if key_type != rmw.dds_type(ty):
            reason = "wrong_type"
        elif key_hash not in (self._hash[ty], rmw.HUMBLE_TYPE_HASH):
            reason = "wrong_type_hash"
        elif attachment is None:
            reason = "no_attachment"
        if reason is not None:
            self._drops.add(topic, reason)
            return
        try:
            att = rmw.parse_attachment(attachment)
        except ValueError:
            self._drops.add(topic, "bad_attachment")
            return
        self._count_lost(topic, att)
        try:
            msg = self._ts.deserialize_cdr(payload, ty)
        except Exception:  # rosbags raises several types for short or garbled CDR
            self._drops.add(topic, "decode_error")
            return
        t = self._gate.stamp(topic, stamp_ns(msg), att.source_ns)
        if t is None:
            return
        delivered = False
        for role in roles:
            try:
                delivered |= self._deliver(role, topic, ty, t / 1e9, msg)
            except Exception:
                log.exception("ROS 2 source: callback for %s (%s) raised", topic, role)
                self._drops.add(topic, "callback_error")
        self._delivered[topic] += delivered

    def _count_lost(self, topic: str, att: rmw.Attachment) -> None:
        """Sequence gaps per publisher; a lower number means the publisher restarted, which loses nothing."""
        last = self._last_seq.get(att.gid)
        if last is not None and att.seq > last + 1:
            self._drops.add(topic, "lost_upstream", att.seq - last - 1)
        self._last_seq[att.gid] = att.seq

    def _deliver(self, role: str, topic: str, ty: str, t: float, msg) -> bool:
        """Turn one message into a callback (or the current intrinsics); False if it was dropped."""
        if role == "omega":
            w = angular_z(msg, ty)
            if not np.isfinite(w):
                return self._drop(topic, "nonfinite_omega")
            self._callbacks["omega"](t, w)
        elif role == "truth":
            yaw, _, _ = pose_yaw_xy(msg, ty)
            if not np.isfinite(yaw):
                return self._drop(topic, "invalid_orientation")
            self._callbacks["truth"](t, yaw)
        elif role == "camera_info":
            try:
                self._camera = Camera.from_info(msg)
            except RosInputError as exc:
                return self._drop(topic, "bad_camera_info", exc)
        elif ty == IMAGE:
            if self._camera is None:
                return self._drop(topic, "no_camera_info")
            try:
                ranges = image_ranges(msg, self._camera, self._image_options)
            except RosInputError as exc:
                return self._drop(topic, "bad_image", exc)
            opts = self._image_options
            self._callbacks["depth"](t, ranges, self._camera.bearings(), opts.range_min, opts.range_max)
        else:
            geometry = ScanGeometry.of(msg)
            if self._rays is None or self._rays[0] != geometry:
                self._rays = (geometry, *geometry.rays())
            _, bearings, order = self._rays
            ranges = scan_ranges(msg, geometry, order)
            self._callbacks["depth"](t, ranges, bearings, geometry.range_min, geometry.range_max)
        return True

    def _drop(self, topic: str, reason: str, why: Exception | None = None) -> bool:
        if why is not None and reason not in self._drops.as_dict().get(topic, {}):
            log.warning("ROS 2 source: dropping %s messages on %s: %s", reason, topic, why)
        self._drops.add(topic, reason)
        return False
