"""ROS 2 bag import: bags written with ``rosbags`` (sqlite3 and mcap storage), PoseStamped topics in ENU/FLU."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mocap_fixtures import quat_close, truth
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from tools.importers import ImportConfig, import_file
from tools.importers.detect import detect_format
from tools.importers.rosbag import body_name_from_topic
from tools.mocap_log import read_mocap_log

TS = get_typestore(Stores.ROS2_HUMBLE)
T0_NS = 1_700_000_000_123_456_789

# Independent of interfaces.frames: NED <- ENU swaps east/north and flips up; FRD <- FLU flips y and z.
_ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_FROM_FRD = np.diag([1.0, -1.0, -1.0])


def _ros_pose_of(p_ned, q_ned):
    """ENU position and FLU->ENU quaternion (x, y, z, w) of a NED/FRD pose, via rotation matrices."""
    r_ned = Rotation.from_quat([q_ned[1], q_ned[2], q_ned[3], q_ned[0]]).as_matrix()
    r_enu = _ENU_FROM_NED @ r_ned @ _FLU_FROM_FRD  # v_enu = E R_ned F v_flu
    return _ENU_FROM_NED @ np.asarray(p_ned), Rotation.from_matrix(r_enu).as_quat()


def _msg(stamp_ns, p_enu, q_xyzw, frame_id="world"):
    Time = TS.types["builtin_interfaces/msg/Time"]
    Header = TS.types["std_msgs/msg/Header"]
    Point = TS.types["geometry_msgs/msg/Point"]
    Quaternion = TS.types["geometry_msgs/msg/Quaternion"]
    Pose = TS.types["geometry_msgs/msg/Pose"]
    PoseStamped = TS.types["geometry_msgs/msg/PoseStamped"]
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return PoseStamped(
        header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frame_id),
        pose=Pose(position=Point(x=float(p_enu[0]), y=float(p_enu[1]), z=float(p_enu[2])),
                  orientation=Quaternion(x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]),
                                         w=float(q_xyzw[3]))),
    )


def _write_bag(path, storage, n=120, nan_at=()):
    topics = {"/vrpn_mocap/drone1/pose": 0, "/mocap/drone2/pose": 1}
    with Writer(path, version=9, storage_plugin=storage) as w:
        conns = {t: w.add_connection(t, "geometry_msgs/msg/PoseStamped", typestore=TS) for t in topics}
        other = w.add_connection("/chatter", "std_msgs/msg/String", typestore=TS)
        for i in range(n):
            t = i / 100.0
            stamp = T0_NS + round(t * 1e9)
            for topic, k in topics.items():
                p_enu, q = _ros_pose_of(*truth(t, k))
                if k == 0 and i in nan_at:
                    p_enu = (math.nan, math.nan, math.nan)
                data = TS.serialize_cdr(_msg(stamp, p_enu, q), "geometry_msgs/msg/PoseStamped")
                w.write(conns[topic], stamp + 2_000_000, data)  # recorded 2 ms after capture
            if i % 10 == 0:
                String = TS.types["std_msgs/msg/String"]
                w.write(other, stamp, TS.serialize_cdr(String(data="hi"), "std_msgs/msg/String"))
    return topics


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP], ids=["sqlite3", "mcap"])
def test_rosbag2_round_trip(tmp_path, storage):
    bag = tmp_path / "bag"
    _write_bag(bag, storage, nan_at=(30, 31))
    assert detect_format(bag) == "rosbag2"
    out = tmp_path / "log.mcap"
    result = import_file(ImportConfig(bag, out, rename=(("drone2", "follower"),)))
    assert result.format == "rosbag2" and result.samples == 240 and result.untracked == 2
    assert result.bodies == {"/mocap/drone2/pose": "follower", "/vrpn_mocap/drone1/pose": "drone1"}
    log = read_mocap_log(out)
    for body, k in (("drone1", 0), ("follower", 1)):
        recs = [r for r in log.records if r.body == body]
        assert [r.seq for r in recs] == list(range(120))
        for i, r in enumerate(recs):
            t = i / 100.0
            assert r.t_capture_ns == T0_NS + round(t * 1e9)
            assert r.t_receive_ns == r.t_capture_ns + 2_000_000
            if k == 0 and i in (30, 31):
                assert not r.tracked
                continue
            p, q = truth(t, k)
            assert r.tracked
            assert r.position_ned == pytest.approx(p, abs=1e-12)
            assert quat_close(r.q_frd_ned, q, 1e-12)


def test_rosbag2_storage_file_directly_and_errors(tmp_path):
    bag = tmp_path / "bag"
    _write_bag(bag, StoragePlugin.MCAP, n=5)
    mcap_file = next(bag.glob("*.mcap"))
    assert detect_format(mcap_file) == "rosbag2"
    result = import_file(ImportConfig(mcap_file, tmp_path / "a.mcap"))
    assert result.samples == 10
    with pytest.raises(ValueError, match="unknown sources"):
        import_file(ImportConfig(bag, tmp_path / "b.mcap", rename=(("nope", "x"),)))
    # a pvtol mocap log is not an input
    with pytest.raises(ValueError, match="already a pvtol mocap log"):
        detect_format(tmp_path / "a.mcap")


def test_bag_without_pose_topics(tmp_path):
    bag = tmp_path / "bag"
    with Writer(bag, version=9) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=TS)
        w.write(c, 1, TS.serialize_cdr(TS.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"))
    with pytest.raises(ValueError, match=r"no pose topics \(found /chatter"):
        import_file(ImportConfig(bag, tmp_path / "o.mcap"))


def test_body_name_from_topic():
    assert body_name_from_topic("/vrpn_mocap/rb1/pose") == "rb1"
    assert body_name_from_topic("/rb1/pose") == "rb1"
    assert body_name_from_topic("/drone_pose") == "drone_pose"
    assert body_name_from_topic("/a/b/pose_stamped") == "b"
