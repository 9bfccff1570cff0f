"""MAVLink FTP (FILE_TRANSFER_PROTOCOL) as a server with no files: every open or listing is answered with a NAK.

Why: MAVProxy (``mavproxy_param.py``) first asks for ``@PARAM/param.pck`` over MAVFTP and falls back to
PARAM_REQUEST_LIST only when that fails; unanswered, it waits for its FTP timeout (~11 s) first. PX4's server
(``src/modules/mavlink/mavlink_ftp.cpp`` ``MavlinkFTP::_process_request``) has no ``@PARAM`` virtual file: the open
fails with ENOENT, which it reports as a NAK with ``kErrFileNotFound`` (10) and size 1; the reply's ``seq_number`` is
the request's + 1, ``req_opcode`` the request's opcode. The same NAK is given for ArduPilot, which does serve
``@PARAM/param.pck`` (``libraries/AP_Filesystem/AP_Filesystem_Param.cpp``): a deliberate departure (README), the
client then reads the parameters with PARAM_REQUEST_LIST as it does from PX4.

Payload header (MAVLink FTP spec): seq u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8,
padding u8, offset u32, then data[239].
"""

from __future__ import annotations

import struct

__all__ = ["FtpServer", "OP_ACK", "OP_NAK", "ERR_FILE_NOT_FOUND", "ERR_UNKNOWN_COMMAND"]

_HDR = struct.Struct("<HBBBBBBI")
OP_TERMINATE_SESSION = 1
OP_RESET_SESSIONS = 2
OP_ACK = 128
OP_NAK = 129
ERR_FILE_NOT_FOUND = 10
ERR_UNKNOWN_COMMAND = 7
_NO_FILE_OPS = frozenset(range(3, 17))
"""ListDirectory .. ListDirectoryWithTime (every operation that names or reads a file): no such file."""


class FtpServer:
    def __init__(self, encoder) -> None:
        self._enc = encoder

    def handle(self, m) -> list:
        payload = bytes(m.payload)
        if len(payload) < _HDR.size:
            return []
        seq, session, opcode, _size, _req, _burst, _pad, offset = _HDR.unpack_from(payload)
        if opcode in (OP_TERMINATE_SESSION, OP_RESET_SESSIONS):
            reply, data = OP_ACK, b""
        elif opcode in _NO_FILE_OPS:
            reply, data = OP_NAK, bytes([ERR_FILE_NOT_FOUND])
        else:
            reply, data = OP_NAK, bytes([ERR_UNKNOWN_COMMAND])
        body = _HDR.pack((seq + 1) & 0xFFFF, session, reply, len(data), opcode, 0, 0, offset) + data
        return [self._enc.file_transfer_protocol_encode(0, m.get_srcSystem(), m.get_srcComponent(),
                                                         list(body.ljust(251, b"\0")))]
