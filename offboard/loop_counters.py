"""The counters of a finished flight (``FlightResult.counters``), gathered from the loop and what it drove."""

from __future__ import annotations


def loop_counters(stats, mocap, ticker, log, vision, vehicle_reboots: int) -> dict:
    """``stats``: ``LoopStats``; ``ticker``: an ``offboard.protocols.Ticker``; ``log``: the flight log writer or
    ``None``; ``vision``: the mocap forwarder or ``None``."""
    c = {"mocap_rejects": dict(mocap.rejects), "thrust_clamps": stats.thrust_clamps,
         "nonfinite_commands": stats.nonfinite_commands, "law_errors": stats.law_errors,
         "send_errors": stats.send_errors}
    c["vehicle_reboots"] = vehicle_reboots
    c.update(ticker.counters())  # lockstep: lockstep_*; pose trigger: trigger_*_ticks (``offboard.protocols``)
    if log is not None:
        c["log_dropped"] = log.dropped
        if log.error is not None:  # the writer stopped (disk full in flight); the loop kept flying
            c["log_error"] = f"{type(log.error).__name__}: {log.error}"
    if vision is not None:
        c["vision_forward"] = {"message": vision.message, "sent": vision.sent, "skipped_rate": vision.skipped_rate,
                               "send_errors": vision.send_errors}
    return c
