"""``pvtol bench vehicle`` runs end to end (tiny sizes) and prints its table."""

from __future__ import annotations

import argparse

from tools.bench import vehicle as bench


def test_bench_vehicle_smoke():
    args = argparse.Namespace(
        steps=2000,
        batch=100,
        messages=800,
        lockstep_runs=1,
        lockstep_sim_s=1.0,
        client_rate=250.0,
        autopilot="px4",
        pingpong=300,
    )
    r = bench.run(args)
    # It ran and measured; how fast is the benchmark's report, not a pass/fail here (a loaded machine is slow).
    assert r["physics"]["vehicle_step"]["per_s"] > 0
    assert r["physics"]["airframe_step"]["median_us"] > 0 and r["physics"]["plant_step_reference"]["median_us"] > 0
    assert r["telemetry"]["messages_per_s"] > 0
    lk = r["lockstep"]
    assert lk["mavlink_only"]["median_x_realtime"] > 0 and lk["with_mocap_wait"]["median_x_realtime"] > 0
    assert lk["baseline_pingpong"]["round_trip_us"] > 0
    table = bench.format_table(r)
    assert "lockstep, trivial client at 250 Hz" in table and "Plant.step (reference)" in table
