"""Flight state machine: the happy path, every abort / failsafe / refusal / timeout path, and invariants."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.flight_state import FlightInputs, FlightState, FlightStateMachine, FsmConfig, transition

S = FlightState
READY = FlightInputs(heartbeat_ok=True, mocap_fresh=True, attitude_fresh=True)
FLYING = dataclasses.replace(READY, armed=True, in_offboard=True, streamed_for_s=5.0)


def _in(**kw) -> FlightInputs:
    return dataclasses.replace(FLYING, **kw)


def test_happy_path_sequence_with_reasons():
    fsm = FlightStateMachine(t=0.0)
    steps = [
        (FlightInputs(), None),
        (dataclasses.replace(READY, attitude_fresh=False), None),
        (READY, S.STREAM_IDLE),
        (dataclasses.replace(READY, streamed_for_s=0.5), None),
        (dataclasses.replace(READY, streamed_for_s=1.0), S.ARMING),
        (dataclasses.replace(READY, streamed_for_s=1.1), None),
        (dataclasses.replace(READY, armed=True), S.ENTER_OFFBOARD),
        (_in(in_offboard=False), None),
        (_in(), S.TAKEOFF),
        (_in(), None),
        (_in(takeoff_done=True), S.MISSION),
        (_in(), None),
        (_in(mission_done=True), S.LAND),
        (_in(), None),
        (_in(touchdown=True), S.SPOOL_DOWN),
        (_in(touchdown=True), None),  # the thrust ramp (spool_down_s = 1 s) before anything else
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), None),
        (_in(touchdown=True, landed=True), S.DISARM),
        (_in(landed=True, armed=False, in_offboard=False), S.DONE),
    ]
    seen = []
    for k, (inputs, expected) in enumerate(steps):
        tr = fsm.step(inputs, t=0.1 * k)
        if expected is None:
            assert tr is None, (k, tr)
        else:
            assert tr is not None and tr.new is expected and tr.reason, k
            seen.append(tr.as_event())
    assert fsm.state is S.DONE and fsm.state.terminal
    assert [e["to"] for e in seen] == ["stream_idle", "arming", "enter_offboard", "takeoff", "mission", "land",
                                      "spool_down", "disarm", "done"]
    assert seen[0]["type"] == "state" and seen[0]["from"] == "wait_inputs"


@pytest.mark.parametrize(
    ("state", "inputs", "expected", "reason_part"),
    [
        # waiting / pre-flight
        (S.WAIT_INPUTS, FlightInputs(abort_requested=True), S.ABORTED, "abort"),
        (S.STREAM_IDLE, dataclasses.replace(READY, abort_requested=True), S.ABORTED, "abort"),
        (S.STREAM_IDLE, dataclasses.replace(READY, mocap_fresh=False), S.WAIT_INPUTS, "mocap"),
        (S.ARMING, dataclasses.replace(READY, arm_rejected=True), S.ABORTED, "arming rejected"),
        (S.ARMING, dataclasses.replace(READY, armed=True, abort_requested=True), S.DISARM, "abort"),
        (S.ARMING, dataclasses.replace(READY, armed=True, heartbeat_ok=False), S.DISARM, "heartbeat"),
        (S.ENTER_OFFBOARD, _in(in_offboard=False, offboard_rejected=True), S.DISARM, "rejected"),
        (S.ENTER_OFFBOARD, _in(in_offboard=False, armed=False), S.ABORTED, "disarmed"),
        (S.ENTER_OFFBOARD, _in(in_offboard=False, abort_requested=True), S.DISARM, "abort"),
        (S.ENTER_OFFBOARD, _in(in_offboard=False, attitude_fresh=False), S.DISARM, "attitude"),
        # flying: abort
        (S.TAKEOFF, _in(abort_requested=True), S.LAND, "abort"),
        (S.MISSION, _in(abort_requested=True), S.LAND, "abort"),
        (S.LAND, _in(abort_requested=True), S.FAILSAFE_LAND, "second abort"),
        # flying: failsafes
        (S.TAKEOFF, _in(failsafes=("mocap_stale",)), S.FAILSAFE_LAND, "mocap_stale"),
        (S.MISSION, _in(failsafes=("geofence", "tilt")), S.FAILSAFE_LAND, "geofence, tilt"),
        (S.LAND, _in(failsafes=("attitude_stale",)), S.FAILSAFE_LAND, "attitude_stale"),
        (S.MISSION, _in(failsafes=("thrust_saturated",), abort_requested=True), S.FAILSAFE_LAND, "thrust"),
        # flying: pilot override wins over everything
        (S.TAKEOFF, _in(in_offboard=False), S.PILOT_OVERRIDE, "pilot"),
        (S.MISSION, _in(in_offboard=False, failsafes=("mocap_stale",)), S.PILOT_OVERRIDE, "pilot"),
        (S.LAND, _in(in_offboard=False), S.PILOT_OVERRIDE, "pilot"),
        (S.MISSION, _in(armed=False), S.PILOT_OVERRIDE, "disarmed"),
        (S.TAKEOFF, _in(armed=False, in_offboard=False, landed=True), S.DONE, "auto-disarm"),
        # after
        (S.FAILSAFE_LAND, _in(in_offboard=False), S.FAILSAFE_LAND, ""),
        (S.FAILSAFE_LAND, _in(in_offboard=False, landed=True), S.DISARM, "landed"),
        (S.FAILSAFE_LAND, _in(in_offboard=False, armed=False), S.DONE, "disarmed"),
        (S.PILOT_OVERRIDE, _in(in_offboard=True), S.PILOT_OVERRIDE, ""),  # never take control back
        (S.PILOT_OVERRIDE, _in(armed=False), S.DONE, "pilot"),
        (S.DISARM, _in(armed=False), S.DONE, "disarmed"),
        (S.DONE, _in(abort_requested=True), S.DONE, ""),
        # stop (SIGINT/SIGTERM): the program ends within seconds in every state
        (S.WAIT_INPUTS, FlightInputs(stop_requested=True), S.ABORTED, "stop requested"),
        (S.STREAM_IDLE, dataclasses.replace(READY, stop_requested=True), S.ABORTED, "stop requested"),
        (S.ARMING, dataclasses.replace(READY, armed=True, stop_requested=True), S.STOPPING, "stop requested"),
        (S.TAKEOFF, _in(stop_requested=True), S.STOPPING, "stop requested during takeoff"),
        (S.MISSION, _in(stop_requested=True), S.STOPPING, "stop requested during mission"),
        (S.LAND, _in(stop_requested=True), S.STOPPING, "stop requested during land"),
        (S.SPOOL_DOWN, _in(stop_requested=True), S.STOPPING, "stop"),
        (S.DISARM, _in(stop_requested=True), S.STOPPING, "stop"),
        (S.FAILSAFE_LAND, _in(stop_requested=True), S.DONE, "autopilot's LAND keeps control"),
        (S.PILOT_OVERRIDE, _in(stop_requested=True, in_offboard=False), S.DONE, "pilot keeps control"),
        (S.STOPPING, _in(stop_requested=True), S.DONE, "second stop"),
        (S.STOPPING, _in(stop_done=True), S.DONE, "answered"),
        (S.STOPPING, _in(armed=False), S.DONE, "disarmed"),
        (S.STOPPING, _in(), S.STOPPING, ""),
        (S.MISSION, _in(failsafes=("mocap_stale",), stop_requested=True), S.STOPPING, "stop"),
        # landing end
        (S.LAND, _in(touchdown=True), S.SPOOL_DOWN, "touched down"),
        (S.LAND, _in(landed=True), S.SPOOL_DOWN, "landed"),
        (S.SPOOL_DOWN, _in(armed=False, landed=True), S.DONE, "disarmed itself"),
        (S.SPOOL_DOWN, _in(in_offboard=False), S.PILOT_OVERRIDE, "pilot"),
        (S.SPOOL_DOWN, _in(vehicle_rebooted=True), S.DONE, "rebooted"),
        (S.SPOOL_DOWN, _in(failsafes=("mocap_stale",)), S.SPOOL_DOWN, ""),  # on the ground: finish the spool-down
        (S.ABORTED, READY, S.ABORTED, ""),
    ],
)
def test_paths(state, inputs, expected, reason_part):
    new, reason = transition(state, inputs, t=1.0)
    assert new is expected
    assert reason_part in reason
    assert bool(reason) == (new is not state)


@pytest.mark.parametrize(
    ("state", "inputs", "timeout_field", "expected"),
    [
        (S.WAIT_INPUTS, FlightInputs(), "wait_inputs_timeout_s", S.ABORTED),
        (S.ARMING, READY, "arm_timeout_s", S.ABORTED),
        (S.ENTER_OFFBOARD, _in(in_offboard=False), "offboard_timeout_s", S.DISARM),
        (S.TAKEOFF, _in(), "takeoff_timeout_s", S.LAND),
        (S.LAND, _in(), "land_timeout_s", S.FAILSAFE_LAND),
        (S.DISARM, _in(), "disarm_timeout_s", S.DONE),
        (S.FAILSAFE_LAND, _in(), "failsafe_land_timeout_s", S.DONE),
    ],
)
def test_timeouts(state, inputs, timeout_field, expected):
    cfg = FsmConfig()
    limit = getattr(cfg, timeout_field)
    assert transition(state, inputs, 10.0 + limit - 0.01, entered_t=10.0, config=cfg)[0] is state
    new, reason = transition(state, inputs, 10.0 + limit, entered_t=10.0, config=cfg)
    assert new is expected and str(limit) in reason
    # no entered_t or a disabled timeout: no timeout
    assert transition(state, inputs, 1e9)[0] is state
    off = dataclasses.replace(cfg, **{timeout_field: None})
    assert transition(state, inputs, 1e9, entered_t=0.0, config=off)[0] is state


def test_spool_down_waits_for_the_ramp_then_for_the_autopilot_landed_report_or_its_wait():
    cfg = FsmConfig(spool_down_s=1.0, landed_wait_s=3.0)
    landed = _in(landed=True)
    assert transition(S.SPOOL_DOWN, landed, 10.99, entered_t=10.0, config=cfg)[0] is S.SPOOL_DOWN  # ramp first
    assert transition(S.SPOOL_DOWN, landed, 11.0, entered_t=10.0, config=cfg)[0] is S.DISARM
    assert transition(S.SPOOL_DOWN, _in(), 13.99, entered_t=10.0, config=cfg)[0] is S.SPOOL_DOWN
    new, reason = transition(S.SPOOL_DOWN, _in(), 14.0, entered_t=10.0, config=cfg)
    assert new is S.DISARM and "does not report landed" in reason


def test_stopping_ends_after_its_timeout_even_without_an_answer():
    cfg = FsmConfig(stop_timeout_s=3.0)
    assert transition(S.STOPPING, _in(), 12.99, entered_t=10.0, config=cfg)[0] is S.STOPPING
    new, reason = transition(S.STOPPING, _in(), 13.0, entered_t=10.0, config=cfg)
    assert new is S.DONE and "3.0 s" in reason


def test_machine_tracks_entry_time_for_timeouts():
    fsm = FlightStateMachine(t=0.0, config=FsmConfig(arm_timeout_s=2.0), state=S.STREAM_IDLE)
    assert fsm.step(dataclasses.replace(READY, streamed_for_s=1.0), t=5.0).new is S.ARMING
    assert fsm.time_in_state(6.0) == 1.0
    assert fsm.step(READY, t=6.9) is None  # 1.9 s in ARMING, not 6.9 s
    assert fsm.step(READY, t=7.0).new is S.ABORTED


def test_state_properties():
    assert {s for s in S if s.runs_law} == {S.TAKEOFF, S.MISSION, S.LAND}
    assert not S.PILOT_OVERRIDE.sends_setpoints and not S.WAIT_INPUTS.sends_setpoints
    assert not S.DONE.sends_setpoints
    assert S.STREAM_IDLE.sends_setpoints and S.DISARM.sends_setpoints and S.FAILSAFE_LAND.sends_setpoints
    assert S.SPOOL_DOWN.sends_setpoints and S.STOPPING.sends_setpoints and not S.SPOOL_DOWN.runs_law
    assert {s for s in S if s.terminal} == {S.DONE, S.ABORTED}


def test_config_validation():
    with pytest.raises(ValueError, match="min_idle_stream_s must be >= 1.0"):
        FsmConfig(min_idle_stream_s=0.5)
    with pytest.raises(ValueError, match="arm_timeout_s"):
        FsmConfig(arm_timeout_s=-1.0)


_inputs = st.builds(
    FlightInputs,
    heartbeat_ok=st.booleans(), mocap_fresh=st.booleans(), attitude_fresh=st.booleans(),
    streamed_for_s=st.floats(0, 5), armed=st.booleans(), in_offboard=st.booleans(), landed=st.booleans(),
    takeoff_done=st.booleans(), mission_done=st.booleans(), abort_requested=st.booleans(),
    stop_requested=st.booleans(), stop_done=st.booleans(), touchdown=st.booleans(),
    failsafes=st.sampled_from([(), ("mocap_stale",)]), arm_rejected=st.booleans(), offboard_rejected=st.booleans(),
)


@settings(max_examples=400, deadline=None)
@given(state=st.sampled_from(list(S)), inputs=_inputs, dt=st.floats(0, 100))
def test_invariants(state, inputs, dt):
    new, reason = transition(state, inputs, 100.0 + dt, entered_t=100.0)
    assert bool(reason) == (new is not state)
    if new.runs_law and new is not state:
        assert inputs.armed and inputs.in_offboard  # the law only starts in offboard, armed
    if inputs.stop_requested and not state.terminal:
        # a stop never leaves the program in a state that waits for more than stop_timeout_s
        assert new in (S.DONE, S.ABORTED, S.STOPPING)
        assert new is not S.STOPPING or state is not S.STOPPING
        return
    if state.runs_law and not inputs.in_offboard:
        # Out of offboard we stop commanding: the pilot has it, or the autopilot disarmed itself on the ground.
        assert new is (S.DONE if (inputs.landed and not inputs.armed) else S.PILOT_OVERRIDE)
    if state.runs_law and inputs.in_offboard and inputs.armed and inputs.failsafes:
        assert new is S.FAILSAFE_LAND
    if state.terminal:
        assert new is state
