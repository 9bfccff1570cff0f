"""The first step of each tick (STYLE.md 7, "snapshot inputs"): what the loop last heard, on the loop clock.

``LoopInputs.read`` takes the link's snapshot and the pose input's newest sample, feeds what is new to the estimator
(an ATTITUDE once per ``time_boot_ms``, a pose once per seq) and keeps, on the loop clock, when the vehicle was last
heard (``t_heartbeat``), its last attitude (``t_att``) and the last tracked pose (``t_mocap``), which the failsafes
and the flight state judge for staleness. In lockstep a sync just arrived, so everything is as fresh as sim time
``t``; in real time the ages come from the link's clock and the pose's receive time on the wire clock. A vehicle
clock that runs back by more than ``REBOOT_BACKSTEP_MS`` is a reboot (counted in ``vehicle_reboots``, an event).
"""

from __future__ import annotations

from collections.abc import Callable

from offboard.estimator import PlanarEstimator
from offboard.protocols import PoseInput
from offboard.ticker import REBOOT_BACKSTEP_MS


class LoopInputs:
    """``event(t, dict)`` records a loop event; ``on_pose(t, pose, t_rx_ns)`` runs for each new tracked pose before
    its time is kept (the mocap forwarder, the transport statistic); ``log_pose(t, pose, t_rx_ns)`` for each new
    pose, tracked or not (the flight log), or None."""

    def __init__(self, estimator: PlanarEstimator, mocap: PoseInput, *, lockstep: bool,
                 wire_clock_ns: Callable[[], int], event: Callable[[float, dict], None],
                 on_pose: Callable[[float, object, int], None],
                 log_pose: Callable[[float, object, int], None] | None) -> None:
        self.estimator, self.mocap, self.lockstep = estimator, mocap, lockstep
        self.wire_clock_ns = wire_clock_ns
        self._event, self._on_pose, self._log_pose = event, on_pose, log_pose
        self.t_heartbeat: float | None = None
        self.t_att: float | None = None
        self.t_mocap: float | None = None
        self.pose = None
        """The last tracked pose (its capture stamp gives the latency of each setpoint)."""
        self.new_pose_rx_ns: int | None = None
        """Receive time of a tracked pose that arrived since the last tick's send (``take_new_pose_rx_ns``)."""
        self.vehicle_reboots = 0
        self._last_att_ms: int | None = None
        self._last_pose_seq: int | None = None

    def capture_now_s(self, t: float) -> float:
        """Now on the pose capture clock: sim time in lockstep, the wire (realtime) clock otherwise."""
        return t if self.lockstep else self.wire_clock_ns() * 1e-9

    def take_new_pose_rx_ns(self) -> int | None:
        rx, self.new_pose_rx_ns = self.new_pose_rx_ns, None
        return rx

    def read(self, t: float, snap, now_capture_s: float) -> None:
        if self.lockstep or (snap.heartbeat_age_s is not None and snap.connected):
            # In lockstep a sync just arrived: the vehicle is alive at sim time t.
            age = 0.0 if self.lockstep else snap.heartbeat_age_s
            if snap.heartbeat_age_s is not None:
                self.t_heartbeat = t - age
        att = snap.attitude
        if att is not None and att.time_boot_ms != self._last_att_ms:
            self._attitude(t, att, snap, now_capture_s)
        latest = self.mocap.latest()
        if latest is not None:
            pose, t_rx_ns = latest
            if pose.seq != self._last_pose_seq:
                self._pose(t, pose, t_rx_ns)

    def _attitude(self, t: float, att, snap, now_capture_s: float) -> None:
        if self._last_att_ms is not None and att.time_boot_ms + REBOOT_BACKSTEP_MS < self._last_att_ms:
            # The vehicle's clock restarted: it rebooted, and whatever it was doing (armed, offboard) is gone.
            self.vehicle_reboots += 1
            self._event(t, {"type": "vehicle_reboot", "detail": f"vehicle time_boot_ms went back from "
                                                                f"{self._last_att_ms} to {att.time_boot_ms}"})
        self._last_att_ms = att.time_boot_ms
        age = 0.0 if self.lockstep else (snap.attitude_age_s or 0.0)
        self.t_att = t - age
        t_att_capture = t if self.lockstep else now_capture_s - age
        try:
            self.estimator.update_attitude(t_att_capture, att.roll, att.pitch, att.yaw, att.rollspeed,
                                           att.pitchspeed, att.yawspeed)
        except ValueError as exc:
            self._event(t, {"type": "reject", "source": "attitude", "reason": str(exc)})

    def _pose(self, t: float, pose, t_rx_ns: int) -> None:
        self._last_pose_seq = pose.seq
        self.estimator.update_mocap(pose.t_capture_ns * 1e-9, pose.position_ned, pose.q_frd_ned, pose.tracked)
        if pose.tracked:
            self.pose = pose
            self.new_pose_rx_ns = t_rx_ns
            self._on_pose(t, pose, t_rx_ns)
            if self.lockstep:
                self.t_mocap = t
            else:
                self.t_mocap = t - max(0.0, (self.wire_clock_ns() - t_rx_ns) * 1e-9)
        if self._log_pose is not None:
            self._log_pose(t, pose, t_rx_ns)
