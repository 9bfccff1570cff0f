"""``pvtol faults``: every law against a matrix of faults, in lockstep, on the simulated vehicle.

A fault is a vehicle-config override (sections of ``sim_bridge.config.VehicleConfig``: mocap latency / rate /
dropouts / occlusion bursts / frozen pose / pose jumps, true vs reported hover thrust, mass, inertia, ``eps``, a weak
motor, an autopilot reboot mid-flight) and/or a MAVLink fault injected by a :class:`sim_bridge.udp_relay.LossyRelay`
between the vehicle and the offboard loop (loss, latency, jitter, duplication, reordering).

Model errors are set up so that each one is exactly one error:

- ``hover+20%``: the vehicle needs thrust 0.6 to hover but reports ``MPC_THR_HOVER = 0.5`` (the offboard maps force
  to thrust with the reported value), so every commanded force comes out 1/1.2 too weak. ``hover-20%``: 0.4 vs 0.5.
- ``mass+20%``: a 1.2 kg vehicle with the same motors (true hover thrust 0.6), reporting the nominal 0.5 hover
  thrust; the laws keep ``m = 1 kg``. The force reaches the vehicle exactly as commanded; the mass is wrong.
- ``eps+-0.05``: the plant's thrust/torque coupling, which the laws (except where they model it) ignore.
- ``inertia+-50%``: true J 1.5 / 0.5 x the flavour's airframe (``airframe.inertia_scale``) while the emulated
  autopilot's attitude loop stays tuned for the nominal one (and the laws keep the paper's J = 1 in their model): the
  pitch loop runs 1/1.5 (2x) as fast as tuned. (With the autopilot tuned for the true J, its inner loop hides the
  error from the laws entirely.)
- ``weak-motor-front-80%``: the front motor pair delivers 80 % of its command (``airframe.motor_efficiency``); the
  autopilot's rate integrator absorbs the torque, the lost lift (~11 % at hover) is the altitude loop's.

The flight itself is ``tools.fault_flight.fly_faulted`` (over UDP + Zenoh, or the same flight in memory); a
campaign of them runs on Dask (``tools.campaign``, ``pvtol faults``).
"""

from __future__ import annotations

import math
import random
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

from tools.fault_flight import (  # noqa: F401 - the flight itself lives there; these names stay importable here
    FAULT_ANSWER_RESEND_S,
    FAULT_RESEND_S,
    FAULT_TIMEOUT_S,
    build_mission,
    fly_faulted,
    log_facts,
)

LAWS = ("lb", "nlb", "ns", "hsc")
REPORTED_HOVER = 0.5


@dataclass(frozen=True)
class Fault:
    """One cell of the matrix: ``vehicle`` overrides (section -> key -> value) and ``relay`` arguments or None."""

    name: str
    vehicle: dict = field(default_factory=dict)
    relay: dict | None = None


def _model(name: str, *, mass: float = 1.0, hover: float = REPORTED_HOVER, eps: float = 0.0) -> Fault:
    return Fault(name, {"airframe": {"mass_kg": mass, "hover_thrust": hover, "eps": eps},
                        "params": [["MPC_THR_HOVER", REPORTED_HOVER]]})


def dropout_start_s(mission_start_s: float = 12.0) -> float:
    """Sim time the timed faults (dropouts, frozen pose, jumps, reboot) start at: inside the mission phase."""
    return mission_start_s


OCCLUSIONS = {"occlusion_rate_hz": 2.0, "occlusion_mean_s": 0.04, "occlusion_max_s": 0.15,
              "occlusion_mode": "untracked"}
"""``mocap-occlusions``: on average two bursts a second of ~5 frames at 120 Hz, at most 18 (0.15 s, below the
loop's 0.2 s mocap timeout), the whole flight long."""
REBOOT_DURATION_S = 2.0


def fault_matrix() -> list[Fault]:
    """The campaign's faults (the issue's set); ``nominal`` first."""
    t_drop = dropout_start_s()
    return [
        Fault("nominal"),
        Fault("mavlink-loss-10%", relay={"loss_up": 0.10, "loss_down": 0.10}),
        Fault("mavlink-loss-30%", relay={"loss_up": 0.30, "loss_down": 0.30}),
        # In lockstep latency and jitter change nothing but wall time (each sync waits for its answer: ~2 x latency
        # per tick, 7750 ticks in a quick flight), so these cells check that the handshake survives a slow,
        # reordering link and must fly exactly like ``nominal``; 20 ms took over 5 min of wall time per flight.
        Fault("mavlink-latency-5ms", relay={"latency_s": 0.005}),
        Fault("mavlink-jitter-5ms", relay={"latency_s": 0.001, "jitter_s": 0.005}),
        Fault("mavlink-dup-10%", relay={"duplicate_p": 0.10}),
        Fault("mavlink-reorder-10%", relay={"reorder_p": 0.10}),
        Fault("mocap-latency-20ms", {"mocap": {"latency_s": 0.020}}),
        Fault("mocap-latency-50ms", {"mocap": {"latency_s": 0.050}}),
        Fault("mocap-rate-30Hz", {"mocap": {"rate_hz": 30.0}}),
        Fault("mocap-rate-240Hz", {"mocap": {"rate_hz": 240.0}}),
        Fault("mocap-dropout-0.5s", {"mocap": {"dropouts": [[t_drop, 0.5, "untracked"]]}}),
        Fault("mocap-dropout-1s", {"mocap": {"dropouts": [[t_drop, 1.0, "untracked"]]}}),
        Fault("mocap-dropout-2s", {"mocap": {"dropouts": [[t_drop, 2.0, "untracked"]]}}),
        Fault("mocap-occlusions", {"mocap": dict(OCCLUSIONS)}),
        Fault("mocap-frozen-0.5s", {"mocap": {"dropouts": [[t_drop, 0.5, "frozen"]]}}),
        Fault("mocap-jump-x0.2m", {"mocap": {"jumps": [[t_drop, 0.0, 0.2, 0.0]]}}),
        Fault("mocap-swap-z0.2m-1s", {"mocap": {"jumps": [[t_drop, 1.0, 0.0, 0.2]]}}),
        _model("hover+20%", hover=0.6),
        _model("hover-20%", hover=0.4),
        _model("mass+20%", mass=1.2, hover=0.6),
        _model("mass-20%", mass=0.8, hover=0.4),
        _model("eps+0.05", eps=0.05),
        _model("eps-0.05", eps=-0.05),
        Fault("inertia+50%", {"airframe": {"inertia_scale": 1.5}}),
        Fault("inertia-50%", {"airframe": {"inertia_scale": 0.5}}),
        Fault("weak-motor-front-80%", {"airframe": {"motor_efficiency": [0.8, 1.0]}}),
        Fault("vehicle-reboot", {"sim": {"reboot_at_s": t_drop, "reboot_duration_s": REBOOT_DURATION_S}}),
    ]


FAULTS = {f.name: f for f in fault_matrix()}
# (mocap rate 120 Hz is the default, i.e. ``nominal``.)

MC_P = {"dropout": 0.10, "occlusions": 0.50, "frozen": 0.05, "jump": 0.10, "weak_motor": 0.10, "reboot": 0.02}
"""Monte Carlo: probability of each episodic fault in one draw (docs/reliability/monte-carlo.md)."""


def random_fault(rng: random.Random, index: int) -> Fault:
    """A random, realistic combination for Monte Carlo (distributions in docs/reliability/monte-carlo.md).

    The continuous errors are drawn every time, at the size a lab that calibrated its vehicle sees: the hover thrust
    is the calibrated one (PX4's hover-thrust estimate) to N(0, 2 %) truncated at +-5 % (the laws' altitude loop of
    Eq. 9 has no integral action, so the lift error is the one that matters: +-20 % failed every law), the mass
    (battery, payload) +-10 % with that calibration (so it scales nothing but the motor limit: the thrust map goes
    through the hover thrust), the inertia +-20 % of the flavour's airframe with the autopilot tuned for the nominal one
    (``airframe.inertia_scale``), eps +-0.03, mocap latency
    5-30 ms at 100/120/240 Hz, MAVLink loss 0-5 %. The episodic faults come with the probabilities of ``MC_P``.
    """
    loss = rng.choice([0.0, 0.0, 0.0, 0.01, 0.02, 0.05])
    latency = rng.uniform(0.005, 0.030)
    rate = rng.choice([100.0, 120.0, 240.0])
    mass = rng.uniform(0.9, 1.1)
    hover_scale = 1.0 + max(-0.05, min(0.05, rng.gauss(0.0, 0.02)))  # true hover thrust / reported
    inertia = rng.uniform(0.8, 1.2)
    eps = rng.uniform(-0.03, 0.03)
    mocap: dict = {"latency_s": round(latency, 4), "rate_hz": rate, "seed": index}
    airframe: dict = {"mass_kg": round(mass, 4), "hover_thrust": round(REPORTED_HOVER * hover_scale, 4),
                      "inertia_scale": round(inertia, 4), "eps": round(eps, 4)}
    vehicle: dict = {"mocap": mocap, "airframe": airframe, "params": [["MPC_THR_HOVER", REPORTED_HOVER]]}
    tags = []
    t0 = dropout_start_s()
    dropouts = []
    if rng.random() < MC_P["dropout"]:
        d = rng.choice([0.1, 0.2, 0.5, 1.0])
        dropouts.append([round(t0 + rng.uniform(0.0, 5.0), 3), d, "untracked"])
        tags.append(f"drop {d}s")
    if rng.random() < MC_P["frozen"]:
        d = rng.choice([0.1, 0.2, 0.5])
        dropouts.append([round(t0 + rng.uniform(0.0, 5.0), 3), d, "frozen"])
        tags.append(f"frozen {d}s")
    if dropouts:
        mocap["dropouts"] = dropouts
    if rng.random() < MC_P["occlusions"]:
        occ_rate = round(rng.uniform(0.2, 3.0), 2)
        mocap.update(occlusion_rate_hz=occ_rate, occlusion_mean_s=0.03, occlusion_max_s=0.1)
        tags.append(f"occl {occ_rate}Hz")
    if rng.random() < MC_P["jump"]:
        dx, dz = round(rng.uniform(-0.1, 0.1), 3), round(rng.uniform(-0.1, 0.1), 3)
        mocap["jumps"] = [[round(t0 + rng.uniform(0.0, 5.0), 3), rng.choice([0.0, 0.5, 1.0]), dx, dz]]
        tags.append(f"jump ({dx:+.2f},{dz:+.2f})m")
    if rng.random() < MC_P["weak_motor"]:
        motor = rng.randrange(2)
        eff = round(rng.uniform(0.9, 1.0), 3)
        airframe["motor_efficiency"] = [eff, 1.0] if motor == 0 else [1.0, eff]
        tags.append(f"{'front' if motor == 0 else 'rear'} motor x{eff:.2f}")
    if rng.random() < MC_P["reboot"]:
        vehicle["sim"] = {"reboot_at_s": round(t0 + rng.uniform(0.0, 5.0), 3), "reboot_duration_s": REBOOT_DURATION_S}
        tags.append("reboot")
    name = (f"mc{index}: loss {loss:.0%} lat {latency * 1e3:.0f}ms {rate:.0f}Hz m {mass:.2f} "
            f"hov x{hover_scale:.3f} J {inertia:.2f} eps {eps:+.3f}" + "".join(f" {t}" for t in tags))
    relay = {"loss_up": loss, "loss_down": loss, "seed": index} if loss > 0 else None
    return Fault(name, vehicle, relay)


# ---------------------------------------------------------------------------------------------------- reporting
def outcome_text(r: dict) -> str:
    out = r.get("outcome", "?")
    if r.get("failsafes") and out != "completed":
        return f"{out}({','.join(dict.fromkeys(str(k) for k in r['failsafes']))})"
    if r.get("failsafes"):
        return f"completed+failsafe({','.join(dict.fromkeys(str(k) for k in r['failsafes']))})"
    return out


def row(r: dict) -> dict:
    m = r.get("metrics") or {}
    return {"law": r["controller"], "fault": r["fault"], "outcome": outcome_text(r),
            "x_iae": (m.get("x") or {}).get("iae"), "max_z_err_m": m.get("max_abs_z_error_m"),
            "max_tilt_deg": math.degrees(m["peak_abs_theta_rad"]) if "peak_abs_theta_rad" in m else None,
            "steady_z_err_m": r.get("steady_z_error_m"), "wall_s": r.get("wall_s"),
            "why": r.get("end_reason") if r.get("outcome") != "completed" else None}


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def markdown_table(results: Iterable[dict]) -> str:
    lines = ["| law | fault | outcome | x IAE | max \\|z err\\| [m] | steady z err [m] | max tilt [deg] | wall [s] "
             "| why |",
             "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for r in results:
        w = row(r)
        lines.append(f"| {w['law']} | {w['fault']} | {w['outcome']} | {_fmt(w['x_iae'], '.3f')} | "
                     f"{_fmt(w['max_z_err_m'], '.3f')} | {_fmt(w['steady_z_err_m'], '+.3f')} | "
                     f"{_fmt(w['max_tilt_deg'], '.1f')} | {_fmt(w['wall_s'], '.1f')} | {w['why'] or ''} |")
    return "\n".join(lines)


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval for a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def monte_carlo_faults(n: int, seed: int) -> list[Fault]:
    rng = random.Random(seed)
    return [random_fault(rng, seed * 100_000 + i) for i in range(n)]


def success_rates(results: Iterable[dict], law_key: str = "controller") -> dict[str, dict]:
    """Per law (``r[law_key]``): successes (outcome ``completed``), n, rate, 95 % Wilson interval (laws in the order
    they first appear)."""
    by_law: dict[str, list[bool]] = {}
    for r in results:
        by_law.setdefault(r[law_key], []).append(r.get("outcome") == "completed")
    out = {}
    for law, oks in by_law.items():
        k, n = sum(oks), len(oks)
        lo, hi = wilson(k, n)
        out[law] = {"successes": k, "n": n, "rate": k / n if n else None, "ci95": [lo, hi]}
    return out


def parse_laws(text: str) -> list[str]:
    if text == "all":
        return list(LAWS)
    laws = [s.strip() for s in text.split(",") if s.strip()]
    bad = [law for law in laws if law not in LAWS]
    if bad or not laws:
        raise ValueError(f"--controller: unknown law(s) {bad or text!r}; choose from all, {', '.join(LAWS)}")
    return laws


def parse_faults(text: str | None) -> list[Fault]:
    if not text:
        return fault_matrix()
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in FAULTS]
    if bad:
        raise ValueError(f"--faults: unknown fault(s) {bad}; choose from {', '.join(FAULTS)}")
    return [FAULTS[n] for n in names]


def with_seed(fault: Fault, seed: int) -> Fault:
    if fault.relay is None:
        return fault
    return replace(fault, relay={**fault.relay, "seed": seed})
