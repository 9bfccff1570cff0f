"""The link's side of the lockstep handshake (docs/contracts.md "Lockstep handshake").

The simulated vehicle sends, at each sync point, a ``NAMED_VALUE_INT lk_pose_seq`` (the seq of its newest mocap
publication) and then the sync ATTITUDE. The telemetry (``offboard.link_telemetry``) records the value *with* the
ATTITUDE that follows it; the loop's ticker (``offboard.ticker.LockstepTicker``) blocks in ``wait_attitude_after``
until the vehicle's next ATTITUDE, reads its ``lk_pose_seq``, ticks, and answers with
``MavlinkLink.send_setpoint(sp, time_boot_ms=T_ms)``.

The wire names are ``interfaces.lockstep_wire``'s, the one copy both ends read.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from interfaces.lockstep_wire import LK_POSE_SEQ_NAME, LK_POSE_SEQ_NAMES

if TYPE_CHECKING:
    from offboard.link_telemetry import Telemetry
    from offboard.link_types import Attitude

__all__ = ["LockstepSync", "LK_POSE_SEQ_NAME", "LK_WIRE_NAMES"]

LK_WIRE_NAMES = LK_POSE_SEQ_NAMES
"""The spellings the link accepts (``interfaces.lockstep_wire.LK_POSE_SEQ_NAMES``)."""


class LockstepSync:
    """``link.lockstep``: wait for the vehicle's next sync ATTITUDE and read the pose seq it announced."""

    def __init__(self, telemetry: Telemetry) -> None:
        self._telemetry = telemetry

    def wait_attitude_after(self, time_boot_ms: int, timeout_s: float) -> Attitude | None:
        """Block until the newest ATTITUDE has ``time_boot_ms`` > the given one; that ATTITUDE, or None on timeout.

        Pass -1 for "any ATTITUDE". The vehicle's ``time_boot_ms`` restarting (reboot) is not followed: pass -1 again.
        """
        telemetry = self._telemetry

        def newer():
            att = telemetry.attitude
            return att if att is not None and att.time_boot_ms > time_boot_ms else None

        return telemetry.wait_for(newer, time.monotonic() + timeout_s)

    def pose_seq(self) -> int | None:
        """The ``lk_pose_seq`` that arrived before the newest ATTITUDE (-1: no pose published yet; None: none came)."""
        att = self._telemetry.attitude
        return None if att is None else att.lk_pose_seq
