"""The names and messages of the vehicle <-> offboard lockstep handshake (docs/contracts.md "Lockstep handshake").

The sync message is ATTITUDE; in front of it the vehicle sends ``NAMED_VALUE_INT(time_boot_ms=T_ms,
name="lk_pose_seq", value=<seq of the newest mocap pose published, -1 if none>)``. ``NAMED_VALUE_INT.name`` is
char[10], so the wire carries ``"lk_pose_se"``; a receiver accepts both spellings.
"""

from __future__ import annotations

from interfaces.mavlink import mavlink

__all__ = ["SYNC_MESSAGE_ID", "LK_POSE_SEQ_NAME", "LK_POSE_SEQ_WIRE", "LK_POSE_SEQ_NAMES", "NO_POSE_SEQ"]

SYNC_MESSAGE_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE
"""The vehicle's sync message: sync points are the ATTITUDE stream's emission times."""
LK_POSE_SEQ_NAME = "lk_pose_seq"
LK_POSE_SEQ_WIRE = LK_POSE_SEQ_NAME.encode()[:10]
"""The name as the vehicle sends it (char[10]: ``b"lk_pose_se"``)."""
LK_POSE_SEQ_NAMES = (LK_POSE_SEQ_NAME, LK_POSE_SEQ_NAME[:10])
"""Spellings a receiver accepts (the contract's and the truncated wire one)."""
NO_POSE_SEQ = -1
"""``lk_pose_seq`` before the first pose is published."""
