"""The parameter protocol (PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET) with each autopilot's replies.

One of the handler sets of ``sim_bridge.vehicle_main.VehicleServer``. What each real autopilot does:

- PARAM_REQUEST_LIST: every parameter as PARAM_VALUE with its index and the count (both).
- PARAM_REQUEST_READ of an unknown parameter: nothing from either (PX4 ``src/modules/mavlink/
  mavlink_parameters.cpp`` ``MavlinkParametersManager::handle_message``; ArduPilot ``libraries/GCS_MAVLink/
  GCS_Param.cpp`` ``handle_param_request_read``).
- PARAM_SET of an unknown name: no PARAM_VALUE and no STATUSTEXT from either. PX4 prints "unknown param: <name>" on
  its own console only (``PX4_ERR``) and sends a PARAM_ERROR (a development-dialect message this vehicle does not
  emulate); the real PX4 SIH SITL sent no STATUSTEXT (``tests/sim_bridge/data/transcript-px4.json``, step "param set
  PVTOL_NO_SUCH"). ArduPilot (``GCS_Param.cpp`` ``handle_param_set``) ignores it. PX4 also refuses a PARAM_SET
  whose ``param_type`` is not the parameter's (INT32 vs REAL32), again on its console only ("param types mismatch
  param: <name>"), with no PARAM_VALUE. ArduPilot takes the value as its own type whatever the field says.
- PARAM_SET of a known name: stored whatever its range (``ParamTable.store``) and echoed in a PARAM_VALUE; this
  vehicle flies it clamped into its range and logs that it did. A value that cannot be decoded (NaN, inf) is
  refused with a STATUSTEXT and the unchanged value (a deliberate departure: the emulation has no use for a NaN).
"""

from __future__ import annotations

import logging
import math

from interfaces.mavlink import mavlink

__all__ = ["ParamProtocol"]

log = logging.getLogger("sim_bridge.vehicle")
M = mavlink
_PX4_TYPES = {M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32}


def param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


class ParamProtocol:
    def __init__(self, vehicle) -> None:
        self._v = vehicle
        self._enc = vehicle.endpoint.encoder
        self.px4 = vehicle.flavour.name == "px4"
        self.handlers = {
            M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self.on_request_list,
            M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self.on_request_read,
            M.MAVLINK_MSG_ID_PARAM_SET: self.on_set,
        }

    def _text(self, severity: int, text: str) -> None:
        self._v.autopilot.events.append((severity, text))

    def value_message(self, name: str):
        p = self._v.params
        d = p.definition(name)
        return self._enc.param_value_encode(name.encode("ascii"), p.wire_value(name), d.param_type, len(p),
                                            p.index(name))

    def on_request_list(self, m) -> None:
        if not self._v.for_us(m):
            return
        send = self._v.endpoint.send
        for name in self._v.params.names:
            send(self.value_message(name))

    def on_request_read(self, m) -> None:
        if not self._v.for_us(m):
            return
        params = self._v.params
        if m.param_index >= 0:
            name = params.name_at(m.param_index)
        else:
            name = param_id(m.param_id)
            name = name if name in params else None
        if name is None:
            log.info("PARAM_REQUEST_READ for unknown parameter %r (index %d)", param_id(m.param_id), m.param_index)
        else:
            self._v.endpoint.send(self.value_message(name))
        self._v.flush_events_now()

    def on_set(self, m) -> None:
        v = self._v
        if not v.for_us(m):
            return
        params = v.params
        name = param_id(m.param_id)
        if name not in params:
            log.info("PARAM_SET for unknown parameter %r ignored", name)
            return
        d = params.definition(name)
        if self.px4 and m.param_type in _PX4_TYPES and m.param_type != d.param_type:
            log.info("PARAM_SET of %r with the wrong type refused (param types mismatch)", name)
            return
        value = params.decode_wire(name, m.param_value)
        if value is None or not math.isfinite(value):
            self._text(M.MAV_SEVERITY_WARNING, f"PARAM_SET {name} refused: cannot decode the value")
            log.warning("PARAM_SET %s = %r refused: cannot decode the value", name, m.param_value)
        else:
            in_range = params.store(name, value)
            v.counters["params_set"] += 1
            if in_range:
                log.info("parameter %s = %r", name, params.stored(name))
            else:
                log.warning("parameter %s = %r stored; outside [%g, %g], the emulation flies %r", name,
                            params.stored(name), d.minimum, d.maximum, params.get(name))
        v.endpoint.send(self.value_message(name))
        v.flush_events_now()
