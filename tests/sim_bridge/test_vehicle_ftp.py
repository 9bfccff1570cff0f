"""MAVLink FTP and ``@PARAM/param.pck``: the file MAVProxy's own decoder reads back, the server's replies.

ArduPilot's file layout (``libraries/AP_Filesystem/AP_Filesystem_Param.cpp``) is checked by decoding it with
MAVProxy's ``param_ftp.ftp_param_decode``; the server rules are ``GCS_FTP.cpp`` (ArduPilot) and ``mavlink_ftp.cpp``
(PX4), see ``sim_bridge.ftp_server``.
"""

from __future__ import annotations

import struct

import pytest

from interfaces.mavlink import mavlink
from sim_bridge.config import VehicleConfig
from sim_bridge.ftp_server import ERR_EOF, ERR_FILE_NOT_FOUND, OP_ACK, OP_NAK, FtpServer
from sim_bridge.param_pack import MAGIC, MAGIC_DEFAULTS, param_pack

param_ftp = pytest.importorskip("MAVProxy.modules.lib.param_ftp")
M = mavlink
HDR = struct.Struct("<HBBBBBBI")


def test_param_pck_decodes_with_mavproxy_to_every_value_type_and_default():
    p = VehicleConfig(autopilot="ardupilot").param_table()
    p.store("GUID_OPTIONS", 8)
    p.store("MOT_THST_HOVER", 0.42)
    plain = param_ftp.ftp_param_decode(param_pack(p, with_defaults=False))
    assert struct.unpack("<H", param_pack(p, with_defaults=False)[:2])[0] == MAGIC
    assert [n.decode() for n, _v, _t in plain.params] == list(p.names)
    got = {n.decode(): (v, t) for n, v, t in plain.params}
    assert got["GUID_OPTIONS"] == (8, 3) and got["LAND_SPEED"] == (50, 2) and got["DISARM_DELAY"] == (10, 1)
    assert got["MOT_THST_HOVER"][0] == pytest.approx(0.42) and got["MOT_THST_HOVER"][1] == 4
    with_d = param_ftp.ftp_param_decode(param_pack(p, with_defaults=True))
    assert struct.unpack("<H", param_pack(p, with_defaults=True)[:2])[0] == MAGIC_DEFAULTS
    defaults = {n.decode(): v for n, v, _t in with_d.defaults}
    assert defaults["GUID_OPTIONS"] == 0 and defaults["MOT_THST_HOVER"] == pytest.approx(0.39)


_GCS = M.MAVLink(None, srcSystem=255, srcComponent=190)


def _request(enc, seq, session, opcode, size=0, offset=0, data=b""):
    body = HDR.pack(seq, session, opcode, size or len(data), 0, 0, 0, offset) + data
    m = _GCS.file_transfer_protocol_encode(0, 1, 1, list(body.ljust(251, b"\0")))
    return _GCS.decode(bytearray(m.pack(_GCS)))  # as the vehicle receives it: from the ground station 255/190


def _parse(reply):
    raw = bytes(reply.payload)
    seq, session, op, size, req, burst, _pad, offset = HDR.unpack_from(raw)
    return seq, session, op, req, burst, offset, raw[12 : 12 + size]


def test_ftp_server_open_burst_read_eof_and_nak():
    enc = M.MAVLink(None, srcSystem=1, srcComponent=1)
    content = bytes(range(256)) * 3
    srv = FtpServer(enc, {"@PARAM/param.pck": lambda q: content})
    # PX4-style NAK for a file the server does not have
    (r,) = srv.handle(_request(enc, 7, 3, 4, data=b"/fs/microsd/x\0"))
    assert _parse(r)[:4] == (8, 3, OP_NAK, 4) and _parse(r)[6] == bytes([ERR_FILE_NOT_FOUND])
    (r,) = srv.handle(_request(enc, 9, 66, 4, data=b"@PARAM/param.pck?withdefaults=1\0"))
    seq, session, op, req, _b, _o, data = _parse(r)
    assert (seq, session, op, req) == (10, 66, OP_ACK, 4) and struct.unpack("<I", data)[0] == len(content)
    burst = [_parse(x) for x in srv.handle(_request(enc, 10, 66, 15, size=239))]
    assert b"".join(d for *_x, d in burst) == content
    assert [b for _s, _se, _op, _r, b, _o, _d in burst] == [0] * (len(burst) - 1) + [1]
    (r,) = srv.handle(_request(enc, 11, 66, 5, size=239, offset=len(content)))
    assert _parse(r)[2] == OP_NAK and _parse(r)[6] == bytes([ERR_EOF])
    (r,) = srv.handle(_request(enc, 12, 66, 1))
    assert _parse(r)[2] == OP_ACK
