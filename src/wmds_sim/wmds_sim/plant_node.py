"""Node ``plant``: the simulated base, its inverters and the relay module, in real time.

The pure :class:`wmds_sim.core.simulation.Simulation` does the work; this shell
keeps it in step with the wall clock and connects it to the CAN bus and to ROS.

Real time: a timer (``step_timer_rate``, 200 Hz) runs, on each tick, every 1 ms
step due since the start (the step count follows the monotonic clock, so the
simulated time is the elapsed time, deterministically quantised to 1 ms). A
tick runs at most ``max_catch_up`` of simulated time; when the plant falls
further behind it drops the excess time (simulated time then lags the wall
clock), counts it and warns on /diagnostics.

Stamps: a sample's stamp is its monotonic time moved onto the ROS (system) clock
with the offset of :class:`wmds_common.core.clock.WallAnchor`, read every tick, so
the stamps follow a step of the system clock as every other node's do; the steps
are counted on /diagnostics (``clock_steps``, ``largest_clock_step_ms``) and one of
50 ms or more is logged.

CAN: the bus from ``can_interface``, ``can_channel``, ``can_bitrate``; each tick
first takes the frames waiting on the bus for the inverters and the relay module
(non-blocking, no reader thread), with their kernel arrival time; each step then
gets the frames that arrived before it. The frames the devices send go out at once.

Parameters
----------
VEHICLE_SPECS, CAN_SPECS, INVERTER_SPECS, RELAY_SPECS (the profile's ``/**``
section) and :data:`wmds_sim.core.config.PLANT_SPECS` (README.md). The test hooks
``inject_error_bits``, ``silent_inverters``, ``run_input``, ``silent_relay_module``,
``bus_off`` and ``inject_error_frame`` may change at run time. The last two are the
bus's own faults as SocketCAN reports them (error frames,
:mod:`wmds_common.core.can_errors`): ``bus_off`` true sends a bus-off error frame to
every node of the bus and silences the emulated devices (nothing passes a shorted bus;
frames received meanwhile are dropped), false sends a restarted error frame and lets
them talk again; each set of ``inject_error_frame`` sends one error frame of that kind.

Publications
------------
/wmds/odom : nav_msgs/Odometry, odom → base_link, at ``sensor_rate``
/wmds/imu : sensor_msgs/Imu, base_link, at ``sensor_rate``
/diagnostics, /wmds/heartbeat : the node's health; the status carries the relay,
    brake and inverter states as key-value pairs, and the drop of the pads (``drop_*``:
    base height, loads, airborne time, pad load peak of the last drop; published at
    once when a drop settles, so its final figures are in the bag); ``relay_opened_stamp``
    (``sec.nanosec``): when the relay module last opened while the pads were up, on the
    clock of the /wmds/odom stamps (the opening frame's arrival, to the 1 ms step), the
    moment a stop starts from (``wmds estop``), free of the delays of the status frame
    and of the watchdog's report on /safety/relay_closed

Services
--------
~/press_estop : std_srvs/SetBool, press (true) or release (false) the relay
    module's emergency-stop input (plant only, for tests)
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import can
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu
from std_srvs.srv import SetBool
from wmds_common.canbus import describe_bus, frame_sender, open_bus, WaitingFrames
from wmds_common.core.can_errors import encode_error_frame
from wmds_common.core.cdr import ImuEncoder, OdometryEncoder
from wmds_common.core.clock import describe_step, LOGGED_STEP_NS, WallAnchor
from wmds_common.core.params import ConfigError, ParamSpec
from wmds_common.core.vehicle import CAN_SPECS, GRAVITY, VEHICLE_SPECS
from wmds_common.node import run_node, WmdsNode
from wmds_common.topics import FRAME_BASE, FRAME_ODOM, IMU, ODOM, STREAM_QOS
from wmds_drive_can.core.inverter_config import INVERTER_ROLES, INVERTER_SPECS
from wmds_safety.core.relay_config import RELAY_SPECS

from .core.config import PLANT_SPECS, SimConfig
from .core.sensors import Measurement, SensorParams
from .core.simulation import Simulation
from .core.types import CanFrame

NODE_NAME = 'plant'
SPECS: tuple[ParamSpec, ...] = (VEHICLE_SPECS + CAN_SPECS + INVERTER_SPECS + RELAY_SPECS
                                + PLANT_SPECS)

#: Ticks between two updates of the key-value pairs on /diagnostics.
_DIAG_EVERY = 100


class _FrameReader:
    """Take the frames for the emulated devices off the bus, with their arrival time, unblocking.

    Called once a tick from the timer (no reader thread: a thread woke, and took the
    GIL, for every frame on the bus). The arrival time is the kernel's receive stamp
    of the frame (python-can's ``timestamp``, wall clock) moved onto the monotonic
    clock with the offset at reading, so that frames read up to a tick late do not
    look late to the emulated CAN time-outs; when a stamp is missing or implausible
    (more than 1 s off), the time of reading. A stamp after the time of reading (the
    system clock stepped back between the frame's arrival and its reading) is taken
    as the time of reading.

    ``bus.recv(0)`` also answers None for a frame its filters reject while more are
    waiting; when the bus has a file descriptor, the reader goes on while it is readable.
    A receive error (a datagram the interface cannot decode, a failing socket) is
    counted in ``errors`` with its message in ``last_error``; the frames still waiting
    are read at the next tick (with their own arrival times).
    """

    def __init__(self, bus: can.BusABC, ids: set[int]) -> None:
        self.bus = bus
        self.ids = ids
        self.malformed = 0
        self.errors = 0
        self.last_error = ''
        self._waiting = WaitingFrames(bus)   # the reading and arrival times, shared

    def take(self, into: list[tuple[float, CanFrame]]) -> None:
        """Append every waiting frame for the devices to ``into`` as (arrival [s], frame)."""
        ids = self.ids
        try:
            for arrival, can_id, data, remote, ext, error in self._waiting.take():
                if error or ext or can_id not in ids:
                    continue
                try:
                    frame = CanFrame(can_id, data, remote)
                except ValueError:
                    self.malformed += 1
                    continue
                into.append((arrival, frame))
        except can.CanError as exc:
            self.errors += 1
            self.last_error = str(exc)


class SensorEncoders:
    """The CDR bytes of /wmds/odom and /wmds/imu for one measurement (published as bytes).

    Byte for byte what ``serialize_message`` gives for the Odometry and Imu the node
    used to fill (:mod:`wmds_common.core.cdr`): frame ids, covariances from the noise
    of :class:`wmds_sim.core.sensors.SensorParams` (variances; 0 when noise-free), the
    orientation a rotation by the yaw about z, the IMU's z a level base at rest (g).
    Publishing bytes skips rclpy's conversion of the message, the larger part of a
    publish's CPU.
    """

    def __init__(self, sensor: SensorParams) -> None:
        pos, yaw = sensor.position_noise_std ** 2, sensor.yaw_noise_std ** 2
        vel, gyro = sensor.velocity_noise_std ** 2, sensor.gyro_noise_std ** 2
        acc = sensor.accel_noise_std ** 2
        pose_cov = [0.0] * 36
        pose_cov[0] = pose_cov[7] = pos
        pose_cov[35] = yaw
        twist_cov = [0.0] * 36
        twist_cov[0] = twist_cov[7] = vel
        twist_cov[35] = gyro
        self._odom = OdometryEncoder(FRAME_ODOM, FRAME_BASE, pose_cov, twist_cov)
        self._imu = ImuEncoder(FRAME_BASE, (0.0,) * 8 + (yaw,), (0.0,) * 8 + (gyro,),
                               (acc, 0.0, 0.0, 0.0, acc, 0.0, 0.0, 0.0, 0.0))

    def encode(self, stamp_ns: int, m: Measurement) -> tuple[bytes, bytes]:
        """(Odometry, Imu) bytes of measurement ``m`` stamped ``stamp_ns`` [ns, ROS clock]."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        q = (0.0, 0.0, math.sin(0.5 * m.yaw), math.cos(0.5 * m.yaw))  # yaw_quaternion
        r = m.yaw_rate
        odom = self._odom.encode(sec, nanosec, (m.x, m.y, 0.0), q, (m.vx, m.vy, 0.0),
                                 (0.0, 0.0, r))
        imu = self._imu.encode(sec, nanosec, q, (0.0, 0.0, r),
                               (m.ax, m.ay, GRAVITY))  # specific force of a level base at rest
        return odom, imu


class PlantNode(WmdsNode):
    """The simulated plant (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME, SPECS)
        self.cfg = SimConfig.from_params(self.params, 'the parameter file (--params-file)')
        self.sim = Simulation(self.cfg)
        self._bus_off = False
        self._error_frames_sent = 0
        self._apply_hooks(self.params)
        self.dt = self.sim.dt
        self._max_steps = max(1, int(round(self.params['max_catch_up'] / self.dt)))
        ids = {inv.rx_id for inv in self.cfg.inverters} | {self.cfg.relay_keepalive_id}
        try:
            self.bus = open_bus(self.params, can_filters=[
                {'can_id': i, 'can_mask': 0x7FF, 'extended': False} for i in sorted(ids)])
        except can.CanInitializationError as exc:
            raise ConfigError([f'CAN bus {describe_bus(self.params)} refused: {exc}']) from exc
        self._rx = _FrameReader(self.bus, ids)
        self._send_frame = frame_sender(self.bus)
        self._pending: list[tuple[float, CanFrame]] = []
        if self._bus_off:
            self._send_error_frame('bus_off')
        self._odom_pub = self.create_publisher(Odometry, ODOM, STREAM_QOS)
        self._imu_pub = self.create_publisher(Imu, IMU, STREAM_QOS)
        self.create_service(SetBool, '~/press_estop', self._on_press_estop)
        self._encoders = SensorEncoders(self.cfg.sensor)
        self._dropped_steps = 0
        self._sent = 0
        self._send_errors = 0
        self._ticks = 0
        self._anchor = WallAnchor()
        # the offset from a reading no preemption spoilt, before the first stamp
        self._anchor.settle(time.monotonic_ns, self.ros_now_ns)
        self._dt_ns = int(round(self.dt * 1e9))
        self._t0_ns = -1  # the simulated time starts with the first tick [monotonic ns]
        self._timer = self.create_timer(1.0 / self.params['step_timer_rate'], self._tick)
        plant = self.cfg.plant
        self.get_logger().info(
            f'plant on {describe_bus(self.params)}: tire {plant.tire.name}, '
            f'm = {plant.vehicle.mass:g} kg, step {self.dt * 1e3:g} ms, '
            f'sensors {1.0 / (self.cfg.sensor_period_steps * self.dt):g} Hz, '
            f'steer mode {self.cfg.inverters[3].mode.value}, '
            f'brake {self.sim.brake.state.value} (release delay {self.cfg.release_delay:g} s, '
            f'μ_pad {plant.pad_friction:g})')
        self._drop_reported = self.sim.brake.pads_down_at
        self._opened_seen = self.sim.brake.relay_opened_at
        self._opened_stamp = ''  # of the last opening (sec.nanosec), '' before one

    # ------------------------------------------------------------------ hooks
    def _apply_hooks(self, values: dict[str, Any]) -> None:
        if 'inject_error_bits' in values:
            for i, bits in enumerate(values['inject_error_bits'][:len(INVERTER_ROLES)]):
                self.sim.set_fault(i, int(bits))
        if 'silent_inverters' in values:
            for i, silent in enumerate(values['silent_inverters'][:len(INVERTER_ROLES)]):
                self.sim.set_silent(i, bool(silent))
        if 'run_input' in values:
            self.sim.set_run_input(bool(values['run_input']))
        if 'silent_relay_module' in values:
            self.sim.set_relay_silent(bool(values['silent_relay_module']))
        if 'bus_off' in values and bool(values['bus_off']) != self._bus_off:
            self._bus_off = bool(values['bus_off'])
            self._send_error_frame('bus_off' if self._bus_off else 'restarted')
        if values.get('inject_error_frame'):
            self._send_error_frame(str(values['inject_error_frame']))

    def _send_error_frame(self, kind: str) -> None:
        """One error frame of ``kind`` to every node of the bus (as the controllers see it)."""
        if not hasattr(self, 'bus'):
            return   # the start-up values: the bus is not open yet
        can_id, data = encode_error_frame(kind)
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_error_frame=True,
                                      is_extended_id=False))
            self._error_frames_sent += 1
        except can.CanError as exc:
            self.health.fault('bus_send', f'error frame {kind} on {describe_bus(self.params)} '
                              f'not sent: {exc}')

    def refuse_parameter_change(self, spec: ParamSpec, value: Any) -> str:
        """Per-inverter hooks need one entry per inverter."""
        if spec.name in ('inject_error_bits', 'silent_inverters') and \
                len(value) != len(INVERTER_ROLES):
            return (f'{spec.name} has {len(value)} elements, must have exactly '
                    f'{len(INVERTER_ROLES)} ({", ".join(INVERTER_ROLES)})')
        return ''

    def on_parameters_changed(self, changed: dict[str, Any]) -> None:
        """Apply the test hooks at once."""
        self._apply_hooks(changed)
        self.get_logger().info(f'test hook changed: {changed}')

    def _on_press_estop(self, request: SetBool.Request, response: SetBool.Response
                        ) -> SetBool.Response:
        self.sim.press_estop(request.data)
        response.success = True
        response.message = (f'emergency-stop input {"pressed" if request.data else "released"}'
                            f' at t = {self.sim.t:.3f} s')
        self.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------ loop
    def _tick(self) -> None:
        mono_ns = time.monotonic_ns()
        step_ns = self._anchor.update(mono_ns, self.ros_now_ns(),
                                      time.monotonic_ns())
        if step_ns:
            self._on_clock_step(step_ns)
        if self._t0_ns < 0:
            self._t0_ns = mono_ns
        sim = self.sim
        target = (mono_ns - self._t0_ns) // self._dt_ns - self._dropped_steps
        n = target - sim.steps
        if n > self._max_steps:
            lost = n - self._max_steps
            self._dropped_steps += lost
            n = self._max_steps
            self.health.warn('behind', f'plant behind real time: more than max_catch_up = '
                             f'{self._max_steps} ms of steps due in one tick, the excess is '
                             f'dropped (see dropped_ms)')
            self.health.set_value('dropped_ms', self._dropped_steps)
        else:
            self.health.clear('behind')
        errors = self._rx.errors
        self._rx.take(self._pending)
        if self._bus_off:
            self._pending.clear()   # nothing reaches the devices over a bus that is down
        if self._rx.errors != errors:
            self.health.warn('bus_receive', f'CAN receive on {describe_bus(self.params)} '
                             f'failed: {self._rx.last_error} ({self._rx.errors} times)')
            self.health.set_value('receive_errors', self._rx.errors)
        offset = (self._t0_ns + self._dropped_steps * self._dt_ns) * 1e-9
        for _ in range(max(0, n)):
            t_sim = sim.t
            frames: list[CanFrame] = []
            if self._pending:
                k = 0
                while k < len(self._pending) and self._pending[k][0] - offset <= t_sim + 1e-9:
                    k += 1
                if k:
                    frames = [f for _, f in self._pending[:k]]
                    del self._pending[:k]
            out = sim.step(frames)
            if out and not self._bus_off:
                self._send(out)
            if sim.sensor_due:
                self._publish(sim.measurement())
        self.health.beat()
        self._ticks += 1
        if sim.brake.relay_opened_at != self._opened_seen:
            # the stamp of that step as the odometry's stamps are made; the tick's
            # dropped steps and clock anchor were fixed before its steps ran
            self._opened_seen = opened = sim.brake.relay_opened_at
            assert opened is not None
            sec, nanosec = divmod(self._stamp_ns(opened + self._dropped_steps * self.dt),
                                  1_000_000_000)
            self._opened_stamp = f'{sec}.{nanosec:09d}'
        if self.sim.brake.pads_down_at != self._drop_reported:  # a drop has settled
            self._drop_reported = self.sim.brake.pads_down_at
            self._report()
            self.health.publish()
        elif self._ticks % _DIAG_EVERY == 0:
            self._report()

    def _send(self, frames: list[CanFrame]) -> None:
        send = self._send_frame
        for f in frames:
            try:
                send(f.arbitration_id, f.data)
                self._sent += 1
            except can.CanError as exc:
                self._send_errors += 1
                self.health.fault('bus_send', f'CAN send on {describe_bus(self.params)} '
                                  f'failed: {exc} ({self._send_errors} frames lost)')

    def _on_clock_step(self, step_ns: int) -> None:
        a = self._anchor
        self.health.set_value('clock_steps', a.steps)
        self.health.set_value('largest_clock_step_ms', f'{a.largest_step_ns * 1e-6:.3f}')
        if abs(step_ns) >= LOGGED_STEP_NS:
            self.get_logger().warn(f'{describe_step(step_ns)}: the stamps of /wmds/odom and '
                                   f'/wmds/imu follow it')

    def _stamp_ns(self, t: float) -> int:
        """The stamp [ns] of simulated time ``t`` (dropped time included) on the ROS clock."""
        return self._anchor.wall_ns(self._t0_ns + int(round(t * 1e9)))

    def _publish(self, m: Measurement) -> None:
        odom, imu = self._encoders.encode(self._stamp_ns(m.t + self._dropped_steps * self.dt), m)
        self._odom_pub.publish(odom)
        self._imu_pub.publish(imu)

    def _report(self) -> None:
        sim = self.sim
        h = self.health
        h.set_value('sim_time_s', f'{sim.t:.3f}')
        h.set_value('dropped_ms', self._dropped_steps)
        h.set_value('relay_closed', sim.relay.closed)
        h.set_value('estop_pressed', sim.relay.estop_pressed)
        h.set_value('relay_open_reason', '' if sim.relay.closed else sim.relay.open_reason)
        h.set_value('relay_opened_stamp', self._opened_stamp)
        h.set_value('brake_state', sim.brake.state.value)
        # at rest on the pads once they carry statically (a drop settled), not during it
        h.set_value('base_at_rest_on_pads', sim.dyn.resting and sim.brake.state.on_pads)
        h.set_value('speed_mps', f'{sim.dyn.speed():.3f}')
        for role, inv in zip(INVERTER_ROLES, sim.inverters, strict=True):
            h.set_value(f'{role}_enabled', inv.enabled)
            h.set_value(f'{role}_errors', f'0x{inv.error_word:08X}')
            c = inv.counters
            h.set_value(f'{role}_rejected', c.rejected_dlc + c.unknown_reads
                        + c.unsupported_writes + c.refused_cyclic)
        h.set_value('frames_sent', self._sent)
        h.set_value('bus_off', self._bus_off)
        h.set_value('error_frames_sent', self._error_frames_sent)
        h.set_value('relay_module_silent', sim.relay.silent)
        h.set_value('frames_ignored', sim.ignored_frames + self._rx.malformed)
        h.set_value('wheel_lift_steps', sim.dyn.wheel_lift_steps)
        drop = sim.brake.drop
        if drop is not None:
            h.set_value('drop_height_mm', f'{drop.height * 1e3:.2f}')
            h.set_value('drop_pad_load_n', f'{drop.pad_load:.0f}')
            h.set_value('drop_wheel_load_n', f'{drop.wheel_load:.0f}')
            h.set_value('drop_airborne_s', f'{drop.airborne:.4f}')
            h.set_value('drop_airborne_phases', drop.airborne_phases)
            h.set_value('drop_pad_load_peak_n', f'{drop.pad_load_peak:.0f}')
            h.set_value('drop_settled_at_s', '' if sim.brake.pads_down_at is None
                        else f'{sim.brake.pads_down_at:.3f}')
            rated = drop.params.pad_load_max
            h.set_value('drop_pad_overload', drop.pad_load_peak > rated)
        h.set_value('energy_electrical_j', f'{sim.dyn.energy.electrical:.1f}')
        if sim.dyn.wheel_lift_steps:
            h.warn('wheel_lift', f'a wheel load came out negative in {sim.dyn.wheel_lift_steps} '
                   f'steps: the base would tip (load set to 0)')

    # ------------------------------------------------------------------ exit
    def close(self) -> None:
        """Close the bus."""
        self.bus.shutdown()


def main(args: list[str] | None = None) -> None:
    """Run the plant node."""
    sys.exit(run_node(PlantNode, args, name=NODE_NAME))


if __name__ == '__main__':
    main()
