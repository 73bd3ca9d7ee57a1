#!/usr/bin/env python3
"""Per-call CPU of the plant's, the can_bridge's and the watchdog's hot paths, offline.

Runs the nodes' real code paths without the graph, each many times, and prints the CPU
(``time.process_time``: user and system, the socket calls included) per call in µs:

- ``bus``: a frame sent and taken over a real ``wmds_multicast`` bus pair inside this
  process: the plant's ``_FrameReader.take`` and the bridge's ``CanLink.receive``
  (per frame, 12 waiting), the plant's sending (``_send_frames``) and
  ``CanLink.send`` (per frame, batches of 6);
- ``sim``: ``Simulation.step`` (1 ms) in a steady drive: the bridge's enable
  sequence, cyclic feedback requests and 200 Hz setpoints, the keep-alive at 50 Hz;
- ``bridge``: the bridge cycle's pure part on 6 inverters' feedback:
  ``FeedbackStore.handle`` per reply, ``snapshot``, ``status_key``;
- ``watchdog``: ``OdomMonitor.on_odom`` + ``evaluate`` per sample on a circle inside
  the prototype's workspace, ``Geofence.check`` alone.

Each figure is the median over ``--rounds``. ``--against TREE`` compares another
checkout (``TREE/src/<pkg>`` first on ``PYTHONPATH``, e.g. a ``git archive`` of the
commit before) with this one: ``--runs`` child processes of each, alternating, and the
smallest figure of each (the machine is noisy; the least disturbed run is the cost)::

    nice -n 19 .venv/bin/python scripts/hotpaths.py [--rounds 5] [--only bus,sim]
    nice -n 19 .venv/bin/python scripts/hotpaths.py --against /tmp/before --runs 4
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import json
import math
import os
from pathlib import Path
import statistics
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
CHANNEL = '239.74.63.1'


def _per_call(fn: Callable[[], int], rounds: int) -> float:
    """Median over ``rounds`` of the CPU per unit [µs]; ``fn`` returns the units it did."""
    out = []
    for _ in range(rounds):
        t0 = time.process_time()
        n = fn()
        out.append((time.process_time() - t0) / n * 1e6)
    return statistics.median(out)


# --------------------------------------------------------------------------- bus
def bench_bus(rounds: int) -> dict[str, float]:
    import can
    from wmds_drive_can.canlink import CanLink
    from wmds_drive_can.core.feedback import Frame
    from wmds_sim.core.types import CanFrame

    from wmds_sim import plant_node

    params = {'can_interface': 'wmds_multicast', 'can_channel': CHANNEL,
              'can_bitrate': 500000}
    plant_ids = {0x201, 0x202, 0x203, 0x211, 0x212, 0x213}
    bridge_ids = [0x181, 0x182, 0x183, 0x191, 0x192, 0x193]
    filt = [{'can_id': i, 'can_mask': 0x7FF, 'extended': False} for i in sorted(plant_ids)]
    plant_bus = can.Bus(interface='wmds_multicast', channel=CHANNEL, can_filters=filt)
    got: list = []
    link = CanLink(params, bridge_ids, lambda *a: got.append(a), time.time).start()
    reader = plant_node._FrameReader(plant_bus, plant_ids)
    replies = [CanFrame(i, b'\x30\x10\x20\x00\x00\x00') for i in bridge_ids] * 2
    setpoints = [Frame(i, b'\x90\x10\x20') for i in sorted(plant_ids)]
    try:
        from wmds_common.canbus import frame_sender
        send = frame_sender(plant_bus)
    except ImportError:   # before frame_sender
        send = None

    def plant_send(frames: list[CanFrame]) -> None:
        if send is not None:   # PlantNode._send's loop
            for f in frames:
                send(f.arbitration_id, f.data)
        else:   # its loop before frame_sender
            for f in frames:
                plant_bus.send(can.Message(arbitration_id=f.arbitration_id, data=f.data,
                                           is_extended_id=False))

    def drain() -> None:
        time.sleep(0.002)
        link.receive()
        reader.take([])
        got.clear()

    def plant_tx() -> None:
        for _ in range(100):
            t0 = time.process_time()
            plant_send(replies)
            cost[0] += time.process_time() - t0
            link.receive()

    def bridge_rx() -> None:
        for _ in range(100):
            plant_send(replies)
            time.sleep(0.0005)
            t0 = time.process_time()
            link.receive()
            cost[0] += time.process_time() - t0
            got.clear()

    def bridge_tx() -> None:
        for _ in range(100):
            t0 = time.process_time()
            link.send(setpoints)
            link.send(setpoints)
            cost[0] += time.process_time() - t0
            reader.take([])

    def plant_rx() -> None:
        for _ in range(100):
            link.send(setpoints)
            link.send(setpoints)
            time.sleep(0.0005)
            t0 = time.process_time()
            reader.take([])
            cost[0] += time.process_time() - t0

    def timed(fn: Callable[[], None]) -> float:
        vals = []
        for _ in range(rounds):
            drain()
            cost[0] = 0.0
            fn()
            vals.append(cost[0] / 1200 * 1e6)
        return statistics.median(vals)

    cost = [0.0]
    try:
        drain()
        return {'plant send (PlantNode._send), per frame': timed(plant_tx),
                'plant _FrameReader.take, per frame (12 waiting)': timed(plant_rx),
                'bridge CanLink.send, per frame (batches of 6)': timed(bridge_tx),
                'bridge CanLink.receive, per frame (12 waiting)': timed(bridge_rx)}
    finally:
        link.close()
        plant_bus.shutdown()


# --------------------------------------------------------------------------- sim
def _sim_inputs(steps: int) -> list[list]:
    sys.path.insert(0, str(ROOT / 'src' / 'wmds_sim' / 'test'))
    from sim_helpers import keepalive
    from sim_reference import setpoint_frames, start_frames

    out = []
    for k in range(steps):
        frames = []
        if k % 20 == 0:
            frames.append(keepalive(k // 20 + 1))
        if k == 0:
            frames += start_frames()
        if k > 0 and k % 5 == 0:
            frames += setpoint_frames(k)
        out.append(frames)
    return out


def bench_sim(rounds: int) -> dict[str, float]:
    sys.path.insert(0, str(ROOT / 'src' / 'wmds_sim' / 'test'))
    from sim_helpers import profile_config
    from wmds_sim.core.simulation import Simulation

    inputs = _sim_inputs(2000)
    cfg = profile_config('prototype')

    def run() -> int:
        sim = Simulation(cfg)
        for frames in inputs[:500]:   # enable, outside the timing
            sim.step(frames)
        t0 = time.process_time()
        for frames in inputs[500:]:
            sim.step(frames)
        cost[0] = time.process_time() - t0
        return len(inputs) - 500

    cost = [0.0]
    vals = []
    for _ in range(rounds):
        n = run()
        vals.append(cost[0] / n * 1e6)
    return {'Simulation.step (1 ms step, driving)': statistics.median(vals)}


# --------------------------------------------------------------------------- bridge
def bench_bridge(rounds: int) -> dict[str, float]:
    from wmds_common.core.profiles import load_profile
    from wmds_drive_can.core.bridge_config import BridgeConfig
    from wmds_drive_can.core.drive import DriveController
    from wmds_drive_can.core.feedback import FeedbackStore
    from wmds_drive_can.core.health import status_key

    cfg = BridgeConfig.from_params(load_profile('prototype').for_node('can_bridge'), 'bench')
    store = FeedbackStore(cfg.inverters)
    ctl = DriveController(cfg, 0.0)
    ids = [inv.tx_id for inv in cfg.inverters.inverters]
    replies = [(i, bytes([reg, 0x10, 0x20, 0, 0, 0])) for i in ids
               for reg in (0x30, 0x6D, 0xA0, 0x40, 0x8F)]

    def handle() -> int:
        t = 1.0
        for _ in range(200):
            t += 0.005
            for can_id, data in replies:
                store.handle(can_id, data, t)
        return 200 * len(replies)

    def snapshot() -> int:
        for _ in range(5000):
            store.snapshot()
        return 5000

    fb = store.snapshot()

    def key() -> int:
        for k in range(5000):
            status_key(fb, ctl, 2.0 + k * 1e-4)
        return 5000

    from wmds_drive_can.core.drive import Phase
    from wmds_drive_can.core.wheel_cmd import WheelCommand
    from wmds_drive_can.testing import locked_controller

    enabled, t_locked = locked_controller()
    enabled.phase = Phase.ENABLED   # as after the enable sequence (a bench, not a test)
    enabled.t_enabled = t_locked
    live = FeedbackStore(cfg.inverters)
    for k in range(40):   # replies since the enable: status enabled, positions, speeds
        tk = t_locked + 0.1 + 0.005 * k
        for can_id, data in replies:
            live.handle(can_id, bytes([data[0], 1 if data[0] == 0x40 else 0x10, 0, 0, 0, 0]),
                        tk)
    cmd = WheelCommand((10.0, -5.0, 3.0), (0.1, 0.0, -0.1), (0.0, 0.2, 0.0), 1.0)

    def cycle() -> int:
        t = t_locked + 0.3
        for _ in range(2000):
            t += 0.005
            fb = live.snapshot()
            enabled.command(cmd, t, 0.001)
            enabled.setpoints(t, fb)
            enabled.tick(t, False, fb)
            enabled.repeat_due(t)
            status_key(fb, enabled, t)
        assert enabled.phase == Phase.ENABLED, enabled.events[-3:]
        return 2000

    return {'bridge cycle core (snapshot, command, setpoints, tick, status_key)':
            _per_call(cycle, rounds),
            'FeedbackStore.handle, per reply': _per_call(handle, rounds),
            'FeedbackStore.snapshot (6 inverters)': _per_call(snapshot, rounds),
            'status_key': _per_call(key, rounds)}


# --------------------------------------------------------------------------- watchdog
def bench_watchdog(rounds: int) -> dict[str, float]:
    from wmds_common.core.profiles import load_profile
    from wmds_safety.core.state_machine import SafetyState
    from wmds_safety.core.supervision import OdomMonitor, OdomSample, Supervisor
    from wmds_safety.core.watchdog_config import make_geofence, make_supervision_config

    params = load_profile('prototype').for_node('watchdog')
    fence = make_geofence(params)
    sv_config = make_supervision_config(params)
    cx, cy = fence.vertices.mean(axis=0)
    samples = []
    for k in range(2000):
        t = k * 0.005
        a = 0.3 * t
        samples.append(OdomSample(t, t, 0.002, float(cx) + 2.0 * math.cos(a),
                                  float(cy) + 2.0 * math.sin(a), a + math.pi / 2, 0.6, 0.0,
                                  0.3))

    def monitor() -> int:
        m = OdomMonitor(fence, 0.05, 3.0, 0.02, 0.02)
        for s in samples:
            m.on_odom(s)
            m.evaluate(s.t + 0.001)
        return len(samples)

    def check() -> int:
        for s in samples:
            fence.check((s.x, s.y), s.velocity_odom, 0.003)
        return len(samples)

    def supervisor() -> int:
        sv = Supervisor(sv_config, fence)
        sv.heartbeats.set_graph(sv_config.expected_nodes)
        for k, s in enumerate(samples):
            t = s.t + 0.001
            sv.loop.on_tick(t)
            if k % 4 == 0:   # the heartbeats at 50 Hz
                for node in sv_config.expected_nodes:
                    sv.heartbeats.on_beat(node, t, t, 0.001)
            if k % 10 == 0:   # /drive/status at 20 Hz, the relay's status at 50 Hz
                for i in range(6):
                    sv.drive.on_status(f'can_bridge/inverter{i}', 0, 'OK', t)
            if k % 4 == 0:
                sv.relay.on_status(True, False, t)
            sv.odom.on_odom(s)
            sv.evaluate(t, SafetyState.ARMED, 0.0)
        return len(samples)

    return {'Supervisor.evaluate (healthy, armed), per loop': _per_call(supervisor, rounds),
            'OdomMonitor.on_odom + evaluate, per sample': _per_call(monitor, rounds),
            'Geofence.check': _per_call(check, rounds)}


BENCHES = {'bus': bench_bus, 'sim': bench_sim, 'bridge': bench_bridge,
           'watchdog': bench_watchdog}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--only', default=','.join(BENCHES))
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--against', metavar='TREE', help='compare with this checkout')
    parser.add_argument('--runs', type=int, default=4, help='child runs per tree (--against)')
    args = parser.parse_args()
    if args.against:
        compare(args)
        return
    out = {}
    for name in args.only.split(','):
        for what, us in BENCHES[name](args.rounds).items():
            out[f'{name:9s} {what}'] = us
    if args.json:
        print(json.dumps(out))
        return
    for what, us in out.items():
        print(f'{what:62s} {us:8.2f} µs')


def compare(args: argparse.Namespace) -> None:
    """Alternate child runs of ``args.against`` (A) and this tree (B); the minima."""
    src = Path(args.against).resolve() / 'src'
    other = os.pathsep.join(str(p) for p in sorted(src.iterdir()) if p.is_dir())
    cmd = [sys.executable, __file__, '--json', '--only', args.only, '--rounds',
           str(args.rounds)]
    runs: dict[str, list[dict[str, float]]] = {'A': [], 'B': []}
    for _ in range(args.runs):
        for tag, path in (('A', other), ('B', '')):
            env = dict(os.environ)
            env['PYTHONPATH'] = os.pathsep.join(p for p in (path, env.get('PYTHONPATH'))
                                                if p)
            done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            runs[tag].append(json.loads(done.stdout.strip().splitlines()[-1]))
    print(f'{"":62s} {"A [µs]":>8s} {"B [µs]":>8s} {"B/A":>6s}')
    for what in runs['B'][0]:
        a = min(r[what] for r in runs['A'])
        b = min(r[what] for r in runs['B'])
        print(f'{what:62s} {a:8.2f} {b:8.2f} {b / a:6.2f}')


if __name__ == '__main__':
    main()
