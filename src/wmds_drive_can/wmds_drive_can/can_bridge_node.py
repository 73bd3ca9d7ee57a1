"""Node ``can_bridge``: the motion control's commands onto the BAMOCAR-D3 bus and back.

Parameters
----------
VEHICLE_SPECS, CAN_SPECS, INVERTER_SPECS (the profile's ``/**`` section) and the
bridge's own table :data:`wmds_drive_can.core.bridge_config.BRIDGE_SPECS` (README.md).

Subscriptions
-------------
/motion_control/wheel_cmd : sensor_msgs/JointState (STREAM_QOS), taken as bytes and
    decoded by :class:`wmds_common.core.cdr.JointStateDecoder`
/safety/stop : std_msgs/Bool (LATCHED_QOS); true until the first message

Publications
------------
/drive/joint_states : sensor_msgs/JointState, the six joints as measured, at most
    ``joint_state_rate`` (every fourth cycle at 200 Hz), published as bytes
    (:class:`wmds_common.core.cdr.JointStateEncoder`)
/drive/status : diagnostic_msgs/DiagnosticArray, one status per inverter, at
    ``status_rate`` and at once when a level, an enabled flag or the error or
    warning bits of an inverter change (:func:`~wmds_drive_can.core.health.status_key`)
/diagnostics, /wmds/heartbeat : the node's health (wmds_common.node.Health)
"""

from __future__ import annotations

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from wmds_common.canbus import describe_bus
from wmds_common.core.cdr import CdrError, JointStateDecoder, JointStateEncoder
from wmds_common.core.cdr import stamp_seconds as cdr_stamp_seconds
from wmds_common.core.params import ConfigError
from wmds_common.core.vehicle import CAN_SPECS, VEHICLE_SPECS
from wmds_common.node import run_node, WmdsNode
from wmds_common.topics import (
    DRIVE_JOINT_STATES,
    DRIVE_STATUS,
    FRAME_BASE,
    LATCHED_QOS,
    SAFETY_STOP,
    STREAM_QOS,
    WHEEL_CMD,
    WHEEL_JOINTS,
)

from .canlink import CanLink
from .core.bridge_config import BRIDGE_SPECS, BridgeConfig
from .core.drive import DriveController, Phase
from .core.feedback import FeedbackStore, FrameKind, joint_state
from .core.health import assess, LEVEL_ERROR, status_key
from .core.inverter_config import INVERTER_SPECS
from .core.latency import LatencyStats
from .core.wheel_cmd import BadCommandError, parse_wheel_cmd

NODE_NAME = 'can_bridge'

#: Smallest interval between two /drive/status sent on a change [s]: a flag that
#: flickers every reply (50 Hz per inverter) is not published at 300 Hz.
STATUS_MIN_INTERVAL = 0.02


class CanBridgeNode(WmdsNode):
    """The bridge between /motion_control/wheel_cmd and the six inverters.

    Working loop (:meth:`_cycle`: start-up writes, enable/disable sequence,
    setpoints, /drive/joint_states, /drive/status, heartbeat): run by every
    wheel_cmd, which sends the six setpoints at once, and by the gap timer, which
    fires only when no wheel_cmd came for ``1/min_rate`` (each wheel_cmd restarts
    it): the setpoints go out at least at ``min_rate`` with one wake-up per
    cycle. The cycle does the CAN I/O itself (:class:`CanLink`, no threads): it
    first takes every frame waiting on the bus, then sends.
    """

    def __init__(self) -> None:
        super().__init__(NODE_NAME, VEHICLE_SPECS + CAN_SPECS + INVERTER_SPECS + BRIDGE_SPECS)
        self.cfg = BridgeConfig.from_params(self.params, 'the parameter file (--params-file)')
        self._store = FeedbackStore(self.cfg.inverters)
        self._t0 = time.monotonic()
        self.controller = DriveController(self.cfg, self._t0)
        self._stop = True
        self._stop_received = False
        self._latency = LatencyStats(self.params['latency_window'])
        self._bad_cmds = 0
        self._stale_cmds = 0
        self._cmds = 0
        self._last_stamp = -math.inf
        self._events_logged = 0
        self._link_was_down = False   # the bus failed since the last start-up writes
        self.link = CanLink(self.params, [inv.tx_id for inv in self.cfg.inverters.inverters],
                            self._store.handle, self._ros_now, self.params['bus_retry_min'],
                            self.params['bus_retry_max'])
        self.get_logger().info(
            f'CAN bus {describe_bus(self.params)}, steer_mode {self.params["steer_mode"]}, '
            f'min_rate {self.params["min_rate"]:g} Hz, cmd_timeout '
            f'{self.params["cmd_timeout"] * 1e3:g} ms, reply_timeout '
            f'{self.params["reply_timeout"] * 1e3:g} ms, inverters ' + ', '.join(
                f'{i.role} rx 0x{i.rx_id:03X} tx 0x{i.tx_id:03X}'
                for i in self.cfg.inverters.inverters))
        self.link.start()
        self._joint_pub = self.create_publisher(JointState, DRIVE_JOINT_STATES, STREAM_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, DRIVE_STATUS, 10)
        self._cmd_decoder = JointStateDecoder(FRAME_BASE, WHEEL_JOINTS)
        self.create_subscription(JointState, WHEEL_CMD, self._on_wheel_cmd, STREAM_QOS,
                                 raw=True)
        self.create_subscription(Bool, SAFETY_STOP, self._on_stop, LATCHED_QOS)
        self._joint_encoder = JointStateEncoder(FRAME_BASE, WHEEL_JOINTS)
        self._joint_interval = 0.9 / self.params['joint_state_rate']
        self._last_joints = -math.inf
        self._status_period = 1.0 / self.params['status_rate']
        self._next_status = -math.inf
        self._last_status = -math.inf
        self._status_key: tuple | None = None
        self._gaps = 0
        self._bus_key: tuple = ()
        self._gap_timer = self.create_timer(1.0 / self.params['min_rate'], self._on_gap)

    # -- helpers -------------------------------------------------------------------------

    def _ros_now(self) -> float:
        return self.ros_now_ns() * 1e-9

    def _log_events(self) -> None:
        events = self.controller.events
        for text in events[self._events_logged:]:
            self.get_logger().info(text)
        self._events_logged = len(events)
        if len(events) > 1000:
            del events[:len(events) - 100]
            self._events_logged = len(events)

    # -- callbacks -----------------------------------------------------------------------

    def _on_stop(self, msg: Bool) -> None:
        if not self._stop_received or bool(msg.data) != self._stop:
            self.get_logger().info(f'/safety/stop = {str(bool(msg.data)).lower()}')
        self._stop_received = True
        self._stop = bool(msg.data)

    def _on_wheel_cmd(self, data: bytes) -> None:
        t = time.monotonic()
        try:
            msg = self._cmd_decoder.decode(data)
            stamp = cdr_stamp_seconds(msg.header.stamp)
            cmd = parse_wheel_cmd(msg.name, msg.position, msg.velocity, msg.effort, stamp,
                                  WHEEL_JOINTS)
        except (BadCommandError, CdrError) as exc:
            self._bad_cmds += 1
            self.health.fault('bad_cmd', f'refused: {exc}')
            return
        if stamp <= self._last_stamp:
            self._bad_cmds += 1
            self.health.fault('bad_cmd', f'wheel_cmd stamp {stamp:.6f} s is not newer than '
                                         f'the last one {self._last_stamp:.6f} s: refused')
            return
        self._last_stamp = stamp
        age = self._ros_now() - stamp
        self._cmds += 1
        self.controller.command(cmd, t, max(age, 0.0))
        if age > self.params['cmd_timeout']:
            self._stale_cmds += 1
            self.health.set_value('last_stale_cmd_age_ms', f'{age * 1e3:.1f}')
            self.health.fault('cmd_stale', f'wheel_cmd stamp older than cmd_timeout '
                                           f'{self.params["cmd_timeout"] * 1e3:g} ms on '
                                           f'arrival: zero torque')
        self._cycle(t, stamp)

    def _on_gap(self) -> None:
        """No wheel_cmd for 1/min_rate: the cycle repeats the last setpoints."""
        self._gaps += 1
        self._cycle(time.monotonic(), None)

    def _cycle(self, t: float, stamp: float | None) -> None:
        """The working loop, on a wheel_cmd (its stamp given) or in a gap (None)."""
        c = self.controller
        self.link.receive()
        bus = self.link.health
        key = (bus.error_frames, bus.state, bus.tx_full, bus.tx_full_since == bus.tx_full_since)
        if key != self._bus_key:
            self._bus_key = key
            self._report_bus(t)
        if not self.link.connected:
            self._link_was_down = True
        elif self._link_was_down:
            self._link_was_down = False
            c.reconfigure('the CAN bus is back after failing (frames were dropped)')
        feedback = self._store.snapshot()
        if stamp is not None:
            if c.sends_on_command:
                self.link.send(c.setpoints(t, feedback), stamp)
            self._gap_timer.reset()   # the next gap cycle 1/min_rate after this one
        frames = c.tick(t, self._stop, feedback)
        self.link.send(frames)
        if c.repeat_due(t) and (not frames or c.phase == Phase.ENABLED):
            self.link.send(c.setpoints(t, feedback))
        self._check_command(t)
        self._log_events()
        if t - self._last_joints >= self._joint_interval:
            self._publish_joints(t, feedback)
        key = status_key(feedback, c, t)
        if t >= self._next_status or (key != self._status_key
                                      and t - self._last_status >= STATUS_MIN_INTERVAL):
            self._publish_status(t, feedback, key)
        self.health.beat()

    def _check_command(self, t: float) -> None:
        c = self.controller
        if c.command_fresh(t):
            self.health.clear('cmd_stale')
            return
        if c.phase == Phase.ENABLED or c.has_command:
            age = c.command_age(t)
            what = 'no wheel_cmd yet' if not math.isfinite(age) else 'wheel_cmd stream stale'
            self.health.set_value('cmd_age_ms', f'{age * 1e3:.0f}')
            self.health.fault('cmd_stale', f'{what}: last one older than cmd_timeout '
                                           f'{self.params["cmd_timeout"] * 1e3:g} ms, '
                                           f'zero torque')

    def _publish_status(self, t: float, feedback: list, key: tuple) -> None:
        self._status_key = key
        self._last_status = t
        self._next_status = t + self._status_period
        verdicts = assess(feedback, self.controller, t)
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        for inv, verdict in zip(self.cfg.inverters.inverters, verdicts, strict=True):
            msg.status.append(DiagnosticStatus(
                level=bytes([verdict.level]), name=f'{NODE_NAME}/{inv.role}',
                message=verdict.message,
                hardware_id=f'bamocar rx 0x{inv.rx_id:03X} tx 0x{inv.tx_id:03X}',
                values=[KeyValue(key=k, value=v) for k, v in verdict.values.items()]))
            key = f'inverter_{inv.role}'
            if verdict.level >= LEVEL_ERROR:
                self.health.fault(key, verdict.message)
            elif verdict.level > 0:
                self.health.warn(key, verdict.message)
            else:
                self.health.clear(key)
        self._status_pub.publish(msg)
        self._report_link()
        self._report_enable()
        self._report_counts()

    def _report_link(self) -> None:
        stats = self.link.stats()
        for latency in self.link.take_latencies():
            self._latency.add(latency)
        window = self._latency.window()
        h = self.health
        h.set_value('latency_input_to_can_p50_ms', f'{window.p50 * 1e3:.3f}')
        h.set_value('latency_input_to_can_p99_ms', f'{window.p99 * 1e3:.3f}')
        h.set_value('latency_input_to_can_max_ms', f'{window.maximum * 1e3:.3f}')
        h.set_value('latency_samples', window.count)
        h.set_value('frames_sent', stats.frames_sent)
        h.set_value('send_failures', stats.send_failures)
        h.set_value('batches_dropped', stats.batches_dropped)
        h.set_value('bus_reopens', stats.reopens)
        h.set_value('bus', describe_bus(self.params))
        if not stats.connected:
            self.health.fault('bus', f'CAN bus error: {stats.last_error or "not connected"} '
                                     f'(retrying with back-off)')
        else:
            self.health.clear('bus')
        self.link.poll_state()
        self._report_bus(time.monotonic())

    def _report_bus(self, t: float) -> None:
        """The bus's faults (error frames, controller state, full queue) on /diagnostics.

        Bus-off is an ERROR, and so is a transmit queue full for longer than
        ``cmd_timeout`` (the setpoints do not reach the inverters); error frames,
        error-passive and a queue overflow are WARN (:class:`BusHealth`).
        """
        bus = self.link.health
        for key, value in bus.values().items():
            self.health.set_value(key, value)
        for finding in bus.findings(t, self.params['cmd_timeout']):
            if finding.level >= LEVEL_ERROR:
                self.health.fault(finding.key, finding.message)
            elif finding.level > 0:
                self.health.warn(finding.key, finding.message)
            else:
                self.health.clear(finding.key)

    def _report_enable(self) -> None:
        c = self.controller
        self.health.set_value('phase', c.phase.value)
        self.health.set_value('stop', str(self._stop).lower())
        if c.failure and c.phase != Phase.ENABLED:
            self.health.fault('enable', f'enable sequence failed: {c.failure}')
        else:
            self.health.clear('enable')

    def _report_counts(self) -> None:
        counts = self._store.counts
        problem = self._store.last_problem
        h = self.health
        for kind in FrameKind:
            h.set_value(f'frames_{kind.value}', counts[kind])
        h.set_value('wheel_cmds', self._cmds)
        h.set_value('wheel_cmds_refused', self._bad_cmds)
        h.set_value('wheel_cmds_stale', self._stale_cmds)
        h.set_value('gap_cycles', self._gaps)
        bad = counts[FrameKind.MALFORMED] + counts[FrameKind.UNKNOWN_REGISTER]
        if bad and problem:
            self.health.warn('frames', f'{bad} malformed or unknown frames ignored '
                                       f'(last: {problem})')
        else:
            self.health.clear('frames')
        self.health.clear('bad_cmd')   # stays reported for the hold time after the last one

    def _publish_joints(self, t: float, feedback: list) -> None:
        positions, velocities, efforts = joint_state(feedback, self.cfg)
        if any(p is None for p in positions) or any(v is None for v in velocities):
            return
        sec, nanosec = divmod(self.ros_now_ns(), 1_000_000_000)
        self._joint_pub.publish(self._joint_encoder.encode(
            sec, nanosec, positions, velocities,  # type: ignore[arg-type]
            [0.0 if e is None else e for e in efforts]))
        self._last_joints = t

    # -- shutdown ------------------------------------------------------------------------

    def close(self) -> None:
        """Orderly stop: torque 0, lock, cyclic requests stopped; latency summary."""
        interval = self.params['config_write_interval']
        sent = 0
        slots = self.controller.shutdown_slots()
        for slot in slots:
            if self.link.send_now(slot):
                sent += 1
            time.sleep(interval)
        self.link.close()
        for latency in self.link.take_latencies():
            self._latency.add(latency)
        summary = self._latency.total()
        text = (f'shutdown: torque 0, locked, cyclic feedback stopped ({sent}/{len(slots)} '
                f'slots sent); input-to-CAN latency {summary.text()}')
        print(text, flush=True)   # the ROS context may be down already: no rosout


def main(args: list[str] | None = None) -> None:
    """Run the can_bridge node (exit 2 when its configuration is refused)."""
    sys.exit(run_node(CanBridgeNode, args, name=NODE_NAME))


__all__ = ['CanBridgeNode', 'main', 'ConfigError']
