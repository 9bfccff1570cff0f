"""Options of ``pvtol mocap-bridge`` and the body selection / renaming rules."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from interfaces.frames import SYSTEM_FRAMES, UP_AXES
from interfaces.natnet import DEFAULT_COMMAND_PORT, Version
from interfaces.pose_wire import pose_key

NATNET = "natnet"
LIBMOTIONCAPTURE_SYSTEMS = ("vicon", "qualisys", "vrpn", "optitrack", "mock")
"""Systems served through the ``motioncapture`` package (the names its ``connect`` takes)."""
SYSTEMS = (NATNET, *LIBMOTIONCAPTURE_SYSTEMS)
STAMPS = ("latency", "server", "receive")
_BODY_CHARS = re.compile(r"[^A-Za-z0-9_-]")


class MocapBridgeError(RuntimeError):
    """A failure worth one line on the terminal (no traceback): what is wrong and what to check."""


@dataclass(frozen=True, slots=True)
class BodySpec:
    """``--body`` value: ``NAME`` (publish the mocap's body NAME under that name), ``NAME=OUT`` (rename),
    ``#ID=OUT`` (a NatNet streaming id, whatever its name)."""

    source_name: str | None
    source_id: int | None
    output: str

    @classmethod
    def parse(cls, text: str) -> BodySpec:
        src, _, out = text.partition("=")
        src = src.strip()
        out = out.strip() or src
        if not src:
            raise ValueError(f"--body {text!r}: give NAME, NAME=OUT or #ID=OUT")
        source_id = None
        if src.startswith("#"):
            try:
                source_id = int(src[1:])
            except ValueError:
                raise ValueError(f"--body {text!r}: #ID must be an integer streaming id") from None
            if out == src:
                raise ValueError(f"--body {text!r}: a streaming id needs an output name (#ID=OUT)")
        try:
            pose_key(out)
        except ValueError:
            raise ValueError(f"--body {text!r}: output name {out!r} must match [A-Za-z0-9_-]+") from None
        return cls(None if source_id is not None else src, source_id, out)


def output_name(source_name: str) -> str:
    """A mocap name as a Zenoh body name: characters outside [A-Za-z0-9_-] become '_' (``Rigid Body 1`` ->
    ``Rigid_Body_1``)."""
    return _BODY_CHARS.sub("_", source_name) or "_"


@dataclass(frozen=True, slots=True)
class MocapBridgeConfig:
    system: str = NATNET
    server: str = "127.0.0.1"
    """Host of the mocap server (Motive, Vicon Tracker, QTM, the VRPN server)."""
    port: int | None = None
    """NatNet command port (default 1510); Qualisys RT port (default 22222); unused by the others."""
    interface: str = "0.0.0.0"
    """Local interface the NatNet multicast group is joined on (the NIC facing Motive)."""
    multicast: bool | None = None
    """NatNet transport: None = as the server info says."""
    multicast_address: str | None = None
    data_port: int | None = None
    natnet_version: Version | None = None
    """Force the NatNet stream version (otherwise the server info's)."""
    bodies: tuple[BodySpec, ...] = ()
    """Selected bodies (empty: every body the mocap streams, under its sanitised name)."""
    up: str | None = None
    """Override the system's up axis ("y" or "z"); None: ``interfaces.frames.SYSTEM_FRAMES``."""
    yaw_offset_rad: float = 0.0
    stamp: str = "latency"
    zenoh_listen: tuple[str, ...] = ()
    zenoh_connect: tuple[str, ...] = ()
    zenoh_config: str | None = None
    timeout_s: float = 5.0
    """No frame at all within this time of the start: fail with a line saying what was heard."""
    status_s: float = 1.0
    """Status line interval (0: none)."""
    duration_s: float | None = None
    wait_subscriber_s: float = 0.0
    """Before the first frame, wait up to this long for a subscriber of every named output body."""
    block_on_congestion: bool = False
    """A full Zenoh queue blocks the bridge instead of dropping the sample (lockstep: every pose is waited for)."""
    reorder_window: int = 10
    """A frame up to this many frame numbers older than the newest is a late (reordered) one and dropped; further
    back, the server restarted and the seq continues from where it was."""

    def __post_init__(self) -> None:
        if self.system not in SYSTEMS:
            raise ValueError(f"mocap-bridge system {self.system!r} must be one of {', '.join(SYSTEMS)}")
        if self.system not in SYSTEM_FRAMES:
            raise ValueError(f"mocap-bridge system {self.system!r} has no axis convention")
        if self.up is not None and self.up not in UP_AXES:
            raise ValueError(f"mocap-bridge up {self.up!r} must be y or z")
        if self.stamp not in STAMPS:
            raise ValueError(f"mocap-bridge stamp {self.stamp!r} must be one of {', '.join(STAMPS)}")
        if self.system != NATNET and self.stamp == "server":
            raise ValueError("mocap-bridge stamp 'server' needs NatNet's timestamps (--system natnet)")
        if not math.isfinite(self.yaw_offset_rad) or abs(self.yaw_offset_rad) > 2 * math.pi:
            raise ValueError(f"mocap-bridge yaw offset {self.yaw_offset_rad!r} must be within +-360 deg")
        if self.port is not None and not 1 <= self.port <= 65535:
            raise ValueError(f"mocap-bridge port {self.port!r} must be in 1..65535")
        for name in ("timeout_s", "status_s", "wait_subscriber_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"mocap-bridge {name} {v!r} must be >= 0")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ValueError(f"mocap-bridge duration_s {self.duration_s!r} must be > 0")
        outs = [b.output for b in self.bodies]
        if len(set(outs)) != len(outs):
            raise ValueError(f"mocap-bridge: two --body options publish the same name ({', '.join(outs)})")

    @property
    def command_port(self) -> int:
        return self.port or DEFAULT_COMMAND_PORT
