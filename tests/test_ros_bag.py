"""ROS bag reading and writing on real files written by rosbags' own writers."""

import os
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from neuromesh.gateway.recording import Recording, wrap_angle
from neuromesh.gateway.ros import DepthImageOptions, RosInputError, read_bag, write_bag

TS2 = get_typestore(Stores.ROS2_JAZZY)
TS1 = get_typestore(Stores.ROS1_NOETIC)
T0 = 1_700_000_000 * 10**9
FORMATS = ["ros1", "sqlite3", "mcap"]


# ------------------------------------------------------------------------------------------ fixtures


def _recording(bearings) -> Recording:
    """3 s of turning with 100 Hz odometry and 20 Hz scans holding NaN dropouts and +inf (beyond range)."""
    rng = np.random.default_rng(7)
    t = np.arange(300) * 0.01
    scans = rng.uniform(0.4, 4.5, (60, len(bearings))).astype(np.float32).astype(np.float64)
    scans[rng.random(scans.shape) < 0.1] = np.nan
    scans[3, :4] = np.inf
    return Recording(
        odom_t=t,
        odom_omega=0.4 * np.sin(2 * t) + rng.normal(0, 0.01, t.shape),
        scan_t=np.arange(60) * 0.05,
        scans=scans,
        ray_bearings=bearings,
        range_min=0.3,
        range_max=5.0,
        gt_t=t,
        gt_heading=wrap_angle(3.0 - 0.2 * np.cos(2 * t)),
        gt_xy=np.column_stack([np.cos(t), np.sin(t)]),
    )


UNIFORM = np.radians(np.linspace(-30, 30, 25))
# columns of a 24-px pinhole camera, fx = 40, cx = 11.5, in ascending bearing order
PINHOLE = np.sort(-np.arctan((np.arange(24) - 11.5) / 40.0))


def _path(tmp_path: Path, fmt: str, name: str = "run") -> Path:
    return tmp_path / (f"{name}.bag" if fmt == "ros1" else name)


def _header(ts, stamp_ns: int, frame: str = "f"):
    time = ts.types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    extra = {"seq": 0} if ts is TS1 else {}
    return ts.types["std_msgs/msg/Header"](stamp=time, frame_id=frame, **extra)


def _odom(stamp_ns: int, wz: float, ts=TS2):
    T = ts.types
    v = T["geometry_msgs/msg/Vector3"]
    return T["nav_msgs/msg/Odometry"](
        header=_header(ts, stamp_ns),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
            covariance=np.zeros(36),
        ),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=v(x=0.0, y=0.0, z=0.0), angular=v(x=0.0, y=0.0, z=wz)),
            covariance=np.zeros(36),
        ),
    )


def _imu(stamp_ns: int, wz: float):
    T = TS2.types
    v = T["geometry_msgs/msg/Vector3"]
    return T["sensor_msgs/msg/Imu"](
        header=_header(TS2, stamp_ns),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9),
        angular_velocity=v(x=0.0, y=0.0, z=wz),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=v(x=0.0, y=0.0, z=9.81),
        linear_acceleration_covariance=np.zeros(9),
    )


def _scan(stamp_ns: int, ranges, angle_min=-0.5, inc=0.25, range_min=0.1, range_max=8.0):
    r = np.asarray(ranges, dtype=np.float32)
    return TS2.types["sensor_msgs/msg/LaserScan"](
        header=_header(TS2, stamp_ns),
        angle_min=angle_min,
        angle_max=angle_min + inc * (len(r) - 1),
        angle_increment=inc,
        time_increment=0.0,
        scan_time=0.1,
        range_min=range_min,
        range_max=range_max,
        ranges=r,
        intensities=np.zeros(0, dtype=np.float32),
    )


def _image(stamp_ns: int, width: int, height: int, encoding: str, data: bytes, step: int, bigendian: bool = False):
    return TS2.types["sensor_msgs/msg/Image"](
        header=_header(TS2, stamp_ns),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=int(bigendian),
        step=step,
        data=np.frombuffer(data, dtype=np.uint8),
    )


def _camera_info(stamp_ns: int, width: int, height: int, fx: float, cx: float, cy: float):
    T = TS2.types
    return T["sensor_msgs/msg/CameraInfo"](
        header=_header(TS2, stamp_ns),
        height=height,
        width=width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=np.array([fx, 0, cx, 0, fx, cy, 0, 0, 1], dtype=np.float64),
        r=np.eye(3).ravel(),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


def _write_ros2(path: Path, messages, plugin=StoragePlugin.MCAP) -> Path:
    """messages: (topic, msgtype, bag time ns, msg or raw bytes), in the given order, by rosbags' own writer."""
    with Ros2Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, t_bag, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=TS2)
            w.write(conns[topic], t_bag, msg if isinstance(msg, bytes) else TS2.serialize_cdr(msg, msgtype))
    return path


def _odom_stream(n=5, dt_ns=10**8):
    return [("/odom", "nav_msgs/msg/Odometry", T0 + i * dt_ns, _odom(T0 + i * dt_ns, 0.1 * i)) for i in range(n)]


def _scan_stream(n=3, dt_ns=10**8):
    return [("/scan", "sensor_msgs/msg/LaserScan", T0 + i * dt_ns, _scan(T0 + i * dt_ns, [1.0] * 5)) for i in range(n)]


def _storage_file(path: Path) -> Path:
    return path if path.is_file() else next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))


# ------------------------------------------------------------------------------------------ round trips


def _assert_common_streams_equal(back: Recording, rec: Recording) -> None:
    np.testing.assert_allclose(back.odom_t, rec.odom_t, rtol=0, atol=1e-9)  # ns quantisation
    np.testing.assert_array_equal(back.odom_omega, rec.odom_omega)  # float64 twist: identical
    np.testing.assert_allclose(back.scan_t, rec.scan_t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.gt_t, rec.gt_t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.gt_heading, rec.gt_heading, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.gt_xy, rec.gt_xy, rtol=0, atol=1e-12)
    assert back.meta["t0_ns"] == T0 and back.meta["drops"] == {} and back.meta["stamp_fallbacks"] == {}
    np.testing.assert_array_equal(np.isnan(back.scans), np.isnan(rec.scans))
    np.testing.assert_array_equal(np.isposinf(back.scans), np.isposinf(rec.scans))


@pytest.mark.parametrize("fmt", FORMATS)
def test_scan_roundtrip_is_identical(tmp_path, fmt):
    rec = _recording(UNIFORM)
    back = read_bag(write_bag(rec, _path(tmp_path, fmt), format=fmt), gt_topic="/odom")
    assert back.meta["topics"] == {"omega": "/odom", "depth": "/scan", "truth": "/odom"}
    _assert_common_streams_equal(back, rec)
    np.testing.assert_array_equal(back.scans, rec.scans)  # float32-exact ranges come back bit-identical
    np.testing.assert_allclose(back.ray_bearings, rec.ray_bearings, rtol=0, atol=1e-6)  # float32 angles
    assert (back.range_min, back.range_max) == pytest.approx((0.3, 5.0), abs=1e-6)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("encoding, atol", [("32FC1", 1e-6), ("16UC1", 6e-4)])
def test_image_roundtrip_within_quantisation(tmp_path, fmt, encoding, atol):
    rec = _recording(PINHOLE)
    path = write_bag(rec, _path(tmp_path, fmt), format=fmt, depth_as="image", image_encoding=encoding)
    back = read_bag(path, gt_topic="/odom", image_options=DepthImageOptions(range_min=0.3, range_max=5.0))
    assert back.meta["topics"]["depth"] == "/camera/depth/image_raw"
    assert back.meta["topics"]["camera_info"] == "/camera/depth/camera_info"
    _assert_common_streams_equal(back, rec)
    np.testing.assert_allclose(back.ray_bearings, rec.ray_bearings, rtol=0, atol=1e-9)
    # 32FC1: float32 rounding of the optical-axis depth; 16UC1: half a millimetre times sec(bearing)
    np.testing.assert_allclose(back.scans, rec.scans, rtol=0, atol=atol)


def test_meta_survives_recording_save(tmp_path):
    rec = read_bag(write_bag(_recording(UNIFORM), tmp_path / "r.bag"), gt_topic="/odom")
    rec.save(tmp_path / "r.npz")
    assert Recording.load(tmp_path / "r.npz").meta == rec.meta


def test_writer_refuses_rays_the_message_cannot_carry(tmp_path):
    with pytest.raises(RosInputError, match="evenly spaced"):
        write_bag(_recording(PINHOLE), tmp_path / "a.bag", depth_as="scan")
    with pytest.raises(RosInputError, match="pinhole"):
        write_bag(_recording(UNIFORM), tmp_path / "b.bag", depth_as="image")
    assert not (tmp_path / "a.bag").exists() and not (tmp_path / "b.bag").exists()


# ------------------------------------------------------------------------------------------ depth images


def _expected_ranges(z_row, fx, cx):
    u = np.arange(len(z_row))
    return (np.asarray(z_row, dtype=float) * np.sqrt(1 + ((u - cx) / fx) ** 2))[::-1]


@pytest.mark.parametrize(
    "encoding, dtype, scale, bigendian",
    [("16UC1", "<u2", 1000, False), ("16UC1", ">u2", 1000, True), ("32FC1", ">f4", 1, True)],
)
def test_depth_image_honours_step_endianness_and_row_band(tmp_path, encoding, dtype, scale, bigendian):
    width, height, pad = 5, 3, 6
    z = np.array([[2.0, 2.0, 3.0, 0.0, 2.5], [1.5, 4.0, 3.0, 0.0, 2.6], [2.0, 2.0, 2.0, 0.0, 9.0]])
    rows = b"".join((row * scale).astype(dtype).tobytes() + b"\xff" * pad for row in z)  # 0xff padding
    step = width * np.dtype(dtype).itemsize + pad
    msgs = _odom_stream(2) + [
        ("/cam/info", "sensor_msgs/msg/CameraInfo", T0, _camera_info(T0, width, height, fx=4.0, cx=2.0, cy=1.0)),
        ("/cam/depth", "sensor_msgs/msg/Image", T0, _image(T0, width, height, encoding, rows, step, bigendian)),
    ]
    path = _write_ros2(tmp_path / "img", msgs)
    opts = DepthImageOptions(range_min=0.1, range_max=5.0)
    centre = read_bag(path, image_options=opts)  # default band: the row through cy = 1
    # column 3 is 0 ("no data") -> NaN; column 4 holds 2.6 m
    np.testing.assert_allclose(centre.scans[0], _expected_ranges([1.5, 4.0, 3.0, np.nan, 2.6], 4.0, 2.0))
    band = read_bag(path, image_options=DepthImageOptions(rows=(0, 3), range_min=0.1, range_max=5.0))
    # minimum over the rows per column; 9.0 m beyond range_max is ignored because 2.5 m is valid
    np.testing.assert_allclose(band.scans[0], _expected_ranges([1.5, 2.0, 2.0, np.nan, 2.5], 4.0, 2.0))
    assert band.meta["topics"]["camera_info"] == "/cam/info"


def test_image_column_bearing_sign(tmp_path):
    """An obstacle in the image's left half (u < cx) is to the robot's left: positive (CCW) bearing."""
    width = 5
    z = np.array([[1.0, 3.0, 3.0, 3.0, 3.0]])  # near obstacle in column 0, the leftmost
    msgs = _odom_stream(2) + [
        ("/camera_info", "sensor_msgs/msg/CameraInfo", T0, _camera_info(T0, width, 1, fx=2.0, cx=2.0, cy=0.0)),
        ("/depth", "sensor_msgs/msg/Image", T0, _image(T0, width, 1, "32FC1", z.astype("<f4").tobytes(), width * 4)),
    ]
    rec = read_bag(_write_ros2(tmp_path / "sign", msgs), image_options=DepthImageOptions(range_min=0.1))
    nearest = int(np.nanargmin(rec.scans[0]))
    assert rec.ray_bearings[nearest] == pytest.approx(np.pi / 4)  # -atan((0 - 2) / 2) = +45 degrees
    assert rec.scans[0, nearest] == pytest.approx(np.sqrt(2))  # 1 m depth along a 45-degree ray
    assert np.all(np.diff(rec.ray_bearings) > 0)


def test_laserscan_range_policy_and_negative_increment(tmp_path):
    ranges = [np.nan, 0.05, 1.0, 9.0, np.inf, -np.inf]  # angles 0.5 .. -0.75 (clockwise sweep)
    msgs = _odom_stream(2) + [("/scan", "sensor_msgs/msg/LaserScan", T0, _scan(T0, ranges, 0.5, -0.25, 0.1, 8.0))]
    rec = read_bag(_write_ros2(tmp_path / "s", msgs))
    np.testing.assert_allclose(rec.ray_bearings, [-0.75, -0.5, -0.25, 0.0, 0.25, 0.5])
    # reversed to ascending bearing; NaN/-inf/short -> NaN, beyond range_max/+inf -> +inf
    np.testing.assert_array_equal(rec.scans[0], [np.nan, np.inf, np.inf, 1.0, np.nan, np.nan])


def test_unsupported_encoding_is_named(tmp_path):
    msgs = _odom_stream(2) + [
        ("/cam/camera_info", "sensor_msgs/msg/CameraInfo", T0, _camera_info(T0, 2, 1, 2.0, 0.5, 0.0)),
        ("/cam/image", "sensor_msgs/msg/Image", T0, _image(T0, 2, 1, "rgb8", bytes(6), 6)),
        ("/scan", "sensor_msgs/msg/LaserScan", T0, _scan(T0, [1.0] * 5)),
    ]
    path = _write_ros2(tmp_path / "rgb", msgs)
    assert read_bag(path).meta["topics"]["depth"] == "/scan"  # an RGB image is no depth candidate
    with pytest.raises(RosInputError, match=r"/cam/image.*'rgb8'"):
        read_bag(path, image_topic="/cam/image")


# ------------------------------------------------------------------------------------------ topics


def test_ambiguous_topic_lists_candidates(tmp_path):
    imu = [("/imu", "sensor_msgs/msg/Imu", T0 + i, _imu(T0 + i, 0.5)) for i in range(3)]
    path = _write_ros2(tmp_path / "two", _odom_stream() + imu + _scan_stream())
    with pytest.raises(RosInputError, match=r"several odometry topics: /imu, /odom; choose one with odom_topic="):
        read_bag(path)
    rec = read_bag(path, odom_topic="/imu")
    np.testing.assert_array_equal(rec.odom_omega, [0.5] * 3)


def test_missing_topic_is_named(tmp_path):
    path = _write_ros2(tmp_path / "m", _odom_stream() + _scan_stream())
    with pytest.raises(RosInputError, match=r"odom_topic='/wheel' is not in the bag; its topics: /odom \("):
        read_bag(path, odom_topic="/wheel")
    with pytest.raises(RosInputError, match=r"'/scan' has type sensor_msgs/msg/LaserScan"):
        read_bag(path, gt_topic="/scan")
    no_depth = _write_ros2(tmp_path / "nodepth", _odom_stream())
    with pytest.raises(RosInputError, match="no depth topic found"):
        read_bag(no_depth)
    with pytest.raises(RosInputError, match="no such bag"):
        read_bag(tmp_path / "absent.bag")


@pytest.mark.parametrize("fmt", FORMATS)
def test_truncated_bag_is_a_named_error(tmp_path, fmt):
    path = write_bag(_recording(UNIFORM), _path(tmp_path, fmt), format=fmt)
    storage = _storage_file(path)
    os.truncate(storage, storage.stat().st_size * 6 // 10)
    with pytest.raises(RosInputError, match=str(path)):
        read_bag(path)


def test_garbage_file_is_a_named_error(tmp_path):
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    with pytest.raises(RosInputError, match=r"junk\.bag: cannot open bag"):
        read_bag(tmp_path / "junk.bag")


def test_corrupt_message_is_a_named_error(tmp_path):
    odom = _odom_stream(3)
    topic, msgtype, t_bag, msg = odom[1]
    odom[1] = (topic, msgtype, t_bag, bytes(TS2.serialize_cdr(msg, msgtype))[:20])  # cut short inside the pose
    with pytest.raises(RosInputError, match=r"bad: corrupt bag data on \['/odom', '/scan'\]"):
        read_bag(_write_ros2(tmp_path / "bad", odom + _scan_stream()))


def test_camera_intrinsics_change_is_an_error(tmp_path):
    image = _image(T0, 2, 1, "32FC1", np.ones(2, "<f4").tobytes(), 8)
    msgs = _odom_stream() + [
        ("/c/camera_info", "sensor_msgs/msg/CameraInfo", T0, _camera_info(T0, 2, 1, 2.0, 0.5, 0.0)),
        ("/c/camera_info", "sensor_msgs/msg/CameraInfo", T0 + 1, _camera_info(T0 + 1, 2, 1, 3.0, 0.5, 0.0)),
        ("/c/depth", "sensor_msgs/msg/Image", T0, image),
    ]
    with pytest.raises(RosInputError, match="exactly one set of intrinsics"):
        read_bag(_write_ros2(tmp_path / "k", msgs))
    with pytest.raises(RosInputError, match="info_topic='/c/camera_info' given, but the depth topic /scan"):
        read_bag(_write_ros2(tmp_path / "s", _odom_stream() + _scan_stream()), info_topic="/c/camera_info")


def test_scan_geometry_change_is_an_error(tmp_path):
    scans = [("/scan", "sensor_msgs/msg/LaserScan", T0 + i, _scan(T0 + i, [1.0] * (5 + i))) for i in range(2)]
    with pytest.raises(RosInputError, match="scan geometry changed"):
        read_bag(_write_ros2(tmp_path / "g", _odom_stream() + scans))


# ------------------------------------------------------------------------------------------ stamps


def test_backwards_stamps_are_dropped_and_counted(tmp_path):
    header_s = [1.0, 2.0, 3.0, 2.5, 4.0, 3.9, 5.0]  # arrival (bag time) order; two go backwards
    odom = [("/odom", "nav_msgs/msg/Odometry", T0 + i, _odom(T0 + int(s * 1e9), s)) for i, s in enumerate(header_s)]
    rec = read_bag(_write_ros2(tmp_path / "b", odom + _scan_stream()))
    np.testing.assert_allclose(rec.odom_t, [1.0, 2.0, 3.0, 4.0, 5.0])  # t0 = first scan stamp = T0
    np.testing.assert_array_equal(rec.odom_omega, [1.0, 2.0, 3.0, 4.0, 5.0])  # the values went with them
    assert rec.meta["drops"] == {"/odom": {"backwards": 2}}


def test_unset_stamps_fall_back_to_bag_time_with_a_counted_warning(tmp_path):
    odom = [("/odom", "nav_msgs/msg/Odometry", T0 + i * 10**8, _odom(0, 0.1)) for i in range(4)]
    with pytest.warns(UserWarning, match="4 messages on /odom have no header stamp"):
        rec = read_bag(_write_ros2(tmp_path / "z", odom + _scan_stream()))
    assert rec.meta["stamp_fallbacks"] == {"/odom": 4}
    np.testing.assert_allclose(rec.odom_t, [0.0, 0.1, 0.2, 0.3])


def test_ros1_bag_written_by_hand_reads(tmp_path):
    """ROS 1 definitions (Header.seq, CameraInfo.K) through the same code path."""
    with Ros1Writer(tmp_path / "r1.bag") as w:
        c = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=TS1)
        for i in range(3):
            w.write(c, T0 + i, TS1.serialize_ros1(_odom(T0 + i * 10**7, -0.2, ts=TS1), "nav_msgs/msg/Odometry"))
        c = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TS1)
        scan = TS1.types["sensor_msgs/msg/LaserScan"](
            **{k: v for k, v in _scan(T0, [2.0] * 3).__dict__.items() if k != "header"}, header=_header(TS1, T0)
        )
        w.write(c, T0, TS1.serialize_ros1(scan, "sensor_msgs/msg/LaserScan"))
    rec = read_bag(tmp_path / "r1.bag")
    np.testing.assert_allclose(rec.odom_t, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(rec.odom_omega, [-0.2] * 3)
    np.testing.assert_array_equal(rec.scans, [[2.0, 2.0, 2.0]])


def test_a_signalling_nan_pixel_is_no_data_without_a_warning():
    """A 32FC1 image may hold a signalling NaN (a corrupted or odd driver); numpy warns on casting it."""
    import warnings
    from types import SimpleNamespace

    from neuromesh.gateway.ros.decode import depth_image_metres

    raw = np.array([0x7FA00000, 0x3F800000], "<u4").tobytes()  # a signalling NaN, then 1.0
    msg = SimpleNamespace(encoding="32FC1", is_bigendian=0, height=1, width=2, step=8,
                          data=np.frombuffer(raw, np.uint8))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        z = depth_image_metres(msg)
    assert np.isnan(z[0, 0]) and z[0, 1] == 1.0
