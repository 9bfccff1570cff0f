"""OptiTrack NatNet 3.x / 4.x wire format: the one encoder and decoder of the project (client and emulator).

The layout follows NaturalPoint's NatNet SDK (``NatNetTypes.h``, the SDK's ``PythonClient/NatNetClient.py`` and
``PacketClient.cpp``): every UDP datagram is ``uint16 message id, uint16 payload size, payload``, little-endian.

- ``messages``: the header, NAT_CONNECT / NAT_SERVERINFO (``sSender_Server``: name, versions, the high-resolution
  clock frequency, data port, multicast flag and group), keep-alive, echo (clock sync), requests and responses, and
  the data descriptions (NAT_MODELDEF: rigid-body names and ids).
- ``frame``: NAT_FRAMEOFDATA, rigid bodies with their tracking-valid flag and Motive's timestamps
  (mid-exposure, camera data received, transmit; host clock ticks).

Versions (``SUPPORTED``): 3.0, 3.1 (Motive 2.x), 4.0 (Motive 3.0) and 4.1+ (Motive 3.1+: every data section's count
is followed by its size in bytes). NatNet 2.x and earlier (no high-resolution timestamps) are refused by name.
"""

from __future__ import annotations

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_DISCONNECTBYTIMEOUT = 11
NAT_ECHOREQUEST = 12
NAT_ECHORESPONSE = 13
NAT_DISCOVERY = 14
NAT_UNRECOGNIZED_REQUEST = 100

DEFAULT_COMMAND_PORT = 1510
DEFAULT_DATA_PORT = 1511
DEFAULT_MULTICAST_ADDRESS = "239.255.42.99"
MAX_NAMELENGTH = 256

Version = tuple[int, int, int, int]
SUPPORTED = ((3, 0), (3, 1), (4, 0), (4, 1))
"""(major, minor) layouts this module reads and writes; a 4.x with x > 1 is read as 4.1."""

RB_TRACKING_VALID = 0x01
"""Rigid body ``params`` bit 0: the body was tracked in this frame (NatNet >= 2.6)."""
FRAME_RECORDING = 0x01
FRAME_MODELS_CHANGED = 0x02
"""Frame ``params`` bit 1: the tracked model list changed (re-request the data descriptions)."""


class NatNetError(ValueError):
    """A datagram that does not decode; ``reason`` names what was wrong (counted by the client)."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"NatNet {reason}: {detail}")
        self.reason = reason
        self.detail = detail


def parse_version(text: str) -> Version:
    """"4.1" or "3.0.0.0" -> (4, 1, 0, 0); ValueError with the text otherwise."""
    parts = text.strip().split(".")
    try:
        nums = [int(p) for p in parts]
    except ValueError:
        nums = []
    if not 2 <= len(nums) <= 4 or not all(0 <= n <= 255 for n in nums):
        raise ValueError(f"NatNet version {text!r} must look like 4.1 or 3.0.0.0")
    return (*nums, 0, 0)[:4]  # type: ignore[return-value]


def version_text(v: Version) -> str:
    return ".".join(str(x) for x in v[:2]) if v[2:] == (0, 0) else ".".join(str(x) for x in v)


def check_supported(v: Version) -> None:
    """Raise ``NatNetError("version", ...)`` for a stream version this module cannot read."""
    if v[0] < 3 or v[0] > 4 or (v[0] == 3 and v[1] > 1):
        supported = ", ".join(f"{a}.{b}" for a, b in SUPPORTED)
        raise NatNetError("version", f"server streams NatNet {version_text(v)}; supported: {supported}")


def layout(v: Version) -> tuple[int, int]:
    """The (major, minor) layout a stream version is read with (4.2+ reads as 4.1)."""
    check_supported(v)
    return (4, 1) if v[0] == 4 and v[1] >= 1 else (v[0], v[1])
