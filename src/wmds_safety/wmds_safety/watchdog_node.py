"""The ``watchdog`` node: supervision, predictive geofence, arming, the clamp relay.

A thin ROS shell around :mod:`wmds_safety.core` (the detectors and the state
machine) and :mod:`wmds_safety.relay` (the drivers). Everything happens in one
working loop (a timer of period ``loop_period``): evaluate every detector, trip
on any finding while ARMED, feed the relay only while ARMED and healthy, publish
the state, beat. A dead or frozen watchdog stops the keep-alive, and the relay
module drops the clamps on its own time-out.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, Header
from std_srvs.srv import Trigger
from wmds_common.core.cdr import CdrError, decode_header, decode_odometry, stamp_seconds
from wmds_common.core.params import ConfigError, ParamSpec
from wmds_common.core.vehicle import CAN_SPECS
import wmds_common.node as wmds_node
from wmds_common.node import ERROR, OK, WARN, WmdsNode
import wmds_common.topics as topics
from wmds_common.topics import LATCHED_QOS

from wmds_safety import relay
from wmds_safety.core import watchdog_config
from wmds_safety.core.relay_config import RELAY_SPECS
from wmds_safety.core.state_machine import (
    EventRefusedError,
    SafetyEvent,
    SafetyMachine,
    SafetyState,
    TransitionRecord,
    Trip,
    TripCause,
)
from wmds_safety.core.supervision import OdomSample, Supervisor
from wmds_safety.core.watchdog_config import WATCHDOG_SPECS
from wmds_safety.relay import RelayDriver, RelayDriverError

__all__ = ['WatchdogNode', 'main', 'SPECS', 'STATE_PERIOD', 'GRAPH_PERIOD']

#: Every parameter of the node: its own, the relay module's, the CAN bus's.
SPECS: tuple[ParamSpec, ...] = WATCHDOG_SPECS + RELAY_SPECS + CAN_SPECS

#: Period of the regular /safety/state publication [s]: for people and the bag. It
#: is also sent at once at every transition and whenever something a reader acts on
#: changes (:meth:`WatchdogNode._state_key`), at most every STATE_MIN_INTERVAL.
STATE_PERIOD = 0.5

#: Smallest interval between two /safety/state sent on a change other than a
#: transition [s] (a check flickering every loop is not published at 100 Hz).
STATE_MIN_INTERVAL = 0.05

#: Period of the ROS-graph query for the vanished-node detector [s].
GRAPH_PERIOD = 0.2

#: Inputs are taken best-effort so that any publisher QoS matches (staleness is
#: detected by the watchdog itself). They are sampled (no callback, no wake-up per
#: message): the loop takes every message queued since its last iteration, in order,
#: so the history must hold what arrives between two iterations: the heartbeats (the
#: busiest input, seven nodes at 50 Hz, 350/s) fill 200 in 0.57 s, over 50 loop
#: periods of 10 ms, and more than a loop late by loop_overrun would have tripped
#: anyway. A history found full is counted and reported (``input_overflows``).
INPUT_DEPTH = 200
INPUT_QOS = QoSProfile(depth=INPUT_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT,
                       history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)


def _level(status: DiagnosticStatus) -> int:
    level = status.level
    return level[0] if isinstance(level, bytes | bytearray) else int(level)


class WatchdogNode(WmdsNode):
    """The safety watchdog.

    Parameters
    ----------
    see :data:`SPECS` (README.md lists each with unit, default and range):
    ``workspace_polygon``, ``stop_deceleration``, ``heartbeat_timeout``,
    ``max_speed``, ``expected_nodes``, ``detection_latency``,
    ``geofence_margin``, ``odom_timeout``, ``standstill_speed``,
    ``standstill_yaw_rate``, ``drive_status_timeout``, ``expected_inverters``,
    ``relay_status_timeout``, ``relay_feedback_grace``, ``loop_period``,
    ``loop_overrun``, ``relay_driver``, ``gpio_*``, the ``relay_*`` module
    parameters and ``can_interface``, ``can_channel``, ``can_bitrate``.

    Subscriptions
    -------------
    /wmds/heartbeat (std_msgs/Header), /diagnostics, /drive/status
    (diagnostic_msgs/DiagnosticArray), /wmds/odom (nav_msgs/Odometry): all
    sampled, taken in order at the start of each loop iteration (and of each
    arm/reset request).

    Publications
    ------------
    /safety/state (diagnostic_msgs/DiagnosticArray), /safety/relay_closed,
    /safety/stop (std_msgs/Bool, latched), /wmds/heartbeat, /diagnostics.

    Services
    --------
    /safety/arm, /safety/trip, /safety/reset (std_srvs/Trigger).

    Raises
    ------
    ConfigError
        A parameter is refused, a timing rule is broken or the relay driver
        cannot open its hardware.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('watchdog', SPECS, **kwargs)
        problems = watchdog_config.config_problems(self.params)
        if problems:
            raise ConfigError(problems)
        self.supervisor = self._make_supervisor(self.params)
        self.machine = SafetyMachine()
        self.machine.add_listener(self._on_transition)
        now = time.monotonic()
        self.state_since = now
        self.findings: list[Trip] = []
        self.relay_closed = False
        self.estop_pressed: bool | None = None
        self._t_relay_status = -math.inf
        self._published: dict[str, bool] = {}
        self._next_state = now   # checked every loop: _publish_state decides
        self._state_sent_key: tuple[Any, ...] | None = None
        self._state_sent = -math.inf
        self._state_due = -math.inf
        self._next_graph = now
        self._trip_wall_time = ''
        self._recorded: set[tuple[TripCause, str]] = set()
        self._closing = False
        self._bus_key: tuple[Any, ...] = ()
        self._next_bus_report = now
        self._state_pub = self.create_publisher(DiagnosticArray, topics.SAFETY_STATE, 10)
        self._relay_pub = self.create_publisher(Bool, topics.RELAY_CLOSED, LATCHED_QOS)
        self._stop_pub = self.create_publisher(Bool, topics.SAFETY_STOP, LATCHED_QOS)
        self._publish_flag('stop', self._stop_pub, True)
        self._publish_flag('relay_closed', self._relay_pub, False)
        loop_period = self.params['loop_period']
        try:
            self.driver: RelayDriver = relay.make_relay_driver(
                self.params['relay_driver'], self.params, slack=0.5 * loop_period)
            self.driver.open_relay()
        except (RelayDriverError, ValueError) as exc:
            raise ConfigError([f'relay_driver = {self.params["relay_driver"]!r}: {exc}']
                              ) from exc
        sampled = self.create_sampled_subscription
        self._inputs = (
            (sampled(Header, topics.HEARTBEAT, INPUT_QOS, raw=True), self._on_heartbeat),
            (sampled(DiagnosticArray, topics.DIAGNOSTICS, INPUT_QOS), self._on_diagnostics),
            (sampled(DiagnosticArray, topics.DRIVE_STATUS, INPUT_QOS), self._on_drive_status),
            (sampled(Odometry, topics.ODOM, INPUT_QOS, raw=True), self._on_odom),
        )
        self._last_take = time.monotonic()
        self._overflows = 0
        self._malformed_count = 0
        self.create_service(Trigger, topics.SRV_ARM, self._srv_arm)
        self.create_service(Trigger, topics.SRV_TRIP, self._srv_trip)
        self.create_service(Trigger, topics.SRV_RESET, self._srv_reset)
        self._timer = self.create_timer(loop_period, self._loop)
        p = self.params
        self.get_logger().info(
            f'watchdog up: relay_driver {p["relay_driver"]}, loop_period {loop_period:g} s, '
            f'heartbeat_timeout {p["heartbeat_timeout"]:g} s, expected_nodes '
            f'{list(p["expected_nodes"])}, max_speed {p["max_speed"]:g} m/s, '
            f'stop_deceleration {p["stop_deceleration"]:g} m/s², detection_latency '
            f'{p["detection_latency"]:g} s, geofence_margin {p["geofence_margin"]:g} m, '
            f'workspace_polygon {list(p["workspace_polygon"])} m')

    # ---------------------------------------------------------------- set-up

    def _make_supervisor(self, values: dict[str, Any]) -> Supervisor:
        return Supervisor(watchdog_config.make_supervision_config(values, self.get_name()),
                          watchdog_config.make_geofence(values))

    def refuse_parameter_change(self, spec: ParamSpec, value: Any) -> str:
        """Refuse safety parameters while ARMED, and any change that breaks a rule."""
        if spec.safety and self.machine.state is SafetyState.ARMED:
            return (f'{spec.name} is a safety parameter: it cannot change while the watchdog '
                    f'is ARMED (trip first, then reset at standstill)')
        problems = watchdog_config.config_problems({**self.params, spec.name: value})
        return '; '.join(problems)

    def on_parameters_changed(self, changed: dict[str, Any]) -> None:
        """Rebuild the detectors with the new limits (never while ARMED)."""
        self.supervisor = self._make_supervisor(self.params)
        self.get_logger().info(f'safety parameters changed: {changed}')

    # ---------------------------------------------------------------- inputs

    def _ros_now(self) -> float:
        return self.ros_now_ns() * 1e-9

    def _take_inputs(self) -> None:
        """Take every heartbeat, status and odometry sample that came since the last take.

        Each is handled in arrival order per topic, at its receipt time: the
        middleware's receive stamp, on the watchdog's monotonic clock through the
        ROS clock read now, and bounded to the interval since the previous take (a
        message taken now arrived within it; a step of the system clock in between
        cannot move a receipt outside it).
        """
        t = time.monotonic()
        ros_now_ns = self.ros_now_ns()
        since = max(0.0, t - self._last_take)
        self._last_take = t
        overflowed = []
        for sub, handle in self._inputs:
            before = sub.overflows
            for msg, received_ns in sub.take_all():
                age = min(max(0.0, (ros_now_ns - received_ns) * 1e-9), since)
                handle(msg, t - age, ros_now_ns * 1e-9 - age)
            if sub.overflows != before:
                overflowed.append(sub.topic)
        if overflowed:
            self._overflows += len(overflowed)
            self.health.set_value('input_overflows', self._overflows)
            self.health.warn('input_overflow', f'input history full ({INPUT_DEPTH} messages) '
                             f'on {", ".join(overflowed)}: messages may have been lost '
                             f'(the loop ran {since * 1e3:.0f} ms after the one before)')
        else:
            self.health.clear('input_overflow')

    def _on_heartbeat(self, data: bytes, t: float, ros_t: float) -> None:
        try:
            beat = decode_header(data)
        except CdrError as exc:
            self._malformed('/wmds/heartbeat', exc)
            return
        stamp = stamp_seconds(beat.stamp)
        self.supervisor.heartbeats.on_beat(beat.frame_id, t, stamp, ros_t - stamp)

    def _malformed(self, topic: str, exc: CdrError) -> None:
        """A message that does not decode: counted and reported, never used.

        A node whose heartbeats all fail to decode is then a node without a heartbeat
        (``heartbeat_lost``); odometry that fails to decode goes stale
        (``stale_state``). Either way the watchdog trips; this says why.
        """
        self._malformed_count += 1
        self.health.set_value('malformed_inputs', self._malformed_count)
        self.health.warn('malformed_input', f'{topic}: {exc}: message ignored')

    def _on_diagnostics(self, msg: DiagnosticArray, t: float, ros_t: float) -> None:
        for status in msg.status:
            self.supervisor.diagnostics.on_status(status.name, _level(status), status.message, t)

    def _on_drive_status(self, msg: DiagnosticArray, t: float, ros_t: float) -> None:
        for status in msg.status:
            self.supervisor.drive.on_status(status.name, _level(status), status.message, t)

    def _on_odom(self, data: bytes, t: float, ros_t: float) -> None:
        try:
            odom = decode_odometry(data)
        except CdrError as exc:
            self._malformed('/wmds/odom', exc)
            return
        stamp = stamp_seconds(odom.header.stamp)
        self.supervisor.odom.on_odom(OdomSample(
            t=t, stamp=stamp, delay=ros_t - stamp, x=odom.position[0], y=odom.position[1],
            yaw=odom.yaw,
            vx=odom.linear[0], vy=odom.linear[1], yaw_rate=odom.angular[2]))

    # ---------------------------------------------------------------- the working loop

    def _poll_relay(self, t: float) -> None:
        try:
            feedback = self.driver.poll()
        except RelayDriverError as exc:
            self.supervisor.relay.on_malformed(str(exc), t)
            return
        for detail in feedback.malformed:
            self.supervisor.relay.on_malformed(detail, t)
        status = feedback.status
        if status is not None and feedback.t > self._t_relay_status:
            self._t_relay_status = feedback.t
            self.supervisor.relay.on_status(status.relay_closed, status.estop_pressed,
                                            feedback.t)
        if self.driver.has_feedback:
            fresh = (status is not None
                     and t - feedback.t <= self.supervisor.relay.status_timeout)
            self.relay_closed = bool(fresh and status is not None and status.relay_closed)
            self.estop_pressed = status.estop_pressed if fresh and status is not None else None
        else:
            self.relay_closed = self.driver.feeding
            self.estop_pressed = status.estop_pressed if status is not None else None

    def _check_bus(self, t: float) -> None:
        """The relay bus's faults: bus-off trips (``can_bus_fault``), the rest is named.

        Error frames, error-passive and a full transmit queue are WARN on the
        watchdog's own /diagnostics entry with their counters (a keep-alive that
        cannot be sent trips by itself, ``relay_driver_fault``). Reported when the
        counters or the state change, else once a second.
        """
        bus = self.driver.bus_health
        if bus is None:
            return
        key = (bus.error_frames, bus.state, bus.tx_full)
        if key == self._bus_key and t < self._next_bus_report:
            return
        self._bus_key = key
        self._next_bus_report = t + 1.0
        for name, value in bus.values().items():
            self.health.set_value(name, value)
        fault = ''
        for finding in bus.findings(t, self.driver.keepalive_period):
            if finding.level >= 2:
                fault = finding.message
            elif finding.level == 1:
                self.health.warn(finding.key, finding.message)
            else:
                self.health.clear(finding.key)
        self.supervisor.relay.on_bus_fault(fault)

    def _update_graph(self) -> None:
        infos = self.get_publishers_info_by_topic(topics.HEARTBEAT)
        self.supervisor.heartbeats.set_graph(info.node_name for info in infos)

    def _loop(self) -> None:
        t = time.monotonic()
        self.supervisor.loop.on_tick(t)
        self._take_inputs()
        self._poll_relay(t)
        self._check_bus(t)
        if t >= self._next_graph:
            self._next_graph = t + GRAPH_PERIOD
            self._update_graph()
        self.findings = self.supervisor.evaluate(t, self.machine.state, self.state_since)
        if self.machine.state is SafetyState.ARMED:
            if self.findings:
                self._trip(self.findings, SafetyEvent.FAULT, t)
            else:
                try:
                    self.driver.keep_alive(t)
                except RelayDriverError as exc:
                    self._trip([Trip(TripCause.RELAY_FAULT, str(exc), self.driver.name, t)],
                               SafetyEvent.FAULT, t)
        elif self.machine.state is SafetyState.TRIPPED:
            for finding in self.findings:
                key = (finding.cause, finding.node)
                if key not in self._recorded:
                    self._recorded.add(key)
                    self.machine.send(SafetyEvent.FAULT, trip=finding, t=t)
        if self.machine.state is not SafetyState.TRIPPED:
            self.health.clear('tripped')
        self._publish_outputs(t)
        if t >= self._next_state:
            self._publish_state(t)
        self.health.beat()

    def _trip(self, trips: list[Trip], event: SafetyEvent, t: float) -> None:
        self.machine.send(event, trip=trips[0], t=t)
        for later in trips[1:]:
            self.machine.send(SafetyEvent.FAULT, trip=later, t=t)

    def _on_transition(self, record: TransitionRecord) -> None:
        if not record.changed or self._closing:
            return
        t = time.monotonic()
        self.state_since = t
        if record.target is SafetyState.TRIPPED:
            try:
                self.driver.open_relay()
            except RelayDriverError as exc:
                self.health.fault('relay', f'open command failed: {exc} (the module opens on '
                                  f'its time-out)')
            self._trip_wall_time = f'{self._ros_now():.6f}'
            self._recorded = set()
            if record.trip is not None:
                self._recorded.add((record.trip.cause, record.trip.node))
            trip = record.trip
            text = trip.describe() if trip is not None else 'unknown cause'
            self.get_logger().error(f'TRIPPED from {record.source.value}: {text}')
            self.health.warn('tripped', f'tripped: {text}')
        elif record.target is SafetyState.ARMED:
            self.get_logger().info('ARMED')
        elif record.target is SafetyState.DISARMED:
            self.get_logger().info(f'DISARMED (reset from {record.source.value})')
        self._publish_outputs(t)
        self._publish_state(t)

    # ---------------------------------------------------------------- outputs

    def _publish_flag(self, key: str, pub: Any, value: bool) -> None:
        if self._published.get(key) is not value:
            self._published[key] = value
            pub.publish(Bool(data=value))

    def _publish_outputs(self, t: float) -> None:
        if not self.driver.has_feedback:
            self.relay_closed = self.driver.feeding
        armed_and_closed = self.machine.state is SafetyState.ARMED and self.relay_closed
        self._publish_flag('stop', self._stop_pub, not armed_and_closed)
        self._publish_flag('relay_closed', self._relay_pub, self.relay_closed)

    def ready(self) -> bool:
        """True when an arm request would succeed now."""
        return self.machine.state is SafetyState.DISARMED and not self.findings

    def _state_key(self) -> tuple[Any, ...]:
        """What a reader of /safety/state acts on; a change is published at once.

        The state, readiness, relay, e-stop, the trip causes and which checks fail
        (their causes and nodes, not their texts, which carry live figures).
        """
        trip = self.machine.trip
        return (self.machine.state, self.ready(), self.relay_closed, self.estop_pressed,
                None if trip is None else (trip.cause, trip.node),
                len(self.machine.later_trips),
                tuple((f.cause, f.node) for f in self.findings))

    def _publish_state(self, t: float) -> None:
        """Publish /safety/state every STATE_PERIOD and at once on a change.

        A transition (the state is part of the key) goes out at once, another
        change of :meth:`_state_key` at most every STATE_MIN_INTERVAL.

        Called by every loop iteration (``_next_state`` is never put ahead of now)
        and by every transition.
        """
        key = self._state_key()
        sent = self._state_sent_key
        if t < self._state_due and sent is not None:
            if key == sent:
                return
            if key[0] is sent[0] and t - self._state_sent < STATE_MIN_INTERVAL:
                return   # not a transition: sent once the minimum interval has passed
        self._state_sent_key = key
        self._state_sent = t
        self._state_due = t + STATE_PERIOD
        state = self.machine.state
        trip = self.machine.trip
        values: dict[str, str] = {
            'state': state.value,
            'ready': 'true' if self.ready() else 'false',
            'relay_closed': 'true' if self.relay_closed else 'false',
            'estop_pressed': {None: 'unknown', True: 'true', False: 'false'}[self.estop_pressed],
            'relay_driver': self.driver.name,
            'keepalives_sent': str(self.driver.sent),
            'checks': ' | '.join(f.describe() for f in self.findings) or 'all passing',
            'trip_cause': trip.cause.value if trip is not None else '',
            'trip_node': trip.node if trip is not None else '',
            'trip_detail': trip.detail if trip is not None else '',
            'trip_message': trip.describe() if trip is not None else '',
            'trip_stamp': self._trip_wall_time if trip is not None else '',
            'later_causes': ' | '.join(x.describe() for x in self.machine.later_trips),
        }
        fence = self.supervisor.odom.last_fence
        odom = self.supervisor.odom.last
        values['geofence_margin'] = f'{fence.clearance:.3f}' if fence is not None else 'unknown'
        values['stopping_distance'] = (f'{fence.stopping_distance:.3f}' if fence is not None
                                       else 'unknown')
        values['speed'] = f'{odom.speed:.3f}' if odom is not None else 'unknown'
        values['odom_age'] = (f'{self.supervisor.odom.age(t):.3f}' if odom is not None
                              else 'missing')
        for node, age in self.supervisor.heartbeats.ages(t).items():
            values[f'heartbeat_age/{node}'] = 'missing' if math.isinf(age) else f'{age:.3f}'
        values['loop_overruns'] = str(self.supervisor.loop.overruns)
        values['loop_worst_interval'] = f'{self.supervisor.loop.worst:.4f}'
        if state is SafetyState.TRIPPED:
            level, message = ERROR, f'TRIPPED: {values["trip_message"]}'
        elif state is SafetyState.ARMED:
            level, message = OK, 'ARMED' if self.relay_closed else 'ARMED (relay closing)'
        else:
            level = WARN
            message = 'DISARMED: ready to arm' if self.ready() else (
                f'DISARMED: not ready: {values["checks"]}')
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [DiagnosticStatus(
            level=bytes([level]), name=self.get_name(), message=message, hardware_id='safety',
            values=[KeyValue(key=k, value=v) for k, v in values.items()])]
        self._state_pub.publish(msg)

    # ---------------------------------------------------------------- services

    def _srv_arm(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        return self._checked_transition(SafetyEvent.ARM, 'arm', 'ARMED', response)

    def _checked_transition(self, event: SafetyEvent, verb: str, reached: str,
                            response: Trigger.Response) -> Trigger.Response:
        """Send ``event`` with the supervisor's readiness; refusals go to the response."""
        self._take_inputs()
        t = time.monotonic()
        findings = self.supervisor.evaluate(t, self.machine.state, self.state_since)
        self.findings = findings
        try:
            self.machine.send(event, self.supervisor.readiness(findings, t), t=t)
        except EventRefusedError as exc:
            response.success = False
            response.message = f'{verb} refused: {exc}'
            self.get_logger().warning(response.message)
            return response
        response.success = True
        response.message = reached
        return response

    def _srv_trip(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        t = time.monotonic()
        already = self.machine.state is SafetyState.TRIPPED
        trip = Trip(TripCause.MANUAL, 'requested on /safety/trip', '', t)
        self.machine.send(SafetyEvent.TRIP, trip=trip, t=t)
        response.success = True
        latched = self.machine.trip.describe() if self.machine.trip is not None else ''
        response.message = (f'already TRIPPED ({latched})' if already else 'TRIPPED: manual trip')
        return response

    def _srv_reset(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        return self._checked_transition(SafetyEvent.RESET, 'reset', 'DISARMED', response)

    # ---------------------------------------------------------------- shutdown

    def close(self) -> None:
        """Open the relay and stop the keep-alive (SIGINT/SIGTERM, crash)."""
        self._closing = True  # ROS may be down: no publication from the listener
        try:
            if self.machine.state is not SafetyState.TRIPPED:
                self.machine.send(SafetyEvent.TRIP, trip=Trip(
                    TripCause.SHUTDOWN, 'the watchdog stops', '', time.monotonic()))
        except Exception as exc:  # noqa: BLE001 - the relay must open whatever happens
            self.get_logger().error(f'trip at shutdown failed: {exc}')
        finally:
            self.driver.shutdown()
            print('[watchdog] relay opened, keep-alive stopped', flush=True)


def main(args: list[str] | None = None) -> None:
    """Run the watchdog until SIGINT/SIGTERM."""
    sys.exit(wmds_node.run_node(WatchdogNode, args, name='watchdog'))


if __name__ == '__main__':
    main()
