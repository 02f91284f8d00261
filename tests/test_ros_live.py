"""Live ROS 2 source against real zenoh sessions that publish the way an rmw_zenoh node does."""

import socket
import threading
import time

import numpy as np
import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

from neuromesh.gateway.ros import rmw
from neuromesh.gateway.ros.decode import DepthImageOptions
from neuromesh.gateway.ros.live import Ros2LiveSource, zenoh_config

TS = get_typestore(Stores.ROS2_JAZZY)
ODOM, SCAN, POSE = "nav_msgs/msg/Odometry", "sensor_msgs/msg/LaserScan", "geometry_msgs/msg/PoseStamped"
IMAGE, INFO = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"
# from `ros2 topic info -v` on a real system (shared/notes/ros.md §2.2), not from our code
ODOM_HASH = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
T0 = 1_700_000_000 * 10**9


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _wait(pred, timeout=5.0, what="condition"):
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


# ---- messages, built straight from the typestore (independent of the bag writer)


def _header(stamp_ns):
    T = TS.types
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="f"
    )


def _pose(qz=0.0, qw=1.0):
    T = TS.types
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=qz, w=qw),
    )


def _odom(stamp_ns, wz):
    T = TS.types
    v = T["geometry_msgs/msg/Vector3"]
    return T[ODOM](
        header=_header(stamp_ns),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(), covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=v(x=0.0, y=0.0, z=0.0), angular=v(x=0.0, y=0.0, z=wz)),
            covariance=np.zeros(36),
        ),
    )


def _scan(stamp_ns, ranges):
    return TS.types[SCAN](
        header=_header(stamp_ns),
        angle_min=0.5,
        angle_max=-0.5,
        angle_increment=-0.5,
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.2,
        range_max=6.0,
        ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def _pose_stamped(stamp_ns, yaw):
    return TS.types[POSE](header=_header(stamp_ns), pose=_pose(np.sin(yaw / 2), np.cos(yaw / 2)))


def _image(stamp_ns, z_mm):
    z = np.asarray(z_mm, dtype="<u2")
    return TS.types[IMAGE](
        header=_header(stamp_ns),
        height=1,
        width=len(z),
        encoding="16UC1",
        is_bigendian=0,
        step=2 * len(z),
        data=np.frombuffer(z.tobytes(), dtype=np.uint8),
    )


def _info(stamp_ns, width, fx, cx):
    T = TS.types
    return T[INFO](
        header=_header(stamp_ns),
        height=1,
        width=width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=np.array([fx, 0, cx, 0, fx, 0, 0, 0, 1], dtype=np.float64),
        r=np.eye(3).ravel(),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


class FakeNode:
    """Publishes like an rmw_zenoh node: exact key with the type's hash, CDR payload, 33-byte attachment
    with a sequence number and gid of each publisher's own."""

    def __init__(self, session: zenoh.Session):
        self.session, self.pubs, self.seq = session, {}, {}

    def key(self, topic, ros_type, type_hash=None):
        return rmw.topic_key(0, topic, rmw.dds_type(ros_type), type_hash or TS.hash_rihs01(ros_type))

    def publish(self, topic, ros_type, msg, attachment=True, **key):
        k = self.key(topic, ros_type, **key)
        if k not in self.pubs:
            self.pubs[k] = self.session.declare_publisher(k)
            _wait(lambda: self.pubs[k].matching_status.matching, what=f"a subscriber on {k}")
        if attachment is True:
            self.seq[k] = self.seq.get(k, 0) + 1
            attachment = rmw.make_attachment(self.seq[k], time.time_ns(), k.encode()[-16:])
        payload = bytes(TS.serialize_cdr(msg, ros_type))  # zenoh refuses rosbags' memoryview
        self.pubs[k].put(payload, attachment=attachment)


class Collector:
    def __init__(self):
        self.odom, self.scan, self.truth = [], [], []

    def on_odom(self, t, w):
        self.odom.append((t, w))

    def on_scan(self, t, ranges, bearings, rmin, rmax):
        self.scan.append((t, ranges, bearings, rmin, rmax))

    def on_truth(self, t, heading):
        self.truth.append((t, heading))


def _source(c: Collector, **kw) -> Ros2LiveSource:
    return Ros2LiveSource(on_odom=c.on_odom, on_scan=c.on_scan, on_truth=c.on_truth, truth_type=POSE, **kw)


# ---- tests


def test_peer_mode_beside_the_robot_delivers_decoded_values_from_one_thread():
    """rmw_zenoh's on-host topology: node and source are peers that meet at the router, then link p2p."""
    ep = _endpoint()
    c = Collector()
    threads = set()
    c.on_odom = lambda t, w, f=c.on_odom: (threads.add(threading.current_thread().name), f(t, w))
    with (
        zenoh.open(zenoh_config("router", listen=[ep])),
        zenoh.open(zenoh_config("peer", connect=[ep], listen=["tcp/127.0.0.1:0"])) as node_session,
        _source(c, connect=[ep]) as src,
    ):
        node = FakeNode(node_session)
        for i in range(3):
            node.publish("/odom", ODOM, _odom(T0 + i * 10**7, 0.1 * (i + 1)))
        node.publish("/scan", SCAN, _scan(T0, [1.0, np.nan, 7.0]))  # bearings 0.5, 0, -0.5
        node.publish("/ground_truth", POSE, _pose_stamped(T0, 2.5))
        _wait(lambda: len(c.odom) == 3 and c.scan and c.truth, what="callbacks")
        _wait(lambda: src.zid in {str(z) for z in node_session.info.peers_zid()}, what="a direct p2p link")
    assert [w for _, w in c.odom] == [0.1, 0.2, pytest.approx(0.3)]
    np.testing.assert_allclose([t for t, _ in c.odom], [1.7e9, 1.7e9 + 0.01, 1.7e9 + 0.02], rtol=0, atol=1e-6)
    t, ranges, bearings, rmin, rmax = c.scan[0]
    np.testing.assert_allclose(bearings, [-0.5, 0.0, 0.5])
    np.testing.assert_array_equal(ranges, [np.inf, np.nan, 1.0])  # 7 m > range_max 6 m -> beyond range
    assert (rmin, rmax) == pytest.approx((0.2, 6.0))
    assert c.truth[0][1] == pytest.approx(2.5)
    assert threads == {"ros2-live-source"}
    assert src.drops == {} and src.delivered == {"/odom": 3, "/scan": 1, "/ground_truth": 1}


def test_bad_samples_are_dropped_and_counted():
    ep = _endpoint()
    c = Collector()
    with zenoh.open(zenoh_config("peer", listen=[ep])) as node_session, _source(c, connect=[ep]) as src:
        node = FakeNode(node_session)
        node.publish("/odom", ODOM, _odom(T0, 1.0))
        _wait(lambda: c.odom, what="the first odometry")
        node.publish("/odom", ODOM, _odom(T0 + 1, 2.0), attachment=None)
        node.publish("/odom", ODOM, _odom(T0 + 2, 3.0), attachment=b"\x01" * 10)
        node.publish("/odom", ODOM, _odom(T0 + 3, 4.0), type_hash="RIHS01_" + "0" * 64)
        node_session.put(node.key("/odom", "sensor_msgs/msg/Imu"), b"\x00\x01\x00\x00", attachment=bytes(33))
        node.publish("/odom", ODOM, _odom(T0 - 5, 5.0))  # stamp goes backwards
        node.seq[node.key("/odom", ODOM)] += 3  # the publisher numbered three samples we never got
        node.publish("/odom", ODOM, _odom(T0 + 9, 6.0))
        _wait(lambda: len(c.odom) == 2, what="the last odometry")
        drops = src.drops
    assert [w for _, w in c.odom] == [1.0, 6.0]
    assert drops == {
        "/odom": {
            "no_attachment": 1,
            "bad_attachment": 1,
            "wrong_type_hash": 1,
            "wrong_type": 1,
            "backwards": 1,
            "lost_upstream": 3,
        }
    }


def test_client_mode_through_router_and_liveliness_tokens_visible_to_the_graph():
    ep = _endpoint()
    c = Collector()
    with (
        zenoh.open(zenoh_config("router", listen=[ep])),
        zenoh.open(zenoh_config("peer", connect=[ep])) as node_session,
        _source(c, mode="client", connect=[ep], namespace="/robot") as src,
    ):
        node = FakeNode(node_session)
        node.publish("/odom", ODOM, _odom(T0, -0.7))
        _wait(lambda: c.odom, what="odometry through the router")
        zid = src.zid

        def graph():  # as rmw_zenoh's graph cache fills itself at start-up
            return {str(r.ok.key_expr) for r in node_session.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok}

        _wait(lambda: len(graph()) == 4, what="the source's liveliness tokens")
        tokens = graph()
    assert c.odom[0][1] == -0.7
    assert f"@ros2_lv/0/{zid}/0/0/NN/%/%robot/neuromesh_gateway" in tokens
    odom_token = next(t for t in tokens if "/MS/" in t and "%odom" in t).split("/")
    assert odom_token[:4] == ["@ros2_lv", "0", zid, "0"]
    assert odom_token[5:10] == ["MS", "%", "%robot", "neuromesh_gateway", "%odom"]
    assert odom_token[10:] == ["nav_msgs::msg::dds_::Odometry_", ODOM_HASH, "2:2:,:,:,:,,"]
    assert {t.split("/")[9] for t in tokens if "/MS/" in t} == {"%odom", "%scan", "%ground_truth"}
    assert len({t.split("/")[4] for t in tokens if "/MS/" in t}) == 3  # distinct entity ids


def test_depth_image_waits_for_camera_info():
    ep = _endpoint()
    c = Collector()
    opts = DepthImageOptions(range_min=0.1, range_max=5.0)
    kw = dict(scan_topic="/cam/depth", scan_type=IMAGE, image_options=opts, connect=[ep])
    with (
        zenoh.open(zenoh_config("peer", listen=[ep])) as node_session,
        Ros2LiveSource(on_scan=c.on_scan, **kw) as src,
    ):
        node = FakeNode(node_session)
        node.publish("/cam/depth", IMAGE, _image(T0, [1000, 2000, 0]))
        _wait(lambda: src.drops.get("/cam/depth"), what="the image without intrinsics to be dropped")
        node.publish("/cam/camera_info", INFO, _info(T0, 3, fx=1.0, cx=1.0))
        # each topic has its own zenoh callback thread, so an image may still overtake the intrinsics:
        # send frames until one is decoded (any overtaken one is dropped and counted like the first)
        for k in range(1, 200):
            node.publish("/cam/depth", IMAGE, _image(T0 + k, [1000, 2000, 0]))
            if c.scan:
                break
            time.sleep(0.02)
        _wait(lambda: c.scan, what="a depth scanline")
        drops = src.drops
    _, ranges, bearings, rmin, rmax = c.scan[0]
    np.testing.assert_allclose(bearings, [-np.pi / 4, 0.0, np.pi / 4])  # right column first
    np.testing.assert_allclose(ranges, [np.nan, 2.0, np.sqrt(2)])
    assert (rmin, rmax) == (0.1, 5.0)
    assert list(drops) == ["/cam/depth"] and list(drops["/cam/depth"]) == ["no_camera_info"]
    assert drops["/cam/depth"]["no_camera_info"] >= 1
