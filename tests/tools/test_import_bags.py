"""ROS bags as labs have them (issue 12), written here with ``rosbags``: ROS 1 bags (vrpn_client_ros
``/vrpn_client_node/<body>/pose`` PoseStamped, vicon_bridge ``/vicon/<body>/<body>`` TransformStamped), ROS 2
sqlite3 bags with PoseWithCovarianceStamped, Odometry and ``/tf``, a ROS 2 mcap bag of mocap4r2
``RigidBodies`` (its message definitions, from mocap4r2_msgs' ``msg/RigidBodies.msg``, ``RigidBody.msg`` and
``Marker.msg``, travel in the file), the same bag cut short by a killed recorder, and a bag recorded in Motive's
Y-up world (``--frame yup`` / ``--up y``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mocap_fixtures import ned_to_yup, quat_close, truth
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from test_import_rosbag2 import _ros_pose_of

from interfaces.frames import quat_angle_between
from tools.importers import ImportConfig, import_file
from tools.mocap_log import read_mocap_log

REPO = Path(__file__).resolve().parents[2]
T0_NS = 1_700_000_000_000_000_000
N = 100

MOCAP4R2 = {
    "mocap4r2_msgs/msg/Marker": "int8 USE_NAME=0\nint8 USE_INDEX=1\nint8 USE_BOTH=2\n\nint8 id_type\n"
                                "int32 marker_index\nstring marker_name\ngeometry_msgs/Point translation\n",
    "mocap4r2_msgs/msg/RigidBody": "string rigid_body_name\nMarker[] markers\ngeometry_msgs/Pose pose\n",
    "mocap4r2_msgs/msg/RigidBodies": "std_msgs/Header header\nuint32 frame_number\n"
                                     "mocap4r2_msgs/RigidBody[] rigidbodies\n",
}


def _header(ts, i, frame_id="world", ros1=False):
    sec, nsec = divmod(T0_NS + i * 10_000_000, 1_000_000_000)
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    h = ts.types["std_msgs/msg/Header"]
    return h(seq=i, stamp=stamp, frame_id=frame_id) if ros1 else h(stamp=stamp, frame_id=frame_id)


def _pose(ts, p, q):
    t = ts.types
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def _transform(ts, p, q):
    t = ts.types
    return t["geometry_msgs/msg/Transform"](
        translation=t["geometry_msgs/msg/Vector3"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        rotation=t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def _enu(i, k):
    return _ros_pose_of(*truth(i / 100.0, k))


def _check(recs, k, *, n=N, tol=1e-12):
    assert [r.seq for r in recs] == list(range(n))
    for i, r in enumerate(recs):
        assert r.t_capture_ns == T0_NS + i * 10_000_000
        p, q = truth(i / 100.0, k)
        assert r.position_ned == pytest.approx(p, abs=tol) and quat_close(r.q_frd_ned, q, tol)


def _by_body(path):
    log = read_mocap_log(path)
    return {b: [r for r in log.records if r.body == b] for b in log.bodies}


def test_ros1_bag_pose_stamped_and_transform_stamped(tmp_path):
    ts = get_typestore(Stores.ROS1_NOETIC)
    bag = tmp_path / "flight.bag"
    with Writer1(bag) as w:
        c1 = w.add_connection("/vrpn_client_node/cf1/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        c2 = w.add_connection("/vicon/cf2/cf2", "geometry_msgs/msg/TransformStamped", typestore=ts)
        for i in range(N):
            p, q = _enu(i, 0)
            msg = ts.types["geometry_msgs/msg/PoseStamped"](header=_header(ts, i, ros1=True), pose=_pose(ts, p, q))
            w.write(c1, T0_NS + i * 10_000_000 + 1_000_000, ts.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))
            p, q = _enu(i, 1)
            msg = ts.types["geometry_msgs/msg/TransformStamped"](header=_header(ts, i, ros1=True),
                                                                 child_frame_id="cf2", transform=_transform(ts, p, q))
            w.write(c2, T0_NS + i * 10_000_000 + 1_000_000,
                    ts.serialize_ros1(msg, "geometry_msgs/msg/TransformStamped"))
    out = tmp_path / "o.mcap"
    result = import_file(ImportConfig(bag, out))
    assert result.format == "rosbag1" and result.samples == 2 * N
    got = _by_body(out)
    assert set(got) == {"cf1", "cf2"}
    _check(got["cf1"], 0)
    _check(got["cf2"], 1)
    assert got["cf1"][0].t_receive_ns == T0_NS + 1_000_000


def test_ros2_sqlite3_covariance_odometry_and_tf(tmp_path):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    bag = tmp_path / "bag"
    with Writer2(bag, version=9) as w:
        c_cov = w.add_connection("/drone1/pose", "geometry_msgs/msg/PoseWithCovarianceStamped", typestore=ts)
        c_odom = w.add_connection("/drone2/odom", "nav_msgs/msg/Odometry", typestore=ts)
        c_tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        for i in range(N):
            stamp_bag = T0_NS + i * 10_000_000
            p, q = _enu(i, 0)
            cov = t["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(ts, p, q), covariance=np.zeros(36))
            msg = t["geometry_msgs/msg/PoseWithCovarianceStamped"](header=_header(ts, i), pose=cov)
            w.write(c_cov, stamp_bag, ts.serialize_cdr(msg, msg.__msgtype__))
            p, q = _enu(i, 1)
            twist = t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                                   angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                covariance=np.zeros(36))
            msg = t["nav_msgs/msg/Odometry"](header=_header(ts, i, "odom"), child_frame_id="base_link",
                                             pose=t["geometry_msgs/msg/PoseWithCovariance"](
                                                 pose=_pose(ts, p, q), covariance=np.zeros(36)), twist=twist)
            w.write(c_odom, stamp_bag, ts.serialize_cdr(msg, msg.__msgtype__))
            p, q = _enu(i, 2)
            world_rb = t["geometry_msgs/msg/TransformStamped"](header=_header(ts, i, "world"), child_frame_id="rb3",
                                                               transform=_transform(ts, p, q))
            camera = t["geometry_msgs/msg/TransformStamped"](header=_header(ts, i, "rb3"), child_frame_id="camera",
                                                             transform=_transform(ts, (0.1, 0, 0), (0, 0, 0, 1)))
            msg = t["tf2_msgs/msg/TFMessage"](transforms=[world_rb, camera])
            w.write(c_tf, stamp_bag, ts.serialize_cdr(msg, msg.__msgtype__))
    out = tmp_path / "o.mcap"
    result = import_file(ImportConfig(bag, out, rename=(("/drone2/odom", "follower"),)))
    got = _by_body(out)
    assert set(got) == {"drone1", "follower", "rb3"}  # 'camera' is relative to rb3, not a world pose
    assert result.samples == 3 * N
    _check(got["drone1"], 0)
    _check(got["follower"], 1)
    _check(got["rb3"], 2)


def _mocap4r2_bag(path: Path, storage=StoragePlugin.MCAP, n=N):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in MOCAP4R2.items():
        ts.register(get_types_from_msg(text, name))
    t = ts.types
    with Writer2(path, version=9, storage_plugin=storage) as w:
        c = w.add_connection("/rigid_bodies", "mocap4r2_msgs/msg/RigidBodies", typestore=ts)
        for i in range(n):
            rbs = []
            for k, name in enumerate(("lead", "wing")):
                p, q = _enu(i, k)
                marker = t["mocap4r2_msgs/msg/Marker"](id_type=1, marker_index=k, marker_name="",
                                                       translation=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0))
                rbs.append(t["mocap4r2_msgs/msg/RigidBody"](rigid_body_name=name, markers=[marker],
                                                            pose=_pose(ts, p, q)))
            msg = t["mocap4r2_msgs/msg/RigidBodies"](header=_header(ts, i), frame_number=i, rigidbodies=rbs)
            w.write(c, T0_NS + i * 10_000_000, ts.serialize_cdr(msg, msg.__msgtype__))


def test_ros2_mcap_mocap4r2_rigid_bodies(tmp_path):
    bag = tmp_path / "bag"
    _mocap4r2_bag(bag)
    out = tmp_path / "o.mcap"
    result = import_file(ImportConfig(bag, out))
    assert result.format == "rosbag2" and result.samples == 2 * N and result.warnings == []
    got = _by_body(out)
    _check(got["lead"], 0)
    _check(got["wing"], 1)


def test_mcap_bag_cut_short_by_a_killed_recorder(tmp_path):
    bag = tmp_path / "bag"
    _mocap4r2_bag(bag, n=5000)  # two 1 MB chunks and a part: the tear loses only the chunk it cuts
    (bag / "metadata.yaml").unlink()  # the recorder writes it when it closes
    mcap_file = next(bag.glob("*.mcap"))
    data = mcap_file.read_bytes()
    mcap_file.write_bytes(data[: int(len(data) * 0.85)])
    r = subprocess.run([sys.executable, "-m", "tools.cli", "import", str(bag), "--out", str(tmp_path / "o.mcap")],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "warning: the bag ends inside a record" in r.stderr and "killed" in r.stderr
    got = _by_body(tmp_path / "o.mcap")
    n = len(got["lead"])
    assert 1000 < n < 5000 and len(got["wing"]) == n
    assert f"imported the {2 * n} samples before the tear" in r.stderr
    _check(got["lead"], 0, n=n)
    mcap_file.write_bytes(data[: len(data) // 4])  # killed before the first chunk was whole
    r = subprocess.run([sys.executable, "-m", "tools.cli", "import", str(bag), "--out", str(tmp_path / "p.mcap")],
                       cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr and "ends inside its first chunk" in r.stderr


def test_bag_recorded_in_motive_y_up_world(tmp_path):
    """A driver that passes Motive's Y-up poses through: as ENU they read as a vehicle on its nose."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    bag = tmp_path / "bag"
    with Writer2(bag, version=9) as w:
        c = w.add_connection("/natnet/quad/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        for i in range(N):
            p, q = ned_to_yup(*truth(i / 100.0, 0))
            msg = ts.types["geometry_msgs/msg/PoseStamped"](header=_header(ts, i),
                                                            pose=_pose(ts, p, (q[1], q[2], q[3], q[0])))
            w.write(c, T0_NS + i * 10_000_000, ts.serialize_cdr(msg, msg.__msgtype__))
    import_file(ImportConfig(bag, tmp_path / "enu.mcap"))
    wrong = _by_body(tmp_path / "enu.mcap")["quad"]
    p0, q0 = truth(0.0, 0)
    assert np.degrees(quat_angle_between(wrong[0].q_frd_ned, q0)) > 60  # the issue: tens of degrees off
    assert abs(wrong[0].position_ned[2] - p0[2]) > 0.5  # the height went into a horizontal axis
    for kw in ({"frame": "yup"}, {"up": "y"}):
        out = tmp_path / f"{next(iter(kw.values()))}.mcap"
        import_file(ImportConfig(bag, out, **kw))
        _check(_by_body(out)["quad"], 0)


def test_bag_without_pose_topics_and_frame_option_misuse(tmp_path):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    bag = tmp_path / "bag"
    with Writer2(bag, version=9) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"))
    with pytest.raises(ValueError, match=r"no pose topics \(found /chatter \(std_msgs/msg/String\)\); pose topics"):
        import_file(ImportConfig(bag, tmp_path / "o.mcap"))
    csv = tmp_path / "a.csv"
    csv.write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n")
    with pytest.raises(ValueError, match="--frame applies to bags"):
        import_file(ImportConfig(csv, tmp_path / "o.mcap", frame="yup"))


def test_sqlite3_bag_of_a_killed_recorder_without_metadata_yaml(tmp_path):
    bag = tmp_path / "bag"
    _mocap4r2_bag(bag, storage=StoragePlugin.SQLITE3)
    (bag / "metadata.yaml").unlink()
    result = import_file(ImportConfig(bag, tmp_path / "o.mcap"))
    assert result.samples == 2 * N and any("no metadata.yaml" in w for w in result.warnings)
    got = _by_body(tmp_path / "o.mcap")
    _check(got["lead"], 0)
    _check(got["wing"], 1)
