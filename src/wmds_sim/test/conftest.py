"""Fixtures of the plant's tests."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from sim_helpers import Armed, profile_config
from wmds_sim.core.simulation import Simulation


@pytest.fixture
def armed() -> Callable[..., Armed]:
    """Build a simulation, close its relay and wait until the wheels carry the base."""

    def make(profile: str = 'prototype', **overrides: Any) -> Armed:
        sim = Simulation(profile_config(profile, **overrides))
        a = Armed(sim)
        a.run(0.3)
        assert sim.relay.closed
        a.run(sim.config.brake_reset_delay + 0.01)
        assert not sim.brake.state.on_pads
        return a

    return make
