"""``wmds bench`` end to end: a short run of the whole graph, the floor and the CAN reader.

Not a timed assert: the figures are whatever this machine gives. The test proves
that each figure is measured, from its own source, and that they agree with each
other and with the profile: a lost CAN record, a floor that never ran or a
missing key of cli.md fails it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from wmds_bringup.graph_testing import NODES, run_wmds
from wmds_common.core.profiles import load_profile
from wmds_common.testing import graph_env, unique_domain_id
from wmds_mca.core.mpc import MpcParams

#: cli.md's ``--json`` keys of ``wmds bench``.
CLI_KEYS = ('latency_input_to_can_p50_ms', 'latency_input_to_can_p99_ms',
            'latency_input_to_can_max_ms', 'floor_p50_ms', 'floor_p99_ms', 'missed_cycles',
            'can_frames_per_s', 'can_bus_load_pct', 'recorder_dropped',
            'offline_speed_x_realtime')


#: Supervision time-outs x this. The subject is the bench's plumbing, not the machine: the
#: bench runs the floor and the CAN reader at the chain's priority beside the graph, and
#: on a 2-vCPU VM whose host was busy that real-time load outgrew the CPUs; the chain's
#: stream queues (0.5 s deep at 200 Hz) filled, and a sample 500 ms old at the bridge
#: (cmd_timeout x 10) tripped one clean-clone run's 5 s bench. At x 20 (1 s, twice the
#: queue; the relay module's 1000 ms bound allows no more) only a frozen process trips it.
TIMEOUT_FACTOR = 20.0


@pytest.mark.timeout(600)
def test_a_short_bench_measures_every_figure_from_its_own_source(tmp_path: Path) -> None:
    out = tmp_path / 'bench.json'
    code, text = run_wmds(['bench', '--rate', '200', '--duration', '5', '--floor-duration', '5',
                           '--no-trips',
                           '--timeout-factor', f'{TIMEOUT_FACTOR:g}', '--json', str(out)],
                          graph_env(unique_domain_id()), timeout=540)
    assert code == 0, text[-3000:]
    result = json.loads(out.read_text())
    missing = [k for k in CLI_KEYS if k not in result]
    assert not missing, f'cli.md keys missing: {missing}\n{text[-2000:]}'
    assert result['supervision_timeout_factor'] == TIMEOUT_FACTOR
    # the host's speed beside the CPU figures, before and after the sessions
    assert all(result['machine'][f'host_loop_s_{k}'] > 0.0 for k in ('before', 'after'))
    assert 'host speed: 10^6 s += i*i in' in text, text[-2000:]
    figures = result['rates']['200']
    # measured from 2 s after the start for the 5 s asked for (the session's duration
    # counts from the window's opening): at least 5 s (no trip); longer when the runner,
    # time-shared beside real-time nodes on a loaded machine, gets the CPU late (14.7 s
    # once at load average 11). Both windows on the monotonic clock.
    assert figures['window_s'] >= 5.0
    # the CAN reader's record: six inverters get a setpoint at least at min_rate
    bridge = load_profile('prototype').for_node('can_bridge')
    assert figures['can_frames_per_s'] > 0.8 * len(bridge['inverter_rx_ids']) * bridge[
        'min_rate']
    assert 0.0 < figures['can_bus_load_pct'] < 100.0
    assert 0 <= figures['missed_cycles_in_platform_stalls'] <= figures['missed_cycles']
    # the floor ran in its own phase, and its own cycle was counted
    assert figures['floor_window_s'] >= 5.0
    assert 0.0 < figures['floor_p50_ms'] <= figures['floor_p99_ms'] <= figures['floor_max_ms']
    assert 0 <= figures['floor_missed_cycles_in_platform_stalls'] <= figures[
        'floor_missed_cycles']
    lat = [figures[f'latency_input_to_can_{k}_ms'] for k in ('p50', 'p99', 'max')]
    assert 0.0 < lat[0] <= lat[1] <= lat[2]
    assert figures['platform_stall_threshold_ms'] == pytest.approx(2.5)
    assert set(figures['cpu_percent']) == set(NODES)
    assert all(v > 0.0 for v in figures['cpu_percent'].values()), figures['cpu_percent']
    assert figures['cpu_cores_total'] == pytest.approx(
        sum(figures['cpu_percent'].values()) / 100.0)
    # user + system from the same samples; the switches of every node's threads
    assert figures['cpu_cores_total'] == pytest.approx(
        figures['cpu_user_cores'] + figures['cpu_system_cores'])
    assert figures['cpu_user_cores'] > 0.0 and figures['cpu_system_cores'] >= 0.0
    per_node = figures['cpu_per_node']
    assert figures['context_switches_per_s'] == pytest.approx(sum(
        v['voluntary_switches_per_s'] + v['involuntary_switches_per_s']
        for v in per_node.values()))
    # each node wakes at least once per input period it works on (200 Hz chain)
    assert per_node['motion_control']['voluntary_switches_per_s'] > 100.0
    assert figures['recorder_dropped'] == 0
    # the offline speed over the analysis' own time, a part of the process's wall time the
    # bench measured: at least duration / that wall time, whatever this machine's speed
    assert result['offline_speed_x_realtime'] >= (result['offline_duration_s']
                                                  / result['offline_wall_s'])
    assert result['offline_duration_s'] > 0.0
    # the cores' step costs were measured (their speed is the bench's figure, not a test's)
    assert result['plant_step_us'] > 0.0 and result['plant_step_budget_us'] == 1000.0
    assert 0.0 < result['mpc_solve_ms_p50'] <= result['mpc_solve_ms_p99'] <= result[
        'mpc_solve_ms_max']
    mpc = MpcParams.from_params({**load_profile('prototype').for_node('mca'),
                                 'algorithm': 'mpc'})
    assert result['mpc_solves'] > 0
    assert result['mpc_solve_period_ms'] == pytest.approx(1e3 * mpc.solve_every * mpc.mca.dt)
