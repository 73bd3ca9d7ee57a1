"""Whole-graph sessions fed live: ``wmds run --maneuver udp:PORT`` plus ``wmds send``.

Every node in its own process, the datagrams over loopback UDP from a real
``wmds send`` process. Two claims of issue 24:

- A T-junction sent at 100 Hz with 5 ms jitter and 2 % loss gives a session like
  the canned T-junction's: no trip, the same manoeuvre on /vehicle/imu, and a cue
  error (the MCA's commanded specific force against the vehicle's acceleration)
  within a bound derived from the live path's delays of the canned session's.
- A sender paused for 2 s mid-manoeuvre (SIGSTOP): the cue fades to zero, the base
  brakes towards rest inside the geofence without a trip, and follows the
  manoeuvre again when the sender goes on (SIGCONT).
"""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import time
from typing import Any

import numpy as np
import pytest
from wmds_bringup.graph_testing import (LONG_SESSION_TIMEOUT_FACTOR, read_bag,
                                        rerun_after_platform_stalls, run_wmds, series,
                                        SESSION_ATTEMPTS, start_wmds, tolerant_profile,
                                        wmds_command)
from wmds_common.core.vehicle import GRAVITY
from wmds_common.testing import graph_env, unique_can_channel, unique_domain_id
from wmds_mca.core.live import LiveParams
from wmds_mca.core.maneuvers import generate, sample

pytestmark = [pytest.mark.graph, pytest.mark.slow]

SCALING = 0.5            # as test_graph_session's T-junction: inside the prototype's hall
#: Session length from the manoeuvre start [s]: the sender's 8.5 s (10.5 s with the pause)
#: after its start-up, the evaluation's spans, and a margin; the base need not be home.
DURATION = 18.0
SEND_RATE = 100.0
JITTER = 0.005
LOSS = 0.02
#: The live path's worst delay of a step [s]: the sender's period (the hold), its
#: jitter, one lost datagram (one more period), vehicle_input's cycle (200 Hz), and
#: the step limit's ramp of the T-junction's 3 m/s² steps at input_jerk_max.
STEP_DELAY = (1.0 / SEND_RATE + JITTER + 1.0 / SEND_RATE + 1.0 / 200.0
              + 3.0 / LiveParams().jerk_max)
#: Evaluation span after the manoeuvre's start [s]: the manoeuvre and 2 s of washout.
SPAN_AFTER = 8.48 + 2.0


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def _run(tmp: Path, number: int, maneuver: str, env: dict[str, str]) -> list[str]:
    # functional sessions (the cue, the fade), as the other long ones: time-outs x4
    profile = tolerant_profile(tmp, factor=LONG_SESSION_TIMEOUT_FACTOR)
    return ['run', '--profile', str(profile), '--record', str(tmp / f'session_{number}.mcap'),
            '--can-channel', unique_can_channel(), '--maneuver', maneuver, '--setup', 'dynCLC',
            '--scaling', str(SCALING), '--duration', str(DURATION)]


def _live_session(tmp: Path, send_args: list[str], pause: tuple[float, float] | None = None
                  ) -> dict[str, Any]:
    """A live session; ``pause`` = (seconds into the manoeuvre, length) of a SIGSTOP."""
    def attempt(number: int) -> dict[str, Any]:
        env = graph_env(unique_domain_id())
        port = free_udp_port()
        bag = tmp / f'session_{number}.mcap'
        with start_wmds(_run(tmp, number, f'udp:127.0.0.1:{port}', env), env) as session:
            assert session.wait_for_line('manoeuvre started', 600.0), session.output()
            sender = subprocess.Popen(
                wmds_command('send', '--maneuver', 't_junction', '--to', f'127.0.0.1:{port}',
                             *send_args), env=env, text=True, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT)
            try:
                assert sender.stdout is not None
                first = sender.stdout.readline()      # printed just before the first send
                t_first = time.monotonic()
                if pause is not None:
                    time.sleep(max(0.0, t_first + 0.5 + pause[0] - time.monotonic()))
                    os.kill(sender.pid, signal.SIGSTOP)
                    time.sleep(pause[1])
                    os.kill(sender.pid, signal.SIGCONT)
                rest = sender.communicate(timeout=120.0)[0]
            finally:
                if sender.poll() is None:
                    sender.kill()
            code = session.wait(900.0)
        return {'code': code, 'output': session.output(), 'send': first + rest, 'bag': bag,
                'topics': read_bag(bag) if bag.is_file() else {}}

    def held(result: dict[str, Any]) -> bool:
        """The host held the sender itself for 0.1 s or more (it says it moved its schedule):
        what it sent is no longer the manoeuvre's timing. Named, then run again, as a
        session a host stall tripped."""
        return pause is None and 'schedule moved' in result['send']

    for number in range(1, SESSION_ATTEMPTS + 1):
        result = rerun_after_platform_stalls(lambda n, k=number: attempt(10 * k + n),
                                             lambda r: r['output'])
        if not held(result) or number == SESSION_ATTEMPTS:
            return result
        print(f'attempt {number}: the host held wmds send: {result["send"].strip()}; again',
              file=sys.stderr, flush=True)
    raise AssertionError('unreachable')


@pytest.fixture(scope='module')
def canned(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    tmp = tmp_path_factory.mktemp('canned')

    def attempt(number: int) -> dict[str, Any]:
        env = graph_env(unique_domain_id())
        code, output = run_wmds(_run(tmp, number, 't_junction', env), env, timeout=900.0)
        bag = tmp / f'session_{number}.mcap'
        return {'code': code, 'output': output,
                'topics': read_bag(bag) if bag.is_file() else {}}
    yield rerun_after_platform_stalls(attempt, lambda r: r['output'])


@pytest.fixture(scope='module')
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    yield _live_session(tmp_path_factory.mktemp('live'),
                        ['--rate', str(SEND_RATE), '--jitter-ms', str(JITTER * 1e3),
                         '--loss', str(LOSS), '--seed', '3'])


def _input(topics: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    return series(topics['/vehicle/imu'], 'linear_acceleration.x', 'linear_acceleration.y',
                  'angular_velocity.z')


def _start(topics: dict[str, Any]) -> float:
    """Stamp of the first moving /vehicle/imu sample: the T-junction's braking onset [s]."""
    t, a = _input(topics)
    moving = np.flatnonzero(np.abs(a[:, 0]) > 1e-6)
    assert moving.size, 'vehicle_input never played the manoeuvre'
    return float(t[moving[0]])


def _tilt_share(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """The tilt share [m/s²] of /mca/tilt (the profile's cabin_attitude convention)."""
    return np.column_stack((GRAVITY * np.sin(-pitch), GRAVITY * np.sin(roll)))


def _cue_error(topics: dict[str, Any], t0: float) -> tuple[float, np.ndarray]:
    """RMS of |commanded specific force - the T-junction's acceleration| [m/s²] over the
    span, and the per-sample errors. The commanded force: /mca/accel_ref plus the tilt
    share of /mca/tilt (both carry the input's stamp)."""
    t_ref, ref = series(topics['/mca/accel_ref'], 'accel.linear.x', 'accel.linear.y')
    t_tilt, tilt = series(topics['/mca/tilt'], 'vector.x', 'vector.y')
    keep = (t_ref >= t0) & (t_ref <= t0 + SPAN_AFTER)
    t_ref, ref = t_ref[keep], ref[keep]
    share = _tilt_share(np.interp(t_ref, t_tilt, tilt[:, 0]),
                        np.interp(t_ref, t_tilt, tilt[:, 1]))
    truth_series = generate('t_junction', 200.0)
    truth = np.array([sample(truth_series, float(x - t0))[:2] for x in t_ref])
    error = np.hypot(*(ref + share - truth).T)
    return float(np.sqrt(np.mean(error ** 2))), error


def _step_energy() -> float:
    """Σ h² of the T-junction's steps in a_x and a_y (jumps of 1 m/s² or more) [m²/s⁴]."""
    s = generate('t_junction', 200.0)
    jumps = np.concatenate((np.diff(np.concatenate(([0.0], s.a_x, [0.0]))),
                            np.diff(np.concatenate(([0.0], s.a_y, [0.0])))))
    return float(np.sum(jumps[np.abs(jumps) >= 1.0] ** 2))


def _status_values(topics: dict[str, Any], node: str) -> dict[str, str]:
    last = [s for _, m in topics['/diagnostics'] for s in m.status if s.name == node][-1]
    return {kv.key: kv.value for kv in last.values}


def _level(status: Any) -> int:
    """A DiagnosticStatus level as an int (the bag's decoder gives an int or bytes)."""
    return status.level if isinstance(status.level, int) else status.level[0]


def _warned(topics: dict[str, Any], node: str, text: str) -> bool:
    return any(_level(s) == 1 and text in s.message
               for _, m in topics['/diagnostics'] for s in m.status if s.name == node)


def test_live_t_junction_is_a_session_like_the_canned_one(live: dict[str, Any],
                                                          canned: dict[str, Any]) -> None:
    assert canned['code'] == 0, canned['output']
    assert live['code'] == 0, live['output'] + '\n' + live['send']
    assert 'session ended without a trip' in live['output']
    topics = live['topics']
    values = _status_values(topics, 'vehicle_input')
    sent = int(live['send'].split(' as ')[1].split()[0])
    # every datagram sent was used (5 ms jitter < the 10 ms period: no reordering)
    assert int(values['live_accepted']) == sent, values
    assert all(values[f'live_{c}'] == '0' for c in ('wrong_size', 'wrong_magic',
                                                    'sequence_back', 'time_back', 'flood'))
    # the mca filters at its nominal rate: vehicle_input resamples to 200 Hz
    assert not _warned(topics, 'mca', 'input_rate'), 'the mca warned about the input rate'
    # the same manoeuvre on /vehicle/imu: braking, turn, re-acceleration
    t, a = _input(topics)
    t0 = _start(topics)
    during = (t >= t0) & (t <= t0 + 8.4)
    assert np.min(a[during, 0]) == pytest.approx(-3.0, abs=1e-5)
    assert np.max(a[during, 1]) == pytest.approx(3.0, abs=1e-5)
    assert np.max(a[during, 0]) == pytest.approx(3.0, abs=1e-5)
    # the report is the canned session's, and says where its latency counts from
    out = live['bag'].parent / 'report'
    code, text = run_wmds(['report', str(live['bag']), '--out', str(out)], graph_env(0),
                          timeout=600.0)
    assert code == 0, text
    report = (out / 'report.md').read_text()
    assert "input-to-CAN latency counts from the datagram's arrival" in report
    assert 'latency_input_to_can_p99_ms' in report


def test_live_cue_error_within_the_bound_of_its_delays(live: dict[str, Any],
                                                       canned: dict[str, Any]) -> None:
    """The bound: a step of height h delayed by τ leaves an input error h for τ; the MCA
    passes a fast change to the base scaled by k (the tilt share follows slowly), so the
    commanded force errs by k·h for τ more. Over a span T the RMS grows by at most
    k·sqrt(Σ h² τ / T) (triangle inequality in L2), τ the live path's worst delay."""
    rms_canned, _ = _cue_error(canned['topics'], _start(canned['topics']))
    rms_live, _ = _cue_error(live['topics'], _start(live['topics']))
    bound = SCALING * np.sqrt(_step_energy() * STEP_DELAY / SPAN_AFTER)
    print(f'cue error RMS over {SPAN_AFTER:g} s: canned {rms_canned:.4f}, live '
          f'{rms_live:.4f} m/s² (allowed + {bound:.4f} for a {STEP_DELAY * 1e3:.0f} ms delay)')
    assert rms_live <= rms_canned + bound, (rms_live, rms_canned, bound)
    # and the live session is no better than possible: it carries the same cue
    assert rms_live >= rms_canned - bound


@pytest.fixture(scope='module')
def paused(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    yield _live_session(tmp_path_factory.mktemp('paused'), ['--rate', str(SEND_RATE)],
                        pause=(2.0, 2.0))


def test_a_paused_sender_brings_the_base_to_rest_and_it_follows_again(
        paused: dict[str, Any]) -> None:
    assert paused['code'] == 0, paused['output'] + '\n' + paused['send']
    topics = paused['topics']
    assert 'schedule moved' in paused['send'], paused['send']
    t, a = _input(topics)
    t0 = _start(topics)
    # the pause: inside the manoeuvre, the cue exactly zero for a while
    zero = (np.abs(a[:, :2]).max(axis=1) == 0.0) & (t > t0) & (t < t0 + 8.0)
    runs = np.split(np.flatnonzero(zero), np.flatnonzero(np.diff(np.flatnonzero(zero)) > 1) + 1)
    longest = max(runs, key=len)
    z0, z1 = float(t[longest[0]]), float(t[longest[-1]])
    params = LiveParams()
    # 2 s of silence: input_timeout, then the fade, then zero until the sender is back
    assert 2.0 - params.timeout - params.fade_time - 0.3 <= z1 - z0 <= 2.0 + 0.3, (z0, z1)
    assert _warned(topics, 'vehicle_input', 'input_timeout')
    # the base brakes towards rest: slower at the end of the silence than at its start
    t_odom, v = series(topics['/wmds/odom'], 'twist.twist.linear.x', 'twist.twist.linear.y')
    speed = np.hypot(v[:, 0], v[:, 1])
    s0 = float(np.interp(z0, t_odom, speed))
    s1 = float(np.interp(z1, t_odom, speed))
    assert s1 < s0, f'speed {s0:.2f} m/s at the silence, {s1:.2f} m/s at its end'
    # inside the geofence all the time (prototype hall ±100 m, geofence margin 0.5 m)
    _, xy = series(topics['/wmds/odom'], 'pose.pose.position.x', 'pose.pose.position.y')
    assert np.max(np.abs(xy)) < 99.5
    # back: the cue resumes without a step, the rest of the manoeuvre is played
    after = t > z1
    assert np.max(np.abs(a[after, 0])) == pytest.approx(3.0, abs=1e-5)
    # (the fade-in: at most 3 m/s² x the time since the last zero sample / input_fade_time
    # over the first five cycles, about 0.15 m/s²: on the samples' own stamps, since a
    # late cycle stretches the ramp's time base; a live sample is stamped with its
    # arrival, at most one 5 ms cycle before the cycle that uses it)
    first = np.abs(a[after][:5, :2]).max()
    ramp = float(t[after][4] - z1) + 0.005
    assert first <= 3.0 * ramp / params.fade_time + 1e-6, (first, ramp)
    assert ramp < 0.1  # five cycles, not a late resumption
    # and the base follows it: the commanded acceleration moves again
    t_ref, ref = series(topics['/mca/accel_ref'], 'accel.linear.x', 'accel.linear.y')
    moved = np.abs(ref[(t_ref > z1) & (t_ref < z1 + 5.0)]).max()
    quiet = np.abs(ref[(t_ref > z1 - 0.5) & (t_ref < z1)]).max()
    # the washout brakes the base during the silence (its reference is not zero); the
    # returning cue's 3 m/s² steps, scaled by k, pass the high-pass at their onset: at
    # least half of k x 3 m/s² above what the washout asked for
    assert moved - quiet > 0.5 * SCALING * 3.0, (moved, quiet)
    values = _status_values(topics, 'vehicle_input')
    assert values['live_restarts'] == '0' and int(values['live_stale_events']) >= 1
