"""The ``vehicle_input`` node: plays a manoeuvre or a log on /vehicle/imu.

A thin ROS shell around :func:`wmds_mca.core.maneuvers.generate`: the series is
built once at start-up on the grid of ``rate`` and played sample by sample from a
timer (the working loop, which also sends the heartbeat). Before the start and
after the end it publishes zero samples at the same rate (the vehicle stands), so
the chain keeps running and the washout can act. Samples follow a sample clock
(one per 1/rate since the first tick): if the timer falls behind, the due samples
are sent in short bursts (at most :data:`MAX_BURST` per tick), so the stream keeps
real time and no manoeuvre sample is skipped; beyond :data:`MAX_LAG` of lag the
clock is resynchronised (WARN: the playback is stretched). Each stamp is the time
of its publication.

Parameters (:data:`~wmds_mca.core.maneuvers.VEHICLE_INPUT_SPECS`)
    maneuver (str): t_junction, t_junction_6, eight_track, eight_track_slow,
    urban, csv:PATH or mcap:PATH. rate (Hz, 200). autostart (bool, true: start
    once /vehicle/imu has a subscriber; false: wait for ~/start). seed (int, 1):
    seed of the urban drive. All read-only. A bad name or log file is refused at
    start-up (exit code 2) with the file and line.
Publications
    /vehicle/imu (sensor_msgs/Imu, frame ``vehicle``): linear_acceleration x, y
    [m/s²] (z = 0), angular_velocity z = yaw rate [rad/s], orientation_covariance[0]
    = -1 (no orientation), orientation (0, 0, 0, 1), every other value 0;
    published as CDR bytes (:class:`wmds_common.core.cdr.ImuEncoder`, built once).
    /vehicle/done (std_msgs/Bool, transient local): false until the manoeuvre has
    ended, then true.
    /wmds/heartbeat, /diagnostics: state, sample index, duration, lag behind real
    time (WARN above one second).
Services
    ~/start (std_srvs/Trigger): start the manoeuvre (again, once it has ended);
    refused while it plays.
"""

from __future__ import annotations

import sys
from typing import Any

from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from wmds_common.core.cdr import ImuEncoder
from wmds_common.core.params import ConfigError
from wmds_common.node import run_node, WmdsNode
import wmds_common.topics as topics

from .core.maneuvers import generate, maneuver_problem, ManeuverError, VEHICLE_INPUT_SPECS

__all__ = ['VehicleInputNode', 'main', 'MAX_BURST', 'MAX_LAG']

#: Most samples sent in one timer tick when the playback has fallen behind.
MAX_BURST = 5
#: Lag behind real time [s] above which the sample clock is resynchronised (WARN).
MAX_LAG = 1.0
#: The orientation of every sample (x, y, z, w): none given, covariance[0] = -1.
_NO_ORIENTATION = (0.0, 0.0, 0.0, 1.0)


class VehicleInputNode(WmdsNode):
    """Vehicle input of the WMDS; see the module docstring for its interface."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('vehicle_input', VEHICLE_INPUT_SPECS, **kwargs)
        name = self.params['maneuver']
        problem = maneuver_problem(name)
        if problem:
            raise ConfigError([problem])
        self.rate = float(self.params['rate'])
        self.dt = 1.0 / self.rate
        try:
            self.series = generate(name, self.rate, int(self.params['seed']))
        except ManeuverError as exc:
            raise ConfigError([f'maneuver = {name!r} refused: {exc}']) from exc
        self.autostart = bool(self.params['autostart'])
        self.state = 'waiting'
        self.index = 0
        self.published = 0
        self._clock_ns: int | None = None
        self._resyncs = 0
        # orientation_covariance[0] = -1: no orientation (interfaces.md)
        self._imu = ImuEncoder(topics.FRAME_VEHICLE,
                               orientation_covariance=(-1.0,) + (0.0,) * 8)
        self._pub = self.create_publisher(Imu, topics.VEHICLE_IMU, topics.STREAM_QOS)
        self._done_pub = self.create_publisher(Bool, topics.VEHICLE_DONE, topics.LATCHED_QOS)
        self._done_pub.publish(Bool(data=False))
        self.create_service(Trigger, '~/start', self._on_start)
        self._timer = self.create_timer(self.dt, self._tick)
        self.health.set_value('maneuver', name)
        self.health.set_value('samples', self.series.n)
        self.health.set_value('duration_s', f'{self.series.hold_end:.3f}')
        self.health.set_value('state', self.state)
        self.get_logger().info(
            f'vehicle_input ready: {name}, {self.series.n} samples at {self.rate:g} Hz '
            f'({self.series.hold_end:.2f} s), peak |a| {self.series.peak_accel:.2f} m/s², '
            + ('autostart once /vehicle/imu has a subscriber' if self.autostart
               else 'waiting for ~/start'))

    # --- control --------------------------------------------------------------------------
    def _start(self) -> None:
        self.state = 'playing'
        self.index = 0
        self._done_pub.publish(Bool(data=False))
        self.health.set_value('state', self.state)
        self.get_logger().info(f'playing {self.series.name}')

    def _on_start(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        if self.state == 'playing':
            response.success = False
            response.message = (f'{self.series.name} is playing (sample {self.index} of '
                                f'{self.series.n}); wait for /vehicle/done')
            return response
        self._start()
        response.success = True
        response.message = (f'started {self.series.name}: {self.series.n} samples, '
                            f'{self.series.hold_end:.2f} s')
        return response

    def _finish(self) -> None:
        self.state = 'done'
        self._done_pub.publish(Bool(data=True))
        self.health.set_value('state', self.state)
        self.get_logger().info(f'{self.series.name} ended after {self.series.n} samples; '
                               'publishing zeros')

    # --- the working loop -----------------------------------------------------------------
    def _publish(self, a_x: float, a_y: float, yaw_rate: float) -> None:
        sec, nanosec = divmod(self.get_clock().now().nanoseconds, 1_000_000_000)
        self._pub.publish(self._imu.encode(sec, nanosec, _NO_ORIENTATION, (0.0, 0.0, yaw_rate),
                                           (a_x, a_y, 0.0)))
        self.published += 1

    def _tick(self) -> None:
        if self.state == 'waiting' and self.autostart and self._pub.get_subscription_count():
            self._start()
        now_ns = self.get_clock().now().nanoseconds
        if self._clock_ns is None:
            self._clock_ns = now_ns
        # samples due on the sample clock (one per 1/rate since the first tick)
        due = int((now_ns - self._clock_ns) * 1e-9 * self.rate) + 1 - self.published
        s = self.series
        for _ in range(max(1, min(due, MAX_BURST))):
            if self.state == 'playing':
                k = self.index
                self._publish(float(s.a_x[k]), float(s.a_y[k]), float(s.yaw_rate[k]))
                self.index += 1
                if self.index >= s.n:
                    self._finish()
            else:
                self._publish(0.0, 0.0, 0.0)
        lag = max(0.0, (due - MAX_BURST) * self.dt)
        if lag > MAX_LAG:
            # overloaded host: give up real time rather than send ever longer bursts
            self._clock_ns = now_ns - int((self.published - 1) * self.dt * 1e9)
            self._resyncs += 1
            self.health.set_value('resyncs', self._resyncs)
            self.health.warn('behind', f'playback fell {lag:.1f} s behind real time (rate '
                             f'{self.rate:g} Hz): host overloaded, playback stretched')
        elif lag == 0.0:
            self.health.clear('behind')
        self.health.set_value('sample', self.index)
        self.health.beat()


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run wmds_mca vehicle_input``."""
    sys.exit(run_node(VehicleInputNode, args, name='vehicle_input'))


if __name__ == '__main__':
    main()
