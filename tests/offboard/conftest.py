"""Fixtures of the offboard tests: a MavlinkLink and the scripted vehicle of ``tests/offboard/fake_vehicle.py``."""

from __future__ import annotations

import pytest

from offboard.mavlink_link import MavlinkLink
from tests.conftest import free_udp_port
from tests.offboard.fake_vehicle import FakeVehicle


@pytest.fixture
def port():
    return free_udp_port()


@pytest.fixture
def make(port):
    """make(link kwargs..., vehicle=dict(...)) -> (link, vehicle); both closed after the test."""
    opened = []

    def _make(vehicle=None, **link_kw):
        link = MavlinkLink(f"udpin:127.0.0.1:{port}", **link_kw)
        opened.append(link)
        fake = FakeVehicle(port, **(vehicle or {}))
        opened.append(fake)
        return link, fake

    yield _make
    for obj in reversed(opened):
        obj.close()
