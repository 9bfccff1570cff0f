"""Helpers for the plant/scenario/metrics tests: a trivial stand-in law (independent of ``controllers/``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from controllers.types import Command, G, PlanarState, Reference


@dataclass(frozen=True)
class StandinParams:
    m: float = 1.0
    J: float = 1.0
    g: float = G
    kx: tuple[float, float] = (1.0, 1.4)
    kz: tuple[float, float] = (4.0, 4.0)
    kth: tuple[float, float] = (16.0, 8.0)


class StandinLaw:
    """Thrust-vectoring PD: desired acceleration -> (theta_d, u1), PD on pitch (no thetadot_d feed-forward)."""

    name = "standin"
    presets = ("sim", "exp")

    def preset(self, name: str) -> StandinParams:
        if name not in self.presets:
            raise ValueError(f"unknown preset {name!r}")
        return StandinParams()

    def compute(self, t: float, state: PlanarState, ref: Reference, params: StandinParams) -> Command:
        ax = -params.kx[0] * (state.x - ref.x_d) - params.kx[1] * state.xdot
        az = -params.kz[0] * (state.z - ref.z_d) - params.kz[1] * state.zdot
        f1 = params.m * ax
        f2 = params.m * (az + params.g)
        theta_d = math.atan2(-f1, f2)
        u1 = math.hypot(f1, f2)
        u2 = params.J * (-params.kth[0] * (state.theta - theta_d) - params.kth[1] * state.thetadot)
        return Command(u1=u1, u2=u2, theta_d=theta_d, thetadot_d=0.0)


@pytest.fixture
def standin_law() -> StandinLaw:
    return StandinLaw()
