"""MAVSDK-Python's own example files, literally, against the PX4 flavour through the real ``mavsdk_server``.

The files (tests/clients/mavsdk_python_examples/, upstream commit and blob in each header) run as their own
processes on pip ``mavsdk-grpc`` (``grpc_examples.py``); only the connection URL is substituted. What real PX4 does
with each, and so the vehicle:

- Indoors (no GPS, the vehicle's default) the flight examples wait forever at "Waiting for drone to have a global
  position estimate...": MAVSDK's ``is_global_position_ok`` is SYS_STATUS's GPS bit (``telemetry_impl.cpp``
  ``process_sys_status``), which PX4 sets only from a GPS in its health report
  (``src/modules/mavlink/streams/SYS_STATUS.hpp``), origin or not.
- With a GPS (``[sim] gps_location``, as the SIH SITL the examples are written for): origin and home at boot
  (``src/modules/ekf2/EKF/gps_control.cpp``, ``src/modules/commander/HomePosition.cpp``), the health wait passes,
  ``offboard_attitude.py`` arms in Hold, starts OFFBOARD on its one setpoint (``HealthAndArmingChecks/checks/
  offboardCheck.cpp``), climbs, stops (-> Hold, MAVSDK ``offboard_impl.cpp``) and lands (``action.land()`` ->
  NAV_LAND).
- ``takeoff_and_land.py``: real PX4 with a GPS takes off to MIS_TAKEOFF_ALT; the vehicle has no takeoff mode and
  refuses NAV_TAKEOFF (a deliberate departure, docs/simulated-vehicle/clients.md), so the example dies at its
  ``action.takeoff()`` with MAVSDK's ActionError. Pinned here so that a takeoff mode would show.
- ``all_params.py`` lists the parameter table, ``firmware_version.py`` the AUTOPILOT_VERSION (PX4 v1.16.0 release:
  ``src/lib/version/version.c``), ``telemetry.py`` battery, in-air and global position (with a GPS).
"""

from __future__ import annotations

import logging
import re

import pytest

from tests.clients.grpc_example_runner import MARKER, UPSTREAM_URL, git_blob_id, header_blob_id, upstream_text
from tests.clients.grpc_examples import EXAMPLES_DIR, ExampleProcess, VehicleProcess, mavsdk_server_missing
from tests.clients.vehicle_observer import Altitudes
from tests.conftest import free_udp_port
from tests.sim_bridge.helpers import start_vehicle, vehicle_config

_MISSING = mavsdk_server_missing()
_SKIP = pytest.mark.skipif(_MISSING is not None, reason=f"literal MAVSDK-Python examples: {_MISSING}")


def needs_server(test):
    """``mavsdk_server`` marker (select or deselect with ``-m``), skipped with the reason when the server is missing."""
    return pytest.mark.mavsdk_server(_SKIP(test))


GPS = {"sim": {"gps_location": (47.397742, 8.545594, 488.0)}}  # the SIH SITL's default location


class Run:
    """A vehicle (in-process, real UDP) and one example against it."""

    def __init__(self, example: str, autopilot: str = "px4", **sections) -> None:
        cfg, port = vehicle_config(autopilot, lockstep=False, **sections)
        self.vehicle = start_vehicle(cfg)
        self.obs = Altitudes(self.vehicle)
        self.example = ExampleProcess(example, f"udpin://127.0.0.1:{port}")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.example.close()
        self.obs.close()
        self.vehicle.stop()
        self.vehicle.close()

    def printed(self) -> list[str]:
        return self.example.example_lines()


def _transitions(caplog) -> list[str]:
    """The vehicle's log of its mode changes ("mode HOLD -> OFFBOARD", ``sim_bridge.autopilot``)."""
    return [r.getMessage() for r in caplog.records if r.getMessage().startswith("mode ")]


def test_vendored_examples_are_the_upstream_text():
    files = sorted(EXAMPLES_DIR.glob("*.py"))
    assert len(files) >= 5
    for path in files:
        body = upstream_text(str(path))
        assert git_blob_id(body) == header_blob_id(str(path)), path.name
        assert body.count(UPSTREAM_URL) == 1, path.name
        assert path.read_text().count(MARKER) == 1


@needs_server
def test_offboard_attitude_flies_on_pvtol_vehicle_px4_with_a_gps(tmp_path):
    """Against ``pvtol vehicle`` itself (a process, ``[sim] gps_location`` in its TOML); its log and JSON say what it
    did."""
    config = tmp_path / "gps.toml"
    lat, lon, alt = GPS["sim"]["gps_location"]
    config.write_text(f"[sim]\ngps_location = [{lat}, {lon}, {alt}]\n")
    port = free_udp_port()
    vehicle = VehicleProcess(port, config)
    example = None
    try:
        example = ExampleProcess("offboard_attitude", f"udpin://127.0.0.1:{port}")
        rc = example.wait(90.0)
        stats, log = vehicle.stop()
    finally:
        if example is not None:
            example.close()
        vehicle.close()
    printed = example.example_lines()
    assert rc == 0, example.printed()
    assert printed == [
        "Waiting for drone to connect...", "-- Connected to drone!",
        "Waiting for drone to have a global position estimate...", "-- Global position estimate OK",
        "-- Arming", "-- Setting initial setpoint", "-- Starting offboard", "-- Go up at 70% thrust",
        "-- Roll 30 at 60% thrust", "-- Roll -30 at 60% thrust", "-- Hover at 60% thrust", "-- Stopping offboard",
    ]
    said = [line.split("sim_bridge.vehicle: ", 1)[-1] for line in log]
    assert [t for t in said if t.startswith("mode ")] == [
        "mode HOLD -> OFFBOARD", "mode OFFBOARD -> HOLD", "mode HOLD -> LAND"]
    assert "STATUSTEXT: Armed by external command" in said
    assert "STATUSTEXT: Takeoff detected" in said  # 70 % then 60 % thrust against a 0.49 hover: it climbed
    assert stats["mode"] == "LAND" and stats["armed"]  # the example ends with action.land(); the vehicle descends
    counters = stats["autopilot_counters"]
    assert counters["setpoints_accepted"] > 100  # MAVSDK's 20 Hz stream for ~8 s
    assert counters["roll_yaw_ignored"] > 0  # the example rolls +-30 deg; the PVTOL flies pitch only
    assert counters["mode_rejected"] == counters["arm_denied"] == 0


@needs_server
@pytest.mark.parametrize(
    ("autopilot", "sections"), [("px4", {}), ("ardupilot", GPS)], ids=["px4-indoors", "ardupilot-gps"]
)
def test_offboard_attitude_waits_for_a_global_position(autopilot, sections):
    """PX4 indoors: no GPS bit in SYS_STATUS. ArduCopter, even with a GPS: it sends SYS_STATUS only when asked
    (``GCS_Common.cpp`` ``initialise_message_intervals_from_streamrates``, MAV1_EXT_STAT 0) and the example never
    asks, so MAVSDK's health never comes (as MAVSDK's maintainers say of ArduPilot: mavlink/MAVSDK-Proto#373,
    mavlink/MAVSDK#2572)."""
    with Run("offboard_attitude", autopilot, **sections) as run:
        assert run.example.wait_for("Waiting for drone to have a global position estimate...", 30.0), run.printed()
        assert not run.example.wait_for("-- Global position estimate OK", 4.0)
        assert not run.vehicle.stats()["armed"]
        assert run.example.interrupt() != 0  # Ctrl-C ends it
    assert len(run.obs.modes) == 1


@needs_server
@pytest.mark.parametrize("example", ["offboard_velocity_body", "offboard_position_ned"])
def test_velocity_and_position_offboard_examples_are_refused(example, caplog):
    """Real PX4 with a GPS flies them; the vehicle takes attitude and rate setpoints only (a deliberate departure,
    docs/simulated-vehicle/clients.md), so SET_POSITION_TARGET_LOCAL_NED makes no setpoint stream and
    ``offboard.start()`` gets COMMAND_DENIED "Offboard not possible: no setpoint stream";
    the example takes its failure path."""
    caplog.set_level(logging.INFO, logger="sim_bridge.vehicle")
    with Run(example, **GPS) as run:
        rc = run.example.wait(60.0)
        armed = run.vehicle.stats()["armed"]
    out = run.printed()
    assert rc == 0, out
    assert out[-3] == "-- Starting offboard", out
    # the example's backslash-continued f-string keeps the next line's indentation
    assert re.fullmatch(r"Starting offboard mode failed\s+with error code:\s+COMMAND_DENIED", out[-2]), out
    assert out[-1] == "-- Disarming"
    assert not armed and _transitions(caplog) == []
    assert "STATUSTEXT: Offboard not possible: no setpoint stream" in caplog.messages


@needs_server
def test_takeoff_and_land_dies_at_the_refused_takeoff(caplog):
    caplog.set_level(logging.INFO, logger="sim_bridge.vehicle")
    with Run("takeoff_and_land", **GPS) as run:
        rc = run.example.wait(60.0)
        armed = run.vehicle.stats()["armed"]
    out = run.printed()
    assert rc == 1
    assert "-- Arming" in out and "-- Taking off" in out and "-- Landing" not in out, out
    assert any("ActionError: COMMAND_DENIED" in line and "origin: takeoff()" in line for line in out), out
    assert armed and _transitions(caplog) == [] and max(run.obs.z) < 0.05


@needs_server
def test_all_params_lists_the_parameter_table():
    with Run("all_params") as run:
        rc = run.example.wait(60.0)
        table = {name: run.vehicle.params.get(name) for name in run.vehicle.params.names}
    assert rc == 0, run.example.printed()
    printed = dict(line.split(": ", 1) for line in run.printed() if ": " in line)
    assert set(printed) == set(table)
    for name, value in table.items():
        assert float(printed[name]) == pytest.approx(value, rel=1e-6), name


@needs_server
def test_firmware_version_is_px4_v1_16_release():
    with Run("firmware_version") as run:
        rc = run.example.wait(60.0)
    assert rc == 0
    version = next(line for line in run.printed() if line.startswith("Version: "))
    fields = ("flight_sw_major: 1,", "flight_sw_minor: 16,", "flight_sw_patch: 0,", "flight_sw_version_type: RELEASE")
    for field in fields:
        assert field in version, version


@needs_server
def test_telemetry_prints_battery_in_air_and_the_global_position():
    with Run("telemetry", **GPS) as run:
        assert run.example.wait_for("latitude_deg: 47.39", 30.0), run.printed()
        assert run.example.wait_for("Battery: ", 10.0) and run.example.wait_for("In air: False", 10.0)
        run.example.interrupt()
    position = next(line for line in run.printed() if line.startswith("Position: "))
    assert "absolute_altitude_m: 488.0" in position and "relative_altitude_m: 0.0" in position, position


@needs_server
@pytest.mark.parametrize(("example", "lines"), [
    ("telemetry_flight_mode", ["FlightMode: HOLD"]),  # MAVSDK's name for PX4's AUTO.LOITER (the boot mode)
    ("telemetry_is_armed_is_in_air", ["Is_armed: False", "Is_in_air: False"]),
])
def test_telemetry_examples_print_the_boot_state(example, lines):
    with Run(example) as run:
        for line in lines:
            assert run.example.wait_for(line, 30.0), run.printed()
        run.example.interrupt()
