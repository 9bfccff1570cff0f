"""MAVLink FTP (FILE_TRANSFER_PROTOCOL): the few virtual files an autopilot serves, NAKs for everything else.

Why: MAVProxy (``mavproxy_param.py``) and QGroundControl fetch the parameters as ``@PARAM/param.pck`` over MAVFTP
first and fall back to PARAM_REQUEST_LIST only when that fails; unanswered, MAVProxy waits for its ~11 s FTP timeout.

- ArduPilot (``libraries/GCS_MAVLink/GCS_FTP.cpp``, ``libraries/AP_Filesystem/AP_Filesystem_Param.cpp``) serves
  ``@PARAM/param.pck`` (``?withdefaults=1`` adds the defaults; ``sim_bridge.param_pack``): OpenFileRO -> ACK with
  the file size (u32), then ReadFile / BurstReadFile -> ACKs carrying up to 239 bytes at the asked offset (a burst
  sends to the end of the file and marks its last packet ``burst_complete``), NAK ``EndOfFile`` (6) past the end;
  TerminateSession / ResetSessions -> ACK.
- PX4 (``src/modules/mavlink/mavlink_ftp.cpp`` ``MavlinkFTP::_process_request``) has no ``@PARAM`` virtual file: the
  open fails with ENOENT, reported as NAK ``kErrFileNotFound`` (10), size 1; MAVProxy falls back at once.

Every reply's ``seq_number`` is the request's + 1 and ``req_opcode`` the request's opcode. Other files and
operations (listing, writing, CRC): NAK FileNotFound, unknown opcodes NAK UnknownCommand (7).
Payload header (MAVLink FTP spec): seq u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8,
padding u8, offset u32, then data[239].
"""

from __future__ import annotations

import struct
from collections.abc import Callable

__all__ = ["FtpServer", "OP_ACK", "OP_NAK", "ERR_FILE_NOT_FOUND", "ERR_EOF", "ERR_UNKNOWN_COMMAND"]

_HDR = struct.Struct("<HBBBBBBI")
MAX_DATA = 239
OP_TERMINATE_SESSION = 1
OP_RESET_SESSIONS = 2
OP_OPEN_FILE_RO = 4
OP_READ_FILE = 5
OP_BURST_READ_FILE = 15
OP_ACK = 128
OP_NAK = 129
ERR_FAIL = 1
ERR_INVALID_SESSION = 4
ERR_EOF = 6
ERR_UNKNOWN_COMMAND = 7
ERR_FILE_NOT_FOUND = 10
_NO_FILE_OPS = frozenset(range(3, 17))
"""ListDirectory .. ListDirectoryWithTime (every operation that names or reads a file)."""
_MAX_SESSIONS = 4


class FtpServer:
    """``files``: path (without ``?query``) -> ``make(query) -> bytes``, read when the file is opened."""

    def __init__(self, encoder, files: dict[str, Callable[[str], bytes]] | None = None) -> None:
        self._enc = encoder
        self._files = dict(files or {})
        self._sessions: dict[int, bytes] = {}

    def handle(self, m) -> list:
        payload = bytes(m.payload)
        if len(payload) < _HDR.size:
            return []
        seq, session, opcode, size, _req, _burst, _pad, offset = _HDR.unpack_from(payload)
        data = payload[_HDR.size : _HDR.size + size]

        def reply(op: int, body: bytes = b"", *, off: int = offset, sess: int = session, burst: int = 0):
            hdr = _HDR.pack((seq + 1) & 0xFFFF, sess, op, len(body), opcode, burst, 0, off)
            return self._enc.file_transfer_protocol_encode(
                0, m.get_srcSystem(), m.get_srcComponent(), list((hdr + body).ljust(251, b"\0")))

        def nak(code: int):
            return [reply(OP_NAK, bytes([code]))]

        if opcode == OP_TERMINATE_SESSION:
            self._sessions.pop(session, None)
            return [reply(OP_ACK)]
        if opcode == OP_RESET_SESSIONS:
            self._sessions.clear()
            return [reply(OP_ACK)]
        if opcode == OP_OPEN_FILE_RO:
            path, _, query = data.split(b"\0", 1)[0].decode("ascii", "replace").partition("?")
            make = self._files.get(path)
            if make is None:
                return nak(ERR_FILE_NOT_FOUND)
            if len(self._sessions) >= _MAX_SESSIONS:
                return nak(ERR_FAIL)
            # the session is the one the request names (GCS_FTP.cpp keeps request.session; MAVProxy picks its own)
            content = make(query)
            self._sessions[session] = content
            return [reply(OP_ACK, struct.pack("<I", len(content)), off=0)]
        if opcode in (OP_READ_FILE, OP_BURST_READ_FILE):
            content = self._sessions.get(session)
            if content is None:
                return nak(ERR_INVALID_SESSION)
            if offset >= len(content):
                return nak(ERR_EOF)
            step = max(1, min(size or MAX_DATA, MAX_DATA))
            if opcode == OP_READ_FILE:
                return [reply(OP_ACK, content[offset : offset + step])]
            offsets = range(offset, len(content), step)
            return [reply(OP_ACK, content[o : o + step], off=o, burst=int(o == offsets[-1])) for o in offsets]
        if opcode in _NO_FILE_OPS:
            return nak(ERR_FILE_NOT_FOUND)
        return nak(ERR_UNKNOWN_COMMAND)
