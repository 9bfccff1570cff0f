"""The link's parameters: the MAVLink PARAM protocol (PARAM_REQUEST_READ / PARAM_SET / PARAM_VALUE) by name.

The reader files each PARAM_VALUE of the target in a mailbox keyed by name (``on_param_value``), bounded to
``PARAM_MAILBOX_MAX`` names (the least recently heard goes first: a full PX4 or ArduPilot list fits, junk cannot grow
it). ``read_param_value`` / ``set_param`` send, wait for a PARAM_VALUE newer than their first send and re-send on
timeout. Values are decoded per autopilot (``offboard.autopilot_flavour``: integer types bytewise for PX4, C-cast
for ArduPilot). On top: the hover thrust and ArduPilot's GUID_OPTIONS check that ``offboard.vehicle_prep`` runs.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable

from interfaces.mavlink import mavlink
from offboard import autopilot_flavour as af
from offboard.link_telemetry import Telemetry
from offboard.link_types import (
    GuidedOptionsCheck,
    MutableCounters,
    ParamError,
    ParamValue,
    RawParam,
    VehicleConfigError,
)

PARAM_MAILBOX_MAX = 4096
"""Distinct parameter names kept (a full PX4/ArduPilot list fits; junk cannot grow it)."""
PARAM_NAME_MAX = 16  # PARAM_VALUE.param_id is char[16]


def payload_head(msg, n: int = 4) -> bytes:
    """First ``n`` payload bytes of a received frame (zero-extended: MAVLink 2 trims trailing zeros)."""
    buf = msg.get_msgbuf()
    header = 10 if buf[0] == mavlink.PROTOCOL_MARKER_V2 else 6
    return bytes(buf[header : header + n]).ljust(n, b"\0")


class Params:
    """``link.params``. ``send`` is the link's ``send_message``; ``require_flavour`` raises ``LinkError`` while
    the autopilot is unknown; ``target``: (system, component)."""

    def __init__(self, send: Callable[[object], int], telemetry: Telemetry, counters: MutableCounters,
                 require_flavour: Callable[[], str], *, target: tuple[int, int]) -> None:
        self._send = send
        self._telemetry = telemetry
        self._c = counters
        self._require_flavour = require_flavour
        self._target_system, self._target_component = target
        self._lock = threading.Lock()
        self.mailbox: dict[str, tuple[int, RawParam]] = {}
        """The newest PARAM_VALUE of each name: (generation, RawParam), least recently heard first."""
        telemetry.route(mavlink.MAVLINK_MSG_ID_PARAM_VALUE, self.on_param_value)

    def on_param_value(self, msg, t_rx: float, gen: int) -> None:
        """Reader thread, under the telemetry lock."""
        name = msg.param_id
        params = self.mailbox
        params.pop(name, None)  # re-insert: the dict's order is "least recently heard" first
        params[name] = (
            gen,
            RawParam(name, payload_head(msg), int(msg.param_type), int(msg.param_index), int(msg.param_count)),
        )
        if len(params) > PARAM_MAILBOX_MAX:
            del params[next(iter(params))]

    def read_param_value(self, name: str, *, timeout_s: float = 1.0, retries: int = 3) -> ParamValue:
        """PARAM_REQUEST_READ by name; the decoded PARAM_VALUE (integer types bytewise for PX4, C-cast for
        ArduPilot). Raises ``ParamError`` after ``1 + retries`` unanswered requests."""
        flavour = self._require_flavour()
        if not name or len(name) > PARAM_NAME_MAX:
            raise ValueError(f"parameter name must be 1..16 characters, got {name!r}")
        with self._lock:
            seen = self._telemetry.generation()
            for _ in range(retries + 1):
                self._send(mavlink.MAVLink_param_request_read_message(
                    self._target_system, self._target_component, name.encode("ascii"), -1))
                self._c.param_requests += 1
                raw = self._wait(name, seen, time.monotonic() + timeout_s)
                if raw is not None:
                    return _decode(raw, flavour)
        raise ParamError(f"parameter {name!r}: no PARAM_VALUE after {retries + 1} request(s) of {timeout_s} s")

    def read_param(self, name: str, *, timeout_s: float = 1.0, retries: int = 3) -> float:
        """The value of parameter ``name`` as a float (see ``read_param_value`` for type and decoding)."""
        return float(self.read_param_value(name, timeout_s=timeout_s, retries=retries).value)

    def set_param(self, name: str, value: float | int, param_type: int | None = None, *, timeout_s: float = 1.0,
                  retries: int = 3) -> ParamValue:
        """PARAM_SET and wait for the PARAM_VALUE echo; the value the vehicle now holds.

        ``param_type`` (MAV_PARAM_TYPE) defaults to the parameter's current type (read first). Raises
        ``ParamError`` if no echo arrives or the vehicle holds a different value.
        """
        flavour = self._require_flavour()
        if param_type is None:
            param_type = self.read_param_value(name, timeout_s=timeout_s, retries=retries).param_type
        bytewise = af.uses_bytewise_params(flavour)
        try:
            wire = af.encode_param_value(value, param_type, bytewise)
        except ValueError as exc:
            raise ParamError(f"parameter {name!r}: {exc}") from None
        if af.is_integer_param_type(param_type):
            expected: float | int = int(value)
        else:
            expected = struct.unpack("<f", struct.pack("<f", float(value)))[0]
        with self._lock:
            seen = self._telemetry.generation()
            for _ in range(retries + 1):
                self._send(mavlink.MAVLink_param_set_message(
                    self._target_system, self._target_component, name.encode("ascii"), wire, param_type))
                raw = self._wait(name, seen, time.monotonic() + timeout_s)
                if raw is None:
                    continue
                got = _decode(raw, flavour)
                if got.value != expected:
                    raise ParamError(f"parameter {name!r}: set to {value!r} but the vehicle holds {got.value!r}")
                return got
        raise ParamError(f"parameter {name!r}: no PARAM_VALUE echo after {retries + 1} PARAM_SET(s)")

    def _wait(self, name: str, seen: int, deadline: float) -> RawParam | None:
        entry = self._telemetry.wait_newer(self.mailbox, name, seen, deadline)
        return None if entry is None else entry[1]

    def read_hover_thrust(self, *, timeout_s: float = 1.0, retries: int = 3) -> float:
        """Hover thrust in (0, 1): PX4 ``MPC_THR_HOVER`` / ArduPilot ``MOT_THST_HOVER``; ``VehicleConfigError`` if
        the vehicle reports a value outside (0, 1)."""
        name = af.HOVER_THRUST_PARAM[self._require_flavour()]
        value = self.read_param(name, timeout_s=timeout_s, retries=retries)
        if not (math.isfinite(value) and 0.0 < value < 1.0):
            raise VehicleConfigError(f"{name} = {value!r} is not a usable hover thrust (expected in (0, 1))")
        return value

    def check_guided_options(self, *, timeout_s: float = 1.0, retries: int = 3) -> GuidedOptionsCheck:
        """ArduPilot: is ``GUID_OPTIONS`` bit 3 (SetAttitudeTarget_ThrustAsThrust, 8) set? Without it ArduPilot reads
        our thrust as a climb rate. PX4: always ok (not applicable). Never raises for the answer itself."""
        flavour = self._require_flavour()
        if flavour != af.ARDUPILOT:
            return GuidedOptionsCheck(True, None, "GUID_OPTIONS not applicable to PX4")
        try:
            value = int(self.read_param(af.AP_GUID_OPTIONS, timeout_s=timeout_s, retries=retries))
        except ParamError as exc:
            return GuidedOptionsCheck(False, None, f"could not read GUID_OPTIONS: {exc}")
        if value & af.AP_GUID_OPTIONS_THRUST_AS_THRUST:
            return GuidedOptionsCheck(True, value, f"GUID_OPTIONS = {value}: bit 3 (thrust as thrust) set")
        return GuidedOptionsCheck(
            False,
            value,
            f"GUID_OPTIONS = {value}: bit 3 (SetAttitudeTarget_ThrustAsThrust) is clear, so ArduPilot would read "
            f"SET_ATTITUDE_TARGET thrust as a climb rate; set GUID_OPTIONS = "
            f"{value | af.AP_GUID_OPTIONS_THRUST_AS_THRUST}",
        )

    def require_thrust_as_thrust(self, **kw) -> None:
        """``check_guided_options`` that raises ``VehicleConfigError`` with its message when not ok."""
        check = self.check_guided_options(**kw)
        if not check.ok:
            raise VehicleConfigError(check.message)


def _decode(raw: RawParam, flavour: str) -> ParamValue:
    try:
        value = af.decode_param_value(raw.raw, raw.param_type, af.uses_bytewise_params(flavour))
    except ValueError as exc:
        raise ParamError(f"parameter {raw.name!r}: {exc}") from None
    return ParamValue(raw.name, value, raw.param_type, raw.index, raw.count)
