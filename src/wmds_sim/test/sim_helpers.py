"""Shared builders for the plant's tests (imported by the test modules)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from wmds_common.core.profiles import load_profile
from wmds_sim.core.config import SimConfig
from wmds_sim.core.simulation import Simulation
from wmds_sim.core.types import CanFrame


def profile_config(profile: str = 'prototype', **overrides: Any) -> SimConfig:
    """The plant configuration of a shipped profile, with overrides."""
    values = load_profile(profile).for_node('plant')
    values.update(overrides)
    return SimConfig.from_params(values)


def keepalive(counter: int) -> CanFrame:
    """A valid keep-alive frame (bamocar.md: ID 0x0F0, [counter, counter ^ 0xA5])."""
    return CanFrame(0x0F0, bytes([counter % 256, (counter % 256) ^ 0xA5]))


class Armed:
    """A simulation whose relay is kept closed by keep-alives every 20 ms."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.counter = 0
        self.keepalive = True
        self.frames: list[CanFrame] = []

    def step(self, frames: list[CanFrame] | None = None) -> list[CanFrame]:
        extra = list(frames or [])
        if self.keepalive and self.sim.steps % 20 == 0:
            self.counter = (self.counter + 1) % 256
            extra.append(keepalive(self.counter))
        out = self.sim.step(extra)
        self.frames.extend(out)
        return out

    def run(self, duration: float, each: Callable[[], list[CanFrame]] | None = None) -> None:
        for _ in range(int(round(duration / self.sim.dt))):
            self.step(each() if each is not None else None)
