"""The NatNet codec against the layouts of NaturalPoint's SDK (NatNetTypes.h, PythonClient/NatNetClient.py).

The reference bytes here are packed field by field with ``struct`` from the SDK's declarations, not with the
codec's own writer, so a layout mistake in the codec shows as a mismatch.
"""

from __future__ import annotations

import math
import struct

import pytest

from interfaces.frames import MocapFrame, euler_from_quat, quat_from_axis_angle, system_frame
from interfaces.natnet import (
    NAT_CONNECT,
    NAT_FRAMEOFDATA,
    NatNetError,
    check_supported,
    layout,
    parse_version,
)
from interfaces.natnet.frame import FrameOfData, RigidBodyData, decode_frame, encode_frame
from interfaces.natnet.messages import (
    RigidBodyDescription,
    ServerInfo,
    decode_connect,
    decode_model_definitions,
    decode_server_info,
    encode_connect,
    encode_model_definitions,
    encode_server_info,
    unpack_message,
)

VERSIONS = [(3, 0, 0, 0), (3, 1, 0, 0), (4, 0, 0, 0), (4, 1, 0, 0)]


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def test_connect_is_the_sdk_clients_packet():
    # PythonClient/NatNetClient.py send_request(NAT_CONNECT): 270 bytes, "Ping", version at 265..268, then a NUL
    datagram = encode_connect((4, 1, 0, 0))
    message_id, size = struct.unpack_from("<HH", datagram)
    assert (message_id, size, len(datagram)) == (NAT_CONNECT, 271, 275)
    payload = datagram[4:]
    assert payload[:4] == b"Ping" and payload[265:269] == bytes([4, 1, 0, 0])
    assert not any(payload[4:265]) and payload[269:] == b"\0\0"
    assert decode_connect(payload) == (4, 1, 0, 0)
    assert decode_connect(b"") is None  # libmotioncapture and the old PacketClient send an empty connect
    assert encode_connect(None) == struct.pack("<HH", NAT_CONNECT, 0)


def test_server_info_is_sSender_Server():
    # NatNetTypes.h, #pragma pack(1): char szName[256]; uint8 Version[4]; uint8 NatNetVersion[4];
    # uint64 HighResClockFrequency; uint16 DataPort; bool IsMulticast; uint8 MulticastGroupAddress[4]
    ref = struct.pack("<256s4B4BQH?4B", b"Motive", 3, 1, 0, 0, 4, 1, 0, 0, 10_000_000, 1511, True, 239, 255, 42, 99)
    info = ServerInfo("Motive", (3, 1, 0, 0), (4, 1, 0, 0), 10_000_000, 1511, True, "239.255.42.99")
    assert encode_server_info(info)[4:] == ref
    assert decode_server_info(ref) == info
    # a NatNet 2.x server sends sSender only: no clock, no connection info
    old = decode_server_info(ref[:264])
    assert old.natnet_version == (4, 1, 0, 0) and old.clock_frequency_hz is None and old.multicast is None


def _sdk_frame_31() -> bytes:
    """A NatNet 3.1 frame packed from the SDK's field list: one marker set, one rigid body, one labeled marker."""
    b = struct.pack("<i", 4242)  # frame number
    b += struct.pack("<i", 1) + b"quad\0" + struct.pack("<i", 1) + struct.pack("<3f", 0.1, 0.2, 0.3)  # marker sets
    b += struct.pack("<i", 0)  # legacy other markers
    b += struct.pack("<i", 1) + struct.pack("<i3f4ffh", 7, 1.5, 0.25, -2.0, 0.0, 0.6, 0.0, 0.8, 0.0005, 1)
    b += struct.pack("<i", 0)  # skeletons
    b += struct.pack("<i", 1) + struct.pack("<i3ffhf", 65537, 0.1, 0.2, 0.3, 0.014, 0, 0.0)  # labeled markers
    b += struct.pack("<i", 0) + struct.pack("<i", 0)  # force plates, devices
    b += struct.pack("<IIdQQQh", 0, 0, 35.3, 353_000_000, 355_000_000, 357_500_000, 0)
    return b


def test_decodes_a_frame_packed_from_the_sdk_layout():
    frame = decode_frame(_sdk_frame_31(), (3, 1, 0, 0))
    assert frame.frame_number == 4242
    (rb,) = frame.rigid_bodies
    assert rb.id == 7 and rb.position == (1.5, 0.25, -2.0) and rb.tracking_valid
    assert rb.q_wxyz == (f32(0.8), 0.0, f32(0.6), 0.0)
    assert (frame.mid_exposure_ticks, frame.data_received_ticks, frame.transmit_ticks) == (
        353_000_000, 355_000_000, 357_500_000)
    assert frame.timestamp_s == 35.3


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"{v[0]}.{v[1]}")
def test_frame_round_trip_per_version(version):
    bodies = (RigidBodyData(1, (f32(0.1), f32(-1.2), f32(3.3)), (0.0, 0.0, 0.0, 1.0), f32(0.001), 1),
              RigidBodyData(2, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, 0))
    frame = FrameOfData(99, bodies, 1.25, 10, 20, 30, timecode=5, timecode_sub=6, params=2,
                        marker_sets=(("a", ((0.5, 0.5, 0.5),)),), labeled_markers=((3, (1.0, 2.0, 3.0)),))
    datagram = encode_frame(frame, version)
    message_id, payload = unpack_message(datagram)
    assert message_id == NAT_FRAMEOFDATA
    got = decode_frame(payload, version)
    assert got.rigid_bodies == bodies
    assert (got.frame_number, got.timestamp_s, got.mid_exposure_ticks, got.data_received_ticks,
            got.transmit_ticks, got.params) == (99, 1.25, 10, 20, 30, 2)
    assert got.models_changed and not got.rigid_bodies[1].tracking_valid


def test_41_sections_carry_their_byte_counts():
    frame = FrameOfData(1, (RigidBodyData(1, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0)),))
    payload = encode_frame(frame, (4, 1, 0, 0))[4:]
    # frame number, marker sets (count 0, size 0), other markers (0, 0), rigid bodies (count 1, size 38)
    assert struct.unpack_from("<iiiiiii", payload) == (1, 0, 0, 0, 0, 1, 38)
    # against 4.0: each of the 8 sections gains a size, and 4.1 adds the (empty) asset section's count
    assert len(payload) - len(encode_frame(frame, (4, 0, 0, 0))[4:]) == 4 * 8 + 4


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"{v[0]}.{v[1]}")
def test_every_truncation_raises_a_natnet_error(version):
    frame = FrameOfData(7, (RigidBodyData(1, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0)),),
                        marker_sets=(("quad", ((0.1, 0.2, 0.3),)),))
    payload = encode_frame(frame, version)[4:]
    end = len(payload) - 4  # the end-of-data tag is not read
    for n in range(end):
        with pytest.raises(NatNetError):
            decode_frame(payload[:n], version)
    assert decode_frame(payload[:end], version).frame_number == 7


def test_garbage_counts_are_refused():
    with pytest.raises(NatNetError, match="count"):
        decode_frame(struct.pack("<ii", 1, -5) + bytes(64), (3, 1, 0, 0))
    with pytest.raises(NatNetError, match="truncated"):
        unpack_message(struct.pack("<HH", 7, 100) + bytes(10))


@pytest.mark.parametrize("version", VERSIONS, ids=lambda v: f"{v[0]}.{v[1]}")
def test_model_definitions_round_trip(version):
    bodies = [RigidBodyDescription("quad", 3), RigidBodyDescription("Rigid Body 2", 4, -1, (0.0, 0.1, 0.0))]
    _, payload = unpack_message(encode_model_definitions(bodies, version))
    got = decode_model_definitions(payload, version)
    assert [(b.name, b.id) for b in got] == [("quad", 3), ("Rigid Body 2", 4)]
    assert got[1].offset == (0.0, f32(0.1), 0.0)


def test_model_definitions_skip_other_descriptions():
    # 3.1: a marker set (type 0) and a skeleton (type 2) before the rigid body, parsed to be skipped
    skeleton_bone = b"bone\0" + struct.pack("<ii3fi", 1, -1, 0.0, 0.0, 0.0, 0)
    payload = struct.pack("<i", 3)
    payload += struct.pack("<i", 0) + b"quad\0" + struct.pack("<i", 2) + b"m1\0m2\0"
    payload += struct.pack("<i", 2) + b"skel\0" + struct.pack("<ii", 9, 1) + skeleton_bone
    payload += struct.pack("<i", 1) + b"quad\0" + struct.pack("<ii3fi", 5, -1, 0.0, 0.0, 0.0, 0)
    got = decode_model_definitions(payload, (3, 1, 0, 0))
    assert [(b.name, b.id) for b in got] == [("quad", 5)]
    # 4.1: an unknown description type is skipped by its byte count
    p41 = struct.pack("<i", 2) + struct.pack("<ii", 42, 3) + b"xyz"
    p41 += struct.pack("<ii", 1, 25) + b"quad\0" + struct.pack("<ii3fi", 5, -1, 0.0, 0.0, 0.0, 0)
    assert [(b.name, b.id) for b in decode_model_definitions(p41, (4, 1, 0, 0))] == [("quad", 5)]


def test_versions():
    assert parse_version("4.1") == (4, 1, 0, 0) and parse_version("3.0.0.0") == (3, 0, 0, 0)
    assert layout((4, 2, 0, 0)) == (4, 1)
    for bad in ((2, 9, 0, 0), (5, 0, 0, 0), (3, 2, 0, 0)):
        with pytest.raises(NatNetError, match="supported: 3.0, 3.1, 4.0, 4.1"):
            check_supported(bad)
    with pytest.raises(ValueError, match="must look like"):
        parse_version("four")


def test_system_frames_and_a_motive_pitch():
    assert system_frame("natnet").source == "yup" and system_frame("vicon").source == "zup"
    assert system_frame("natnet", up="z").source == "zup"
    with pytest.raises(ValueError, match="must be one of"):
        system_frame("kinect")
    # Motive Y-up: a nose-up pitch is a rotation about +Z (right); NatNet sends it as (qx, qy, qz, qw)
    q = quat_from_axis_angle((0.0, 0.0, 1.0), math.radians(10))
    rb = RigidBodyData(1, (0.0, 1.0, 0.0), (q[1], q[2], q[3], q[0]))
    p_ned, q_ned = MocapFrame("yup").to_ned(rb.position, rb.q_wxyz)
    assert p_ned == (0.0, 0.0, -1.0)  # 1 m up
    roll, pitch, yaw = euler_from_quat(q_ned)
    assert pitch == pytest.approx(math.radians(10)) and abs(roll) < 1e-12 and abs(yaw) < 1e-12
