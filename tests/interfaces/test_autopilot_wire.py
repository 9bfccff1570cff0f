"""The autopilot wire facts both ends share (interfaces.autopilot_modes, force_arm, param_encoding, lockstep_wire).

Pinned against pymavlink's own decoders where it has one (``mavutil.interpret_px4_mode``, ``mode_mapping_acm``) and
against the real sources cited in each module (PX4 ``px4_custom_mode.h``, ArduPilot ``GCS.h``, ``mode.h``). Both
ends are checked to read one another: the simulated vehicle's modes decode on the offboard side, a value the
offboard link encodes is the value the vehicle's parameter table decodes, and back.
"""

from __future__ import annotations

import struct

import pytest

from interfaces import autopilot_modes as am
from interfaces import force_arm, param_encoding
from interfaces.lockstep_wire import LK_POSE_SEQ_NAME, LK_POSE_SEQ_NAMES, LK_POSE_SEQ_WIRE, SYNC_MESSAGE_ID
from interfaces.mavlink import mavlink, mavutil
from offboard import autopilot_flavour as af
from sim_bridge.flavours import ARDUPILOT, PX4
from sim_bridge.params import ParamTable

INT_TYPES = sorted(param_encoding.INT_PARAM_FORMATS)


@pytest.mark.parametrize(("main", "sub", "name"), [(4, 3, "LOITER"), (4, 6, "LAND"), (6, 0, "OFFBOARD")])
def test_px4_custom_mode_decodes_as_pymavlink_reads_it(main, sub, name):
    cm = am.px4_custom_mode(main, sub)
    assert (am.px4_main_mode(cm), am.px4_sub_mode(cm)) == (main, sub)
    assert mavutil.interpret_px4_mode(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, cm) == name
    assert cm & 0xFFFF == 0  # px4_custom_mode.h: the low 16 bits are reserved


def test_ardupilot_mode_numbers_are_arducopters():
    acm = mavutil.mode_mapping_acm
    assert acm[am.AP_MODE_STABILIZE] == "STABILIZE" and acm[am.AP_MODE_ALT_HOLD] == "ALT_HOLD"
    assert acm[am.AP_MODE_LAND] == "LAND" and acm[am.AP_MODE_GUIDED_NOGPS] == "GUIDED_NOGPS"
    assert all(acm[n].replace("_", "") == name.replace("_", "") for n, name in am.AP_POSITION_MODES.items())


@pytest.mark.parametrize("flavour", [PX4, ARDUPILOT], ids=lambda f: f.name)
def test_vehicle_modes_read_on_the_offboard_side(flavour):
    """Each mode the simulated vehicle reports in its heartbeat is the one the offboard side decodes, and only the
    offboard mode counts as "in offboard"."""
    assert af.detect_flavour(flavour.autopilot) == flavour.name
    for mode in flavour.modes:
        name, in_offboard = af.decode_mode(flavour.name, flavour.base_mode(mode, False), mode.custom_mode)
        assert in_offboard == (mode.behaviour == "offboard")
        assert name.replace(".", "_").endswith(mode.key) or mode.key == "HOLD" and name == "LOITER"
    p1, p2, p3 = af.offboard_mode_params(flavour.name)
    assert flavour.decode_set_mode(p1, p2, p3) == (flavour.offboard_mode, mavlink.MAV_RESULT_ACCEPTED)
    p1, p2, p3 = af.land_mode_params(flavour.name)
    assert flavour.decode_set_mode(p1, p2, p3) == (flavour.land_mode, mavlink.MAV_RESULT_ACCEPTED)


def test_force_magic_numbers():
    assert force_arm.force_magic("px4", arm=True) == force_arm.force_magic("px4", arm=False) == 21196
    assert force_arm.force_magic("ardupilot", arm=True) == 2989
    assert force_arm.force_magic("ardupilot", arm=False) == 21196
    assert PX4.force_arm_magic is None and ARDUPILOT.force_arm_magic == 2989  # PX4 checks a MAVLink force-arm
    assert PX4.force_disarm_magic == ARDUPILOT.force_disarm_magic == 21196
    with pytest.raises(ValueError, match="flavour"):
        force_arm.force_magic("inav", arm=True)


def test_bytewise_int32_is_the_ints_bytes():
    """PX4 sends INT32 5 as the float whose bytes are 05 00 00 00 (7e-45); C-cast sends 5.0."""
    t = mavlink.MAV_PARAM_TYPE_INT32
    wire = param_encoding.encode_param_value(5, t, bytewise=True)
    assert struct.pack("<f", wire) == b"\x05\0\0\0" and 0 < wire < 1e-44
    assert param_encoding.encode_param_value(5, t, bytewise=False) == 5.0
    assert param_encoding.bytewise_float(5, t) == wire
    assert param_encoding.decode_param_value(struct.pack("<f", wire), t, bytewise=True) == 5


@pytest.mark.parametrize("param_type", INT_TYPES)
def test_int_param_range_is_the_types(param_type):
    lo, hi = param_encoding.int_param_range(param_type)
    fmt = param_encoding.INT_PARAM_FORMATS[param_type]
    struct.pack(fmt, lo)
    struct.pack(fmt, hi)
    for out in (lo - 1, hi + 1):
        with pytest.raises(struct.error):
            struct.pack(fmt, out)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_offboard_encoding_is_what_the_vehicle_decodes(flavour):
    """PARAM_SET from the link -> the vehicle's table, and PARAM_VALUE from the table -> the link, both flavours."""
    bytewise = param_encoding.uses_bytewise_params(flavour)
    table = ParamTable(flavour, bytewise)
    ints = [n for n in table.names if table.definition(n).is_int]
    assert ints
    for name in ints:
        d = table.definition(name)
        value = max(int(d.minimum), min(int(d.maximum), 100))  # inside the flown range, exact as a float32
        wire = param_encoding.encode_param_value(value, d.param_type, bytewise)
        assert table.decode_wire(name, wire) == value
        table.store(name, value)
        back = param_encoding.decode_param_value(struct.pack("<f", table.wire_value(name)), d.param_type, bytewise)
        assert back == value


def test_lockstep_names_fit_named_value_int():
    msg = mavlink.MAVLink_named_value_int_message(0, LK_POSE_SEQ_WIRE, 3)
    parsed = mavlink.MAVLink(None).decode(bytearray(msg.pack(mavlink.MAVLink(None))))
    assert parsed.name == "lk_pose_se" and parsed.name in LK_POSE_SEQ_NAMES and LK_POSE_SEQ_NAME in LK_POSE_SEQ_NAMES
    assert SYNC_MESSAGE_ID == mavlink.MAVLINK_MSG_ID_ATTITUDE
