"""The ground-station part of the transcript script (``tools/transcript.py``): what a GCS or SDK asks besides
flying, recorded the same way so a SITL run pins it (``pvtol transcript --sitl``) and ``compare`` checks it.

Steps (each harmless to the ones after it: no mode change, no arming, the FTP session closed): PING (target 0/0);
MISSION_REQUEST_LIST per mission type; MAVFTP OpenFileRO of ``@PARAM/param.pck``; PARAM_SET of a parameter that does
not exist (the STATUSTEXT it provokes, if any); REQUEST_MESSAGE(HOME_POSITION) with no global origin set; the
SYS_STATUS pre-arm bit.
"""

from __future__ import annotations

import struct
import time

from interfaces.mavlink import mavlink as M

__all__ = ["client_steps"]

_FTP = struct.Struct("<HBBBBBBI")
_MISSION_TYPES = {"mission": M.MAV_MISSION_TYPE_MISSION, "fence": M.MAV_MISSION_TYPE_FENCE,
                  "rally": M.MAV_MISSION_TYPE_RALLY}


def _first(probe, types: str, seconds: float, cond=lambda m: True):
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        msg = probe._recv(left, types)
        if msg is not None and cond(msg):
            return msg
    return None


def _texts(probe, seconds: float) -> list[str]:
    out = []
    end = time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        msg = probe._recv(left, "STATUSTEXT")
        if msg is not None:
            out.append(msg.text)
    return out


def _ftp(probe, seq: int, opcode: int, data: bytes = b""):
    body = _FTP.pack(seq, 1, opcode, len(data), 0, 0, 0, 0) + data
    probe.conn.mav.file_transfer_protocol_send(0, probe.ts, probe.tc, list(body.ljust(251, b"\0")))


def client_steps(probe) -> dict:
    steps: dict = {}
    probe.conn.mav.ping_send(int(time.time() * 1e6), 7, 0, 0)
    steps["ping"] = {"answered": _first(probe, "PING", 1.5) is not None}
    counts = {}
    for name, mtype in _MISSION_TYPES.items():
        probe.conn.mav.mission_request_list_send(probe.ts, probe.tc, mtype)
        msg = _first(probe, "MISSION_COUNT", 1.5, lambda m, t=mtype: m.mission_type == t)
        counts[name] = None if msg is None else int(msg.count)
    steps["mission counts"] = counts
    _ftp(probe, 20, 4, b"@PARAM/param.pck\0")
    msg = _first(probe, "FILE_TRANSFER_PROTOCOL", 1.5)
    if msg is None:
        steps["ftp open @PARAM/param.pck"] = {"reply": None, "error": None}
    else:
        raw = bytes(msg.payload)
        _seq, _s, op, size, _req, *_rest = _FTP.unpack_from(raw)
        steps["ftp open @PARAM/param.pck"] = {"reply": {128: "ACK", 129: "NAK"}.get(op, str(op)),
                                              "error": raw[12] if op == 129 and size else None}
        _ftp(probe, 21, 1)  # TerminateSession
        _first(probe, "FILE_TRANSFER_PROTOCOL", 1.0)
    probe.conn.mav.param_set_send(probe.ts, probe.tc, b"PVTOL_NO_SUCH", 1.0, M.MAV_PARAM_TYPE_REAL32)
    steps["param set PVTOL_NO_SUCH"] = {"texts": sorted(t for t in _texts(probe, 1.5) if "PVTOL_NO_SUCH" in t)}
    ack = probe.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    steps["request HOME_POSITION, no origin"] = {"ack": ack, "sent": _first(probe, "HOME_POSITION", 1.0) is not None}
    probe.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_SYS_STATUS)
    msg = _first(probe, "SYS_STATUS", 1.5)
    pre = M.MAV_SYS_STATUS_PREARM_CHECK
    steps["SYS_STATUS prearm bit"] = None if msg is None else {
        "present": bool(msg.onboard_control_sensors_present & pre),
        "enabled": bool(msg.onboard_control_sensors_enabled & pre),
    }
    return steps
