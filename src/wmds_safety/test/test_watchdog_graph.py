"""The watchdog with the real nodes: the plant (relay module, inverters, base) and others.

Each test starts the real processes it needs over DDS and one wmds_multicast bus;
the plant emulates the relay module and the brake, so "the relay opens" is read
from the plant's own status (/diagnostics values) and from /safety/relay_closed.
The probe supplies only test inputs (a /motion_control/wheel_cmd stream where
the motion control is not part of the test, a NaN sample). Timeouts are raised
(:data:`wmds_safety.testing.TOLERANT`, the nodes' own stream time-outs) so that a
loaded machine does not trip the graph on jitter; the timing figures are in the
benchmark (``python -m wmds_safety.trip_bench``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import math
import signal
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from wmds_common.core.profiles import resolve_profile
from wmds_common.process import NodeProcess
from wmds_common.testing import Probe
from wmds_common.topics import (
    DIAGNOSTICS,
    DRIVE_STATUS,
    LATCHED_QOS,
    ODOM,
    RELAY_CLOSED,
    SAFETY_STATE,
    SAFETY_STOP,
    VEHICLE_IMU,
)
from wmds_safety.testing import GraphFeeder, state_values, TOLERANT

pytestmark = [pytest.mark.graph, pytest.mark.slow]

PROFILE = resolve_profile('prototype')
#: How long the watchdog must have been ready, without a break, before a test arms it [s]
#: (as wmds_bringup.graph.READY_SETTLE for wmds run).
READY_SETTLE = 1.0
#: Module time-out of plant and watchdog alike (the plant emulates the module).
RELAY_TIMEOUT_MS = 200.0
#: Stream time-outs of the other nodes, raised for a loaded test machine.
NODE_OVERRIDES: dict[str, dict[str, Any]] = {
    'plant': {'relay_timeout_ms': RELAY_TIMEOUT_MS},
    'can_bridge': {'cmd_timeout': 1.0, 'reply_timeout': 1.0, 'startup_grace': 5.0,
                   'inverter_can_timeout_ms': 1000, 'enable_reply_timeout': 1.0,
                   'enable_confirm_timeout': 1.0},
    'mca': {'odom_timeout': 1.0, 'input_max_age': 1.0},
    'motion_control': {'state_timeout': 1.0},
    'vehicle_input': {'autostart': False},
    'recorder': {},
}
PACKAGES = {'plant': 'wmds_sim', 'can_bridge': 'wmds_drive_can', 'mca': 'wmds_mca',
            'vehicle_input': 'wmds_mca', 'motion_control': 'wmds_motion_control',
            'recorder': 'wmds_bringup'}


class Graph:
    """Real node processes, a watchdog, and a probe watching them."""

    def __init__(self, probe: Probe, env: dict[str, str], channel: str,
                 tmp: Any) -> None:
        self.probe = probe
        self.env = env
        self.channel = channel
        self.tmp = tmp
        self.procs: dict[str, NodeProcess] = {}
        self.feeder = GraphFeeder(probe, ())
        self.feeder.update(odom_on=False)
        self.states = probe.subscribe(SAFETY_STATE, DiagnosticArray)
        self.stops = probe.subscribe(SAFETY_STOP, Bool, LATCHED_QOS)
        self.relay_closed = probe.subscribe(RELAY_CLOSED, Bool, LATCHED_QOS)
        self.diagnostics = probe.subscribe(DIAGNOSTICS, DiagnosticArray, 100)
        self.odom = probe.subscribe(ODOM, Odometry)
        probe.subscribe(DRIVE_STATUS, DiagnosticArray)

    def start(self, nodes: list[str], **watchdog: Any) -> None:
        """Start the plant first and the rest once it beats (as ``wmds run`` does).

        The bridge's start-up writes and cyclic read requests must reach emulated
        inverters that are already on the bus.
        """
        from std_msgs.msg import Header
        from wmds_common.topics import HEARTBEAT
        beats = self.probe.subscribe(HEARTBEAT, Header)
        ordered = sorted(nodes, key=lambda n: n != 'plant')
        for node in ordered:
            overrides = {'can_channel': self.channel, **NODE_OVERRIDES[node]}
            if node == 'recorder':
                overrides['path'] = str(self.tmp / 'session.mcap')
            self.procs[node] = NodeProcess(PACKAGES[node], node, [PROFILE], overrides,
                                           env=self.env).start()
            if node == 'plant':
                assert self.probe.wait_for(
                    lambda: any(b.frame_id == 'plant' for b in list(beats)), 60.0), (
                        'the plant does not beat')
        params = {'can_channel': self.channel, 'expected_nodes': nodes, **TOLERANT,
                  'relay_timeout_ms': RELAY_TIMEOUT_MS, 'loop_overrun': 0.15}
        params.update(watchdog)
        self.procs['watchdog'] = NodeProcess('wmds_safety', 'watchdog', [PROFILE], params,
                                             env=self.env).start()

    def restart(self, node: str) -> None:
        self.procs[node].stop()
        overrides = {'can_channel': self.channel, **NODE_OVERRIDES[node]}
        self.procs[node] = NodeProcess(PACKAGES[node], node, [PROFILE], overrides,
                                       env=self.env).start()

    def state(self) -> dict[str, str]:
        msgs = self.probe.messages(SAFETY_STATE)
        return state_values(msgs[-1]) if msgs else {}

    def wait_state(self, condition: Callable[[dict[str, str]], bool],
                   timeout: float = 30.0) -> dict[str, str]:
        found = self.probe.wait_for(lambda: (s := self.state()) and condition(s) and s, timeout)
        assert found, f'condition not met; last /safety/state: {self.state()}'
        return found

    def plant_status(self) -> dict[str, str]:
        for msg in reversed(self.probe.messages(DIAGNOSTICS)):
            for status in msg.status:
                if status.name == 'plant':
                    return {kv.key: kv.value for kv in status.values}
        return {}

    def call(self, name: str) -> Any:
        return self.probe.call(Trigger, name, timeout=20.0)

    def drive_enabled(self) -> bool:
        """Every inverter 'enabled' in the latest /drive/status of the bridge."""
        msgs = self.probe.messages(DRIVE_STATUS)
        return bool(msgs) and bool(msgs[-1].status) and all(
            {kv.key: kv.value for kv in st.values}.get('enabled') == 'true'
            for st in msgs[-1].status)

    def arm(self, timeout: float = 90.0, settle: float = 0.5) -> None:
        """Arm; with a bridge, until it says every inverter enabled; then ``settle`` s more.

        The bridge's status says enabled once the inverters confirmed the enable, so
        its enable_confirm_timeout can no longer trip the session after it. A loaded
        machine may flicker a check or fail the bridge's enable sequence: such an
        attempt is reset and repeated until ``timeout``; what happened is kept for
        the failure message.
        """
        deadline = time.monotonic() + timeout
        attempts: list[str] = []
        ready_since: float | None = None
        while time.monotonic() < deadline:
            s = self.state()
            if s.get('state') == 'TRIPPED':
                self.call('/safety/reset')
                ready_since = None
                time.sleep(0.5)
                continue
            if s.get('ready') != 'true':
                ready_since = None
                time.sleep(0.1)
                continue
            # ready for READY_SETTLE without a break, as wmds run arms: a node's first
            # ERROR (mca: no /wmds/odom yet) may reach the watchdog just after it was ready
            ready_since = time.monotonic() if ready_since is None else ready_since
            if time.monotonic() - ready_since < READY_SETTLE:
                time.sleep(0.1)
                continue
            ready_since = None
            response = self.call('/safety/arm')
            if not response.success:
                attempts.append(response.message)
                time.sleep(0.5)
                continue
            enabled = 'can_bridge' not in self.procs or self.probe.wait_for(
                self.drive_enabled, 3.0 * NODE_OVERRIDES['can_bridge']['enable_confirm_timeout'])
            time.sleep(settle)
            s = self.state()
            if not enabled:
                attempts.append(f'{s["state"]}: the bridge did not say every inverter enabled')
                continue
            if s['state'] == 'ARMED' and s['relay_closed'] == 'true':
                assert self.probe.wait_latest(self.stops, lambda m: m.data is False, 10.0)
                return
            attempts.append(f'{s["state"]}: {s["trip_message"]}')
        pytest.fail(f'not armed within {timeout} s: ' + ' | '.join(attempts[-5:])
                    + f'; last checks: {self.state().get("checks")}')

    def assert_tripped(self, causes: tuple[str, ...], text: str = '') -> dict[str, str]:
        s = self.wait_state(lambda s: s['state'] == 'TRIPPED')
        assert s['trip_cause'] in causes, s
        assert text in s['trip_message'], s
        assert self.probe.wait_latest(self.stops, lambda m: m.data is True, 10.0)
        assert self.probe.wait_latest(self.relay_closed, lambda m: m.data is False, 10.0)
        assert self.probe.wait_for(lambda: self.plant_status().get('relay_closed') == 'False',
                                   10.0), self.plant_status()
        return s

    def set_param(self, node: str, name: str, value: ParameterValue) -> Any:
        request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
        [result] = self.probe.call(SetParameters, f'/{node}/set_parameters', request,
                                   timeout=20.0).results
        return result

    def close(self) -> None:
        for proc in reversed(list(self.procs.values())):
            proc.stop()
        self.feeder.close()


@pytest.fixture
def graph(probe: Probe, graph_env: dict[str, str], can_channel: str, tmp_path: Any
          ) -> Iterator[Graph]:
    g = Graph(probe, graph_env, can_channel, tmp_path)
    try:
        yield g
    finally:
        g.close()


def _drive(graph: Graph, nodes: tuple[str, ...] = ('plant', 'can_bridge')) -> None:
    """Plant (and bridge, fed a zero-torque wheel_cmd stream by the probe); armed."""
    if 'can_bridge' in nodes:
        graph.feeder.update(wheel_torque=0.0)
    graph.start(list(nodes))
    graph.arm()
    assert graph.probe.wait_for(lambda: graph.plant_status().get('relay_closed') == 'True',
                                10.0), (graph.plant_status(), graph.state())


# ---------------------------------------------------------------- plant and bridge

def test_inverter_error_bit(graph: Graph) -> None:
    _drive(graph)
    bits = ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY,
                          integer_array_value=[0, 1 << 9, 0, 0, 0, 0])  # traction_2 peak current
    result = graph.set_param('plant', 'inject_error_bits', bits)
    assert result.successful, result.reason
    s = graph.assert_tripped(('inverter_fault', 'diagnostics_error'), 'traction_2')
    assert 'can_bridge' in s['trip_message']


def test_inverter_gone_silent(graph: Graph) -> None:
    _drive(graph)
    silent = ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY,
                            bool_array_value=[False, False, False, True, False, False])
    result = graph.set_param('plant', 'silent_inverters', silent)
    assert result.successful, result.reason
    graph.assert_tripped(('inverter_fault', 'diagnostics_error'), 'steer_1')


def test_bus_off_trips_naming_it(graph: Graph) -> None:
    # The plant shorts its bus: every node's controller reports bus-off (an error frame),
    # the emulated devices fall silent. The watchdog's own bus trips it (the bridge's
    # report of the same is its own test, test_can_bridge_node.py).
    _drive(graph, ('plant',))
    result = graph.set_param('plant', 'bus_off',
                             ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True))
    assert result.successful, result.reason
    s = graph.assert_tripped(('can_bus_fault',), 'CAN bus-off on wmds_multicast')
    assert s['trip_node'] == 'CAN bus', s


def test_error_frames_are_named_without_a_trip(graph: Graph) -> None:
    _drive(graph)
    for _ in range(3):
        result = graph.set_param('plant', 'inject_error_frame',
                                 ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                string_value='bus_error'))
        assert result.successful, result.reason

    def named(node: str) -> bool:
        return any(st.name == node and st.level == b'\x01' and '3 CAN error frames' in st.message
                   for m in graph.probe.messages(DIAGNOSTICS) for st in m.status)

    assert graph.probe.wait_for(lambda: named('watchdog') and named('can_bridge'), 10.0)
    assert graph.state()['state'] == 'ARMED', graph.state()


def test_silent_relay_module_trips_missing_status(graph: Graph) -> None:
    _drive(graph, ('plant',))
    result = graph.set_param('plant', 'silent_relay_module',
                             ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True))
    assert result.successful, result.reason
    graph.assert_tripped(('missing_status', 'relay_feedback_mismatch'), 'relay module')


def test_emergency_stop_input_of_the_module(graph: Graph) -> None:
    _drive(graph, ('plant',))
    response = graph.probe.call(SetBool, '/plant/press_estop', SetBool.Request(data=True),
                                timeout=20.0)
    assert response.success, response.message
    graph.assert_tripped(('emergency_stop',), 'emergency-stop input')
    assert graph.plant_status().get('estop_pressed') == 'True'


@pytest.mark.parametrize('sig', [signal.SIGKILL, signal.SIGSTOP])
@pytest.mark.parametrize('victim', ['plant', 'can_bridge'])
def test_plant_or_bridge_killed_or_frozen(graph: Graph, victim: str, sig: int) -> None:
    _drive(graph, ('plant',) if victim == 'plant' else ('plant', 'can_bridge'))
    graph.procs[victim].signal(sig)
    s = graph.wait_state(lambda s: s['state'] == 'TRIPPED')
    # The plant is also the relay module and the odometry: its status or its odometry
    # may be found missing first (missing_status, stale_state; seen once in CI, when
    # the watchdog's loop came late and found every one of them run out at once).
    # Whatever came first, the lost heartbeat must be named (below).
    first = ('heartbeat_lost', 'missing_status') + (('stale_state',) if victim == 'plant'
                                                    else ())
    assert s['trip_cause'] in first, s
    graph.wait_state(lambda s: f'heartbeat lost: {victim}' in s['trip_message']
                     + s['later_causes'])
    assert graph.probe.wait_latest(graph.stops, lambda m: m.data is True, 10.0)
    if sig == signal.SIGSTOP:
        graph.procs[victim].signal(signal.SIGCONT)
    if victim != 'plant':  # a dead plant cannot report its relay; a live one must
        assert graph.probe.wait_for(
            lambda: graph.plant_status().get('relay_closed') == 'False', 10.0)


@pytest.mark.parametrize('moving', [False, True])
def test_watchdog_killed_the_module_drops_and_the_plant_brakes(
        graph: Graph, moving: bool) -> None:
    _drive(graph, ('plant', 'can_bridge') if moving else ('plant',))
    if moving:
        graph.feeder.update(wheel_torque=150.0)  # the base rolls forward
        assert graph.probe.wait_for(
            lambda: float(graph.plant_status().get('speed_mps', 0)) > 0.3, 30.0), (
                graph.plant_status(), graph.state())
    graph.procs['watchdog'].signal(signal.SIGKILL)
    status = graph.probe.wait_for(
        lambda: (p := graph.plant_status()).get('relay_closed') == 'False' and p, 10.0)
    assert status, graph.plant_status()
    assert 'no valid keep-alive' in status['relay_open_reason'], status
    at_rest = graph.probe.wait_for(
        lambda: (p := graph.plant_status()).get('base_at_rest_on_pads') == 'True' and p, 20.0)
    assert at_rest and at_rest['brake_state'] == 'pads_down', graph.plant_status()


def test_geofence_approach_at_speed_the_base_stops_inside(graph: Graph) -> None:
    half = 3.0  # a 6 m square around the start
    polygon = [-half, -half, half, -half, half, half, -half, half]
    graph.feeder.update(wheel_torque=0.0)
    graph.start(['plant', 'can_bridge'], workspace_polygon=polygon)
    graph.arm()
    graph.feeder.update(wheel_torque=400.0)  # accelerate straight ahead (steer 0)
    s = graph.assert_tripped(('geofence',), 'predicted stop')
    graph.feeder.update(wheel_torque=0.0)
    at_rest = graph.probe.wait_for(
        lambda: graph.plant_status().get('base_at_rest_on_pads') == 'True', 30.0)
    assert at_rest, graph.plant_status()
    time.sleep(0.3)
    last = graph.probe.messages(ODOM)[-1].pose.pose.position
    speeds = [math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y)
              for m in graph.probe.messages(ODOM)]
    assert max(speeds) > 1.0, f'the approach was too slow to test: {max(speeds):.2f} m/s'
    assert abs(last.x) < half and abs(last.y) < half, (last.x, last.y, s)


# ---------------------------------------------------------------- the chain

def test_nan_input_trips_through_the_mca(graph: Graph) -> None:
    graph.start(['plant', 'mca', 'vehicle_input'])
    graph.arm()
    pub = graph.probe.publisher(VEHICLE_IMU, Imu)
    msg = Imu()
    msg.header.stamp = graph.probe.node.get_clock().now().to_msg()
    msg.header.frame_id = 'vehicle'
    msg.linear_acceleration.x = math.nan
    msg.orientation_covariance[0] = -1.0
    for _ in range(5):
        pub.publish(msg)
        time.sleep(0.02)
    s = graph.assert_tripped(('diagnostics_error',))
    assert s['trip_node'] == 'mca', s


@pytest.mark.parametrize('victim', ['vehicle_input', 'mca', 'motion_control', 'recorder'])
def test_chain_node_frozen_then_killed(graph: Graph, victim: str) -> None:
    """A chain node frozen, then killed: each trips the watchdog on its heartbeat.

    Frozen (SIGSTOP): a trip; running again (SIGCONT), the graph re-arms; killed
    (SIGKILL): a trip again. One graph for both, as on the prototype.
    """
    graph.start(['plant', 'can_bridge', 'motion_control', 'mca', 'vehicle_input', 'recorder'])
    for sig in (signal.SIGSTOP, signal.SIGKILL):
        graph.arm()
        graph.procs[victim].signal(sig)
        graph.wait_state(lambda s: s['state'] == 'TRIPPED')
        # the victim's heartbeat, unless a neighbour reported its silence first
        s = graph.wait_state(lambda s: f'heartbeat lost: {victim}' in s['trip_message']
                             + s['later_causes'])
        assert graph.probe.wait_latest(graph.stops, lambda m: m.data is True, 10.0), sig
        assert graph.probe.wait_for(
            lambda: graph.plant_status().get('relay_closed') == 'False', 10.0), (sig, s)
        if sig == signal.SIGSTOP:
            graph.procs[victim].signal(signal.SIGCONT)
