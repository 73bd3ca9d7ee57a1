"""A fixed 4 s run of the whole pure plant, as the bridge and the watchdog drive it (tests only).

Arming, enabling, the bridge's cyclic feedback requests, 200 Hz torque and
position setpoints that vary, a CAN time-out and finally the relay dropping onto
the pads. :func:`reference_run` returns what the run produced: every frame sent
(as a digest and a count, also up to the step in which the relay opened) and the
true state every 100 ms.

``reference_golden.json``, per profile, in two parts:

- until the relay opens (``states`` before ``opened_step``, ``frames_until_open``,
  ``frames_sha256_until_open``): the plant's code before its steps were made cheaper
  (commit 78caee2; the digest up to the opening from 7691b04, whose whole run gave
  78caee2's frames byte for byte). Nothing of the drop model acts before the relay
  opens, so this part stays as it was: a session that never opens the relay is
  unchanged. Written again only with that code first on ``PYTHONPATH`` (from the code
  under test it would check nothing).
- from the opening on (the later ``states``, ``frames``, ``frames_sha256``): the drop
  of the pads (issue 15 item 5), from the code that introduced it (branch issue15c),
  so that a later rewrite of the plant's steps keeps its numbers too.
  ``python sim_reference.py --after-open`` writes this part again, keeping the first.
"""

from __future__ import annotations

from dataclasses import astuple
import hashlib
import json
import math
from pathlib import Path
from typing import Any

from sim_helpers import keepalive, profile_config
from wmds_sim.core.simulation import Simulation
from wmds_sim.core.types import CanFrame

GOLDEN = Path(__file__).with_name('reference_golden.json')
RX_DRIVE = (0x201, 0x202, 0x203)
RX_STEER = (0x211, 0x212, 0x213)
ENABLE = [bytes.fromhex(h) for h in ('51 04 00', '8e 00 00', 'd0 32 00', '51 00 00')]
#: The bridge's cyclic feedback (wmds_drive_can.core.bridge_config.DEFAULT_FEEDBACK), [REGID, ms].
FEEDBACK = ((0x30, 20), (0x6D, 20), (0xA0, 20), (0x20, 100), (0x40, 20), (0x8F, 20),
            (0xEB, 100), (0x49, 200))
STEPS = 4000


def _state(sim: Simulation) -> list[float]:
    d = sim.dyn
    return [d.x, d.y, d.psi, d.vx, d.vy, d.r, d.ax, d.ay, *d.steer, *d.steer_rate, *d.omega,
            *d.wheel_angle, *d.drive_torque, *d.steer_torque, *d.fx, *d.fy, *d.fz,
            *d.kappa, *d.alpha, *d.xi_x, *d.xi_y, d.wheel_lift_steps, *astuple(d.energy),
            *(float(inv.error_word) for inv in sim.inverters),
            *(float(inv.enabled) for inv in sim.inverters), float(sim.relay.closed),
            float(sim.brake.state.on_pads)]


def start_frames() -> list[CanFrame]:
    """The bridge's enable sequence and cyclic feedback requests, to every inverter."""
    return ([CanFrame(rx, data) for rx in RX_DRIVE + RX_STEER for data in ENABLE]
            + [CanFrame(rx, bytes([0x3D, reg, ms])) for rx in RX_DRIVE + RX_STEER
               for reg, ms in FEEDBACK])


def setpoint_frames(k: int) -> list[CanFrame]:
    """The scenario's setpoints at step ``k`` [1 ms]: traction torques and steer counts."""
    t = k * 1e-3
    torque = int(9000 * math.sin(2.1 * t) + 3000)
    counts = int(40000 * math.sin(1.3 * t) + 20000 * math.sin(4.7 * t))
    return ([CanFrame(rx, b'\x90' + (torque + 500 * i).to_bytes(2, 'little', signed=True))
             for i, rx in enumerate(RX_DRIVE)]
            + [CanFrame(rx, b'\x6e' + (counts - 3000 * i).to_bytes(4, 'little', signed=True))
               for i, rx in enumerate(RX_STEER)])


def reference_run(profile: str = 'prototype', **overrides: Any) -> dict[str, Any]:
    """Run the scenario; return the frames' digest and count and the sampled states.

    Also the step in which the relay opened (``opened_step``) and the frames' digest
    and count up to and including it.
    """
    sim = Simulation(profile_config(profile, **overrides))
    digest = hashlib.sha256()
    count = 0
    states = []
    counter = 0
    was_closed = False
    until_open: dict[str, Any] = {}
    for k in range(STEPS):
        frames: list[CanFrame] = []
        if k % 20 == 0 and k < 3500:  # keep-alives stop at 3.5 s: the relay drops
            counter += 1
            frames.append(keepalive(counter))
        if k == 300:
            frames += start_frames()
        if k > 300 and k % 5 == 0 and not 2000 <= k < 2100:  # 100 ms gap: the time-out
            frames += setpoint_frames(k)
        if k == 2300:  # clear the time-out and enable again
            frames += [CanFrame(rx, data) for rx in RX_DRIVE + RX_STEER for data in ENABLE]
        for f in sim.step(frames):
            digest.update(f.arbitration_id.to_bytes(2, 'little') + bytes([len(f.data)]) + f.data)
            count += 1
        if sim.relay.closed:
            was_closed = True
        elif was_closed and not until_open:
            until_open = {'opened_step': k, 'frames_until_open': count,
                          'frames_sha256_until_open': digest.hexdigest()}
        if sim.steps % 100 == 0:
            states.append(_state(sim))
    return {'frames_sha256': digest.hexdigest(), 'frames': count, 'states': states,
            **until_open}


def states_before_open(run: dict[str, Any]) -> int:
    """How many of the sampled states (every 100 steps) come before the relay opened."""
    return (run['opened_step'] + 1) // 100


if __name__ == '__main__':
    import sys
    golden = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
    for name in ('prototype', 'mbs_study'):
        run = reference_run(name)
        if '--after-open' in sys.argv[1:]:  # keep the part until the relay opens
            n = states_before_open(run)
            kept = golden[name]
            run['states'] = kept['states'][:n] + run['states'][n:]
            for key in ('opened_step', 'frames_until_open', 'frames_sha256_until_open'):
                run[key] = kept[key]
        golden[name] = run
    GOLDEN.write_text(json.dumps(golden) + '\n')
    print(f'wrote {GOLDEN}')
