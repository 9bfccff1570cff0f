"""ROS bags (ROS 1, ROS 2 sqlite3 and mcap; ``tools.importers.bag_messages``) with pose topics -> samples.

Message types, each a body per topic unless said otherwise:

- ``geometry_msgs/PoseStamped`` (vrpn_mocap, mocap_optitrack, natnet_ros2), ``PoseWithCovarianceStamped``,
  ``TransformStamped`` (vicon_bridge), ``nav_msgs/Odometry`` (its pose);
- ``tf2_msgs/TFMessage`` (``/tf``): one body per child frame whose parent is a root of the bag's tree (a frame that
  is never a child: the mocap world), so a robot's own joint frames are not taken for world poses;
- ``mocap4r2_msgs/RigidBodies``: one body per ``rigid_body_name``.

A topic's body name: trailing components named ``pose`` (or ``pose_stamped``, ``odom``, ...) are dropped and the
last remaining one is used, so ``/vrpn_mocap/rb1/pose``, ``/mocap/rb1/pose`` and ``/rb1/pose`` all give ``rb1``;
``--body`` renames by topic or by that derived name (TF and mocap4r2 bodies by frame / rigid body name).
``t_capture_ns`` is the header stamp (the bag time if the stamp is zero), ``t_receive_ns`` the bag time; ``seq``
counts each body's samples from 0. NaN poses and zero quaternions are untracked samples.

Frames: ROS poses are ENU/FLU (REP 103) and converted to NED/FRD; ``frame`` says otherwise for a bag recorded in
a mocap's own frame (``yup``: Motive's Y-up world passed through unconverted; ``zup``; ``ned``). The mapping is
``interfaces.frames.MocapFrame``.
"""

from __future__ import annotations

import math
from pathlib import Path

from interfaces.frames import MocapFrame, quat_normalize
from tools.importers import BodyNamer, ImportedLog
from tools.importers.bag_messages import iter_bag
from tools.mocap_log import MocapRecord

POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
    "tf2_msgs/msg/TFMessage",
    "mocap4r2_msgs/msg/RigidBodies",
)
UNIT_TOLERANCE = 1e-2
_POSE_SUFFIXES = ("pose", "pose_stamped", "posestamped", "odom", "odometry", "transform")


def body_name_from_topic(topic: str) -> str:
    parts = [p for p in topic.split("/") if p]
    while len(parts) > 1 and parts[-1].lower() in _POSE_SUFFIXES:
        parts.pop()
    return parts[-1] if parts else topic


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _poses(msgtype: str, msg) -> list[tuple[str | None, str, int, object, object]]:
    """[(name or None for the topic's own, parent frame, stamp ns, position xyz, quaternion xyzw)] of a message."""
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return [(None, msg.header.frame_id, _stamp_ns(msg.header), msg.pose.position, msg.pose.orientation)]
    if msgtype in ("geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry"):
        return [(None, msg.header.frame_id, _stamp_ns(msg.header), msg.pose.pose.position, msg.pose.pose.orientation)]
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return [(None, msg.header.frame_id, _stamp_ns(msg.header), msg.transform.translation, msg.transform.rotation)]
    if msgtype == "tf2_msgs/msg/TFMessage":
        return [(t.child_frame_id, t.header.frame_id, _stamp_ns(t.header), t.transform.translation,
                 t.transform.rotation) for t in msg.transforms]
    if msgtype == "mocap4r2_msgs/msg/RigidBodies":
        stamp = _stamp_ns(msg.header)
        return [(rb.rigid_body_name, msg.header.frame_id, stamp, rb.pose.position, rb.pose.orientation)
                for rb in msg.rigidbodies]
    return []


def read_bag(path: str | Path, *, frame: str = "enu", rename=()) -> ImportedLog:
    path = Path(path)
    mapping = MocapFrame(frame)
    state: dict = {}
    raw: list[tuple[str, str, int, int, str | None, str, int, object, object]] = []
    for topic, msgtype, t_bag, n, msg in iter_bag(path, lambda t: t in POSE_TYPES, state):
        for name, parent, stamp, p, q in _poses(msgtype, msg):
            raw.append((topic, msgtype, t_bag, n, name, parent, stamp, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)))
    if not raw and state["truncated"] and not state["topics"]:
        raise ValueError(f"{path.name}: the bag ends inside its first chunk (a recorder killed before it wrote one "
                         "whole): nothing readable")
    if not raw:
        found = ", ".join(f"{t} ({m})" for t, m in sorted(state["topics"].items())) or "no topics"
        raise ValueError(f"{path.name}: no pose topics (found {found}); pose topics are "
                         f"{', '.join(t.replace('/msg/', '/') for t in POSE_TYPES)}")
    children = {r[4] for r in raw if r[1] == "tf2_msgs/msg/TFMessage"}
    namer = BodyNamer(rename)
    body_of: dict[tuple[str, str | None], str] = {}
    for key in sorted({(r[0], r[4], r[5]) for r in raw}, key=lambda k: (k[0], k[1] or "")):
        topic, name, parent = key
        if name is not None and parent in children:
            continue  # a TF child of a child: relative to a moving frame, not a world pose
        if (topic, name) not in body_of:
            body_of[(topic, name)] = namer(topic, body_name_from_topic(topic)) if name is None else namer(name)
    namer.check_unused()
    records: list[MocapRecord] = []
    origin: list[str] = []
    seq: dict[str, int] = {}
    for topic, _m, t_bag, n, name, _parent, stamp, p, q in raw:
        body = body_of.get((topic, name))
        if body is None:
            continue
        k = seq.get(body, 0)
        seq[body] = k + 1
        t_cap = stamp if stamp != 0 else t_bag
        where = f"{path.name}: topic {topic}, message {n}" + (f" ({name})" if name else "")
        origin.append(where)
        records.append(_record(body, k, t_cap, t_bag, p, q, mapping, where))
    warnings = []
    if state["truncated"]:
        warnings.append(f"the bag ends inside a record ({state.get('torn_file', path.name)}: the recorder was "
                        f"killed before it closed the file): imported the {len(records)} samples before the tear")
    if state.get("unclosed"):
        warnings.append("the bag has no metadata.yaml (the recorder did not close it): read its database directly")
    topics = ",".join(sorted({t for t, _ in body_of}))
    metadata = {
        "rosbag_topics": topics,
        "rosbag2_topics": topics,  # the key before ROS 1 bags were read: kept, the log metadata is a contract
        "frame_mapping": f"MocapFrame({frame!r}) -> NED/FRD (interfaces.frames)",
        "bag_frame": frame,
    }
    bodies = {(t if n is None else n): b for (t, n), b in body_of.items()}
    return ImportedLog(records, metadata, bodies, warnings=warnings, where=lambda i: origin[i])


def _record(body: str, k: int, t_cap: int, t_bag: int, p, q_xyzw, mapping: MocapFrame, where: str) -> MocapRecord:
    x, y, z, w = q_xyzw
    vals = (*p, w, x, y, z)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not all(math.isfinite(v) for v in vals) or norm == 0.0:  # a driver's way of saying "lost track"
        return MocapRecord(body, k, t_cap, t_cap, t_bag, False, None, None)
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise ValueError(f"{where}: quaternion norm {norm:.6g} is not 1")
    p_ned, q_ned = mapping.to_ned((float(p[0]), float(p[1]), float(p[2])), quat_normalize((w, x, y, z)))
    return MocapRecord(body, k, t_cap, t_cap, t_bag, True, p_ned, q_ned)
