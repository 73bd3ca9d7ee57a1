"""Inputs and outputs of MotionController.step over fixed cases (the golden reference).

``python golden_steps.py OUT.npz`` records, with the ``wmds_motion_control`` found
on ``sys.path``, the results of every case (the inputs are made again from fixed
seeds); test_golden.py steps the present code over the same inputs and requires
the same results. Recorded from the
code before the scalar rewrite of the step (issue 14), so that a faster step is
held to the results of the original one.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
from wmds_common.core.vehicle import VehicleParams
from wmds_motion_control.core.config import MotionControlConfig, Setup
from wmds_motion_control.core.control import MeasuredState, MotionController

PROTOTYPE = VehicleParams(1302.0, 0.481, 2.30, 1177.0, 2.1, 0.15, 5.0, 1200.0, 1200.0, 1.0)

#: MotionResult fields compared (arrays and the desired yaw rate).
FIELDS = ('steer_angle', 'steer_rate', 'wheel_torque', 'wheel_speed', 'wheel_load', 'friction',
          'slip_angle', 'wheel_force', 'demand', 'correction', 'error', 'desired_velocity',
          'desired_yaw_rate', 'backward')
FLAG_FIELDS = ('wheel_lift', 'friction_limited', 'torque_limited', 'steer_rate_limited',
               'integrator_clamped', 'demand_scale', 'min_load_demand', 'friction_demand',
               'torque_demand', 'steer_rate_demand')


def cases() -> list[tuple[str, VehicleParams, MotionControlConfig]]:
    """(name, vehicle, config): the four set-ups, plus limit cases."""
    weak = dataclasses.replace(PROTOTYPE, wheel_torque_max=100.0)
    out = []
    for setup in Setup:
        out.append((f'{setup.value}', PROTOTYPE, MotionControlConfig(setup=setup)))
        out.append((f'{setup.value}_limits', weak, MotionControlConfig(
            setup=setup, steer_rate_max=2.0, kp=(0.3, 0.3, 0.2), integrator_limit=(0.1, 0.1, 0.05),
            standstill_blend=0.0, standstill_force=0.0)))
    return out


def inputs(seed: int, n: int = 300) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (n,), references (n, 3), states (n, 7) of a drive with every branch.

    Accelerate, lane change, yaw, brake through standstill, reverse; noisy measured
    state (closed-loop errors); demands beyond friction and wheel lift; a gap longer
    than max_step; repeated stamps (dt = 0); a base at rest with and without force.
    """
    rng = np.random.default_rng(seed)
    dt = 0.005
    t = np.zeros(n)
    ref = np.zeros((n, 3))
    state = np.zeros((n, 7))
    v_e = np.zeros(2)
    r = psi = 0.0
    now = 10.0
    for k in range(n):
        phase = k / n
        if phase < 0.15:
            a = (2.0, 0.0, 0.0)
        elif phase < 0.25:
            a = (0.0, 1.5 * math.sin(20 * phase), 1.0)
        elif phase < 0.30:
            a = (9.0, 6.0, 4.0)  # beyond friction
        elif phase < 0.33:
            a = (-25.0, 18.0, 0.0)  # wheel lift
        elif phase < 0.45:
            a = (-3.0, 0.5, -2.0)
        elif phase < 0.55:
            a = (-2.0, 0.0, 0.0)  # through standstill into reverse
        elif phase < 0.60:
            a = (0.0, 0.0, 0.0)  # rest / creeping
        elif phase < 0.70:
            a = (0.0, 0.0, 3.0)  # spin
        elif phase < 0.80:
            a = (0.3 * rng.standard_normal(), 0.3 * rng.standard_normal(), 0.0)
        else:
            a = (1.0, -1.0, 0.5)
        ref[k] = a
        if k == int(0.5 * n):
            now += 0.2  # gap > max_step
        elif k % 37 == 5:
            pass  # repeated stamp: dt = 0
        else:
            now += dt * (1.0 + 0.2 * rng.random())
        t[k] = now
        c, s = math.cos(psi), math.sin(psi)
        vx, vy = c * v_e[0] + s * v_e[1], -s * v_e[0] + c * v_e[1]
        if 0.55 <= phase < 0.60:
            vx, vy, r = 0.03 * rng.standard_normal(), 0.03 * rng.standard_normal(), 0.0
        noise = rng.standard_normal(6) * (0.05, 0.05, 0.01, 0.001, 0.2, 0.2)
        state[k] = (vx + noise[0], vy + noise[1], r + noise[2], psi + noise[3],
                    a[0] * 0.8 + noise[4], a[1] * 0.8 + noise[5], a[2] * 0.7)
        am = (max(min(a[0], 3.0), -3.0), max(min(a[1], 3.0), -3.0), max(min(a[2], 3.0), -3.0))
        v_e = v_e + np.array([c * am[0] - s * am[1], s * am[0] + c * am[1]]) * dt
        psi += r * dt
        r += am[2] * dt
    return t, ref, state


def run(vehicle: VehicleParams, config: MotionControlConfig, t: np.ndarray, ref: np.ndarray,
        state: np.ndarray) -> dict[str, np.ndarray]:
    """Step a fresh controller over the inputs; every field stacked over the steps."""
    mc = MotionController(vehicle, config, initial_steer=(0.1, -0.2, 3.0))
    rows: dict[str, list] = {name: [] for name in FIELDS + FLAG_FIELDS}
    for k in range(len(t)):
        if k % 97 == 96:
            mc.reset_integrators()
        if k % 151 == 150:
            mc.reset()
        res = mc.step(float(t[k]), ref[k].tolist(), MeasuredState(*state[k].tolist()))
        for name in FIELDS:
            rows[name].append(np.asarray(getattr(res, name), dtype=np.float64))
        for name in FLAG_FIELDS:
            rows[name].append(float(getattr(res.flags, name)))
    return {name: np.array(v) for name, v in rows.items()}


def record(path: str) -> None:
    """Write every case's inputs and outputs to ``path`` (npz)."""
    data = {}
    for i, (name, vehicle, config) in enumerate(cases()):
        for key, value in run(vehicle, config, *inputs(seed=i)).items():
            data[f'{name}/{key}'] = value
    np.savez_compressed(path, **data)


if __name__ == '__main__':
    record(sys.argv[1])
