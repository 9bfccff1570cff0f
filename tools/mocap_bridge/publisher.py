"""Observations -> native v1 poses on ``mocap/<body>/pose``: selection, renaming, frame mapping, seq numbering.

Selection: with ``--body`` options only the named bodies are published (under their output names), and a named body
absent from a frame is published untracked (the loop then knows the body is lost, not the network); without, every
body the mocap streams is published under ``config.output_name`` of its name (NatNet bodies not yet named by a
NAT_MODELDEF are held back, counted in ``unnamed``; so is a whole frame while a ``--body NAME`` cannot be told
from the others yet).

Seq: a source with frame numbers (NatNet) gives seq = frame number + offset, so a lost frame leaves a gap and the
lockstep vehicle's ``lk_pose_seq`` (its frame number) is the seq the loop waits for. A frame not newer than the
body's last one is a duplicate or, up to ``reorder_window`` back, late (reordered on the way): dropped and counted.
Further back, the server restarted: the offset moves so the seq goes on from the last one (``restarts``). Sources
without frame numbers count their samples.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from interfaces.frames import MocapFrame
from interfaces.pose_wire import SEQ_MODULUS, PoseSample, encode_pose, pose_key
from tools.mocap_bridge.config import BodySpec, output_name
from tools.mocap_bridge.sources import Observation
from tools.mocap_bridge.stats import BodyStats


@dataclass
class _Body:
    name: str
    publisher: zenoh.Publisher
    stats: BodyStats
    last_frame: int | None = None
    offset: int = 0
    seq: int = -1


class PosePublisher:
    """One Zenoh publisher per output body (the session is the caller's). ``publish(observations)`` per frame."""

    def __init__(self, session: zenoh.Session, frame: MocapFrame, bodies: tuple[BodySpec, ...] = (), *,
                 reorder_window: int = 10, clock_ns: Callable[[], int] = time.time_ns,
                 block_on_congestion: bool = False) -> None:
        """``block_on_congestion``: a full Zenoh transmission queue blocks instead of dropping the sample (as
        ``MocapEmulator``'s option: for lockstep, where every pose is waited for; live, a fresh pose matters more)."""
        self._session = session
        self._congestion = zenoh.CongestionControl.BLOCK if block_on_congestion else zenoh.CongestionControl.DROP
        self.frame = frame
        self.specs = bodies
        self.reorder_window = reorder_window
        self._clock_ns = clock_ns
        self.bodies: dict[str, _Body] = {}
        self.unnamed = 0
        for spec in bodies:
            self._body(spec.output)

    def _body(self, name: str) -> _Body:
        b = self.bodies.get(name)
        if b is None:
            pub = self._session.declare_publisher(pose_key(name), express=True, congestion_control=self._congestion)
            b = self.bodies[name] = _Body(name, pub, BodyStats())
        return b

    def _route(self, observations: list[Observation]) -> list[tuple[str, Observation | None]]:
        if not self.specs:
            out = []
            for o in observations:
                if not o.name:
                    self.unnamed += 1
                    continue
                out.append((output_name(o.name), o))
            return out
        if any(spec.source_name is not None for spec in self.specs) and any(not o.name for o in observations):
            self.unnamed += 1  # bodies not named yet (NatNet: before the data descriptions): which is which?
            return []
        routed = []
        for spec in self.specs:
            match = next((o for o in observations
                          if (spec.source_id is not None and o.source_id == spec.source_id)
                          or (spec.source_name is not None and o.name == spec.source_name)), None)
            routed.append((spec.output, match))
        return routed

    def _next_seq(self, b: _Body, frame_number: int | None) -> int | None:
        if frame_number is None:
            return (b.seq + 1) % SEQ_MODULUS
        if b.last_frame is not None and frame_number <= b.last_frame:
            if frame_number == b.last_frame:
                b.stats.duplicates += 1
                return None
            if b.last_frame - frame_number <= self.reorder_window:
                b.stats.late += 1
                return None
            b.stats.restarts += 1  # the server restarted its frame count: go on from the last seq
            b.offset = b.seq + 1 - frame_number
        elif b.last_frame is not None:
            b.stats.lost += frame_number - b.last_frame - 1
        b.last_frame = frame_number
        return (frame_number + b.offset) % SEQ_MODULUS

    def publish(self, observations: list[Observation]) -> int:
        """Publish one frame's bodies; returns the samples put."""
        n = 0
        frame_number = next((o.frame_number for o in observations), None)
        t_any = next((o.t_capture_ns for o in observations), None)
        for name, o in self._route(observations):
            b = self._body(name)
            seq = self._next_seq(b, o.frame_number if o is not None else frame_number)
            if seq is None:
                continue
            b.seq = seq
            t_cap = o.t_capture_ns if o is not None else (t_any if t_any is not None else self._clock_ns())
            if o is not None and o.tracked:
                p, q = self.frame.to_ned(o.position, o.q_wxyz)
                t_pub = o.t_publish_ns if o.t_publish_ns is not None else self._clock_ns()
                sample = PoseSample(seq, t_cap, t_pub, True, p, q)
            else:
                t_pub = o.t_publish_ns if o is not None and o.t_publish_ns is not None else self._clock_ns()
                sample = PoseSample.untracked(seq, t_cap, t_pub)
            b.publisher.put(encode_pose(sample))
            b.stats.record(sample, None if o is None else o.latency_s)
            n += 1
        return n

    def publishers(self) -> list[zenoh.Publisher]:
        return [b.publisher for b in self.bodies.values()]

    def close(self) -> None:
        for b in self.bodies.values():
            b.publisher.undeclare()
        self.bodies.clear()
