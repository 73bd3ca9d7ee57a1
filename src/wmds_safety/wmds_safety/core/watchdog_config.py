"""The watchdog's parameters, declared once as data, and the rules that tie them together.

interfaces.md fixes ``workspace_polygon``, ``stop_deceleration``,
``heartbeat_timeout`` and ``max_speed``; the others are this package's. Every
limit is a safety parameter (refused while ARMED); the driver choice and the
loop period are read-only. :func:`config_problems` holds the multi-parameter
rules (timing margins) as sentences; the node refuses to start on any.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wmds_common.core.params import ParamSpec

from .geofence import Geofence, polygon_problems
from .supervision import SupervisionConfig

__all__ = ['WATCHDOG_SPECS', 'RELAY_DRIVER_NAMES', 'DEFAULT_EXPECTED_NODES',
           'DEFAULT_STOP_DECELERATION', 'KEEPALIVE_TRANSPORT_MARGIN', 'config_problems',
           'make_geofence', 'make_supervision_config']

#: Drivers of the clamp relay (:mod:`wmds_safety.relay`).
RELAY_DRIVER_NAMES = ('can_keepalive', 'gpio', 'none')

#: Every other node of the graph (interfaces.md): the five others and the recorder.
DEFAULT_EXPECTED_NODES = ['vehicle_input', 'mca', 'motion_control', 'can_bridge', 'plant',
                          'recorder']

#: Allowance for the keep-alive's transport and the module's own sampling [s].
KEEPALIVE_TRANSPORT_MARGIN = 0.005

#: method.md §6: about 7 m/s² mean deceleration was measured on the pads; pad friction
#: 0.7-1.0 gives 6.9-9.8 m/s². The default stays below both the measured mean and
#: μ_min·g, so the predicted stopping distance is on the long side.
DEFAULT_STOP_DECELERATION = 6.5

WATCHDOG_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('workspace_polygon', 'float[]',
              'permitted workspace: simple polygon x1, y1, x2, y2, ... in the odom frame [m]',
              min_length=6, unit='m', safety=True),
    ParamSpec('stop_deceleration', 'float',
              'mean braking deceleration a_stop of the lifting brake, for the stopping distance '
              '[m/s²]', default=DEFAULT_STOP_DECELERATION, lower=0.5, upper=20.0, unit='m/s²',
              safety=True),
    ParamSpec('heartbeat_timeout', 'float',
              "largest age of each expected node's last heartbeat while armed [s]",
              default=0.05, lower=0.005, upper=10.0, unit='s', safety=True),
    ParamSpec('max_speed', 'float', 'largest permitted base speed [m/s]',
              default=15.0, lower=0.01, upper=50.0, unit='m/s', safety=True),
    ParamSpec('expected_nodes', 'str[]',
              'nodes whose heartbeat must be fresh to arm and to stay armed [-]',
              default=DEFAULT_EXPECTED_NODES, safety=True),
    ParamSpec('detection_latency', 'float',
              'time at full speed from leaving the fence to the pads braking: odometry and '
              'loop delay, relay, clamp release, pad drop [s]',
              default=0.1, lower=0.0, upper=5.0, unit='s', safety=True),
    ParamSpec('geofence_margin', 'float',
              'distance the braking path must keep from the workspace boundary [m]',
              default=0.5, lower=0.0, upper=100.0, unit='m', safety=True),
    ParamSpec('odom_timeout', 'float',
              'largest age of the last /wmds/odom sample, by receipt and by stamp [s]',
              default=0.1, lower=0.005, upper=10.0, unit='s', safety=True),
    ParamSpec('standstill_speed', 'float', 'speed below which the base stands still [m/s]',
              default=0.05, lower=1e-4, upper=1.0, unit='m/s', safety=True),
    ParamSpec('standstill_yaw_rate', 'float',
              'yaw rate below which the base stands still [rad/s]',
              default=0.05, lower=1e-4, upper=1.0, unit='rad/s', safety=True),
    ParamSpec('drive_status_timeout', 'float',
              'largest age of each inverter status on /drive/status [s]',
              default=0.5, lower=0.01, upper=10.0, unit='s', safety=True),
    ParamSpec('expected_inverters', 'int',
              'inverter statuses required on /drive/status when the can_bridge is expected '
              '(0: no count check) [-]', default=6, lower=0, upper=64, safety=True),
    ParamSpec('relay_status_timeout', 'float',
              'largest age of the relay module status frame (can_keepalive driver) [s]',
              default=0.1, lower=0.005, upper=10.0, unit='s', safety=True),
    ParamSpec('relay_feedback_grace', 'float',
              'time the relay may take to follow the state before a mismatch trips [s]',
              default=0.4, lower=0.0, upper=10.0, unit='s', safety=True),
    ParamSpec('loop_period', 'float', 'period of the watchdog working loop [s]',
              default=0.01, lower=0.001, upper=0.1, unit='s', read_only=True),
    ParamSpec('loop_overrun', 'float',
              'longest interval between two loop ticks before the watchdog trips itself [s]',
              default=0.03, lower=0.002, upper=10.0, unit='s', safety=True),
    ParamSpec('relay_driver', 'str', 'driver of the clamp relay',
              default='can_keepalive', choices=RELAY_DRIVER_NAMES, read_only=True),
    ParamSpec('gpio_chip', 'str', 'gpio driver: GPIO chip device [-]',
              default='/dev/gpiochip0', read_only=True),
    ParamSpec('gpio_line', 'int', 'gpio driver: output line offset that drives the relay [-]',
              default=0, lower=0, upper=1023, read_only=True),
    ParamSpec('gpio_mode', 'str',
              'gpio driver: toggle (square wave into a charge-pump/retriggerable monostable '
              'that holds the relay; a frozen watchdog drops it) or level (high = closed)',
              default='toggle', choices=('toggle', 'level'), read_only=True),
    ParamSpec('gpio_estop_line', 'int',
              'gpio driver: input line of the emergency-stop contact, -1 for none [-]',
              default=-1, lower=-1, upper=1023, read_only=True),
)


def config_problems(values: Mapping[str, Any]) -> list[str]:
    """The multi-parameter rules of the watchdog, one sentence per broken rule.

    Parameters
    ----------
    values : mapping
        Checked values of WATCHDOG_SPECS and RELAY_SPECS.

    Notes
    -----
    The rules:

    - ``workspace_polygon`` is a simple polygon (:func:`polygon_problems`).
    - ``heartbeat_timeout > heartbeat_period + 2·loop_period``: a healthy node's
      last beat is up to ``heartbeat_period`` old, and an age is sampled once per
      loop, so a shorter time-out would trip on the beat interval and the loop's
      own granularity. ``heartbeat_period`` is the profile's (``/**``), the one
      every node beats at.
    - ``relay_keepalive_period - loop_period/2 + loop_overrun +
      KEEPALIVE_TRANSPORT_MARGIN <= relay_timeout``: a keep-alive is due
      ``loop_period/2`` early, so the longest gap between two keep-alives of a
      loop that is late by less than the overrun limit is the period less half
      a loop plus that overrun; with the transport margin it still reaches the
      module in time (defaults: 20 - 5 + 30 + 5 = 50 ms).
    - ``loop_overrun > loop_period``.
    - ``relay_feedback_grace > relay_rearm_frames · relay_keepalive_period +
      relay_status_timeout`` (can_keepalive): the module needs that long to
      report the relay closed after an arm.
    - ``expected_nodes`` has no duplicates and does not name the watchdog.

    Examples
    --------
    >>> base = dict(workspace_polygon=[0.0, 0.0, 1.0, 0.0, 0.0, 1.0], heartbeat_timeout=0.05,
    ...             heartbeat_period=0.02, loop_period=0.01, loop_overrun=0.03,
    ...             relay_keepalive_period_ms=20.0, relay_timeout_ms=50.0,
    ...             relay_feedback_grace=0.4, relay_rearm_frames=10,
    ...             relay_status_timeout=0.1, relay_driver='can_keepalive',
    ...             expected_nodes=['mca'])
    >>> config_problems(base)
    []
    >>> print(*config_problems({**base, 'heartbeat_timeout': 0.035}))
    heartbeat_timeout = 0.035 s, must be > heartbeat_period + 2·loop_period = 0.04 s
    """
    problems = polygon_problems(values['workspace_polygon'])
    hb = values['heartbeat_timeout']
    period = values['loop_period']
    oldest_healthy = values['heartbeat_period'] + 2.0 * period
    if hb <= oldest_healthy:
        problems.append(f'heartbeat_timeout = {hb:g} s, must be > heartbeat_period + '
                        f'2·loop_period = {oldest_healthy:g} s')
    overrun = values['loop_overrun']
    if overrun <= period:
        problems.append(f'loop_overrun = {overrun:g} s, must be > loop_period = {period:g} s')
    if values['relay_driver'] == 'can_keepalive':
        keepalive = 1e-3 * values['relay_keepalive_period_ms']
        timeout = 1e-3 * values['relay_timeout_ms']
        gap = keepalive - 0.5 * period + overrun + KEEPALIVE_TRANSPORT_MARGIN
        if gap > timeout + 1e-9:
            problems.append(f'relay_keepalive_period_ms - loop_period/2 + loop_overrun + '
                            f'{1e3 * KEEPALIVE_TRANSPORT_MARGIN:g} ms transport margin = '
                            f'{1e3 * gap:g} ms, must be <= relay_timeout_ms = '
                            f'{1e3 * timeout:g} ms (a late loop must still feed the module)')
        needed = values['relay_rearm_frames'] * keepalive + values['relay_status_timeout']
        if values['relay_feedback_grace'] <= needed:
            problems.append(f'relay_feedback_grace = {values["relay_feedback_grace"]:g} s, must '
                            f'be > relay_rearm_frames·relay_keepalive_period_ms + '
                            f'relay_status_timeout = {needed:g} s (time the module needs to '
                            f'close)')
    nodes = list(values['expected_nodes'])
    if len(set(nodes)) != len(nodes):
        problems.append(f'expected_nodes = {nodes} names a node twice')
    if 'watchdog' in nodes:
        problems.append('expected_nodes names the watchdog itself: it does not watch itself')
    if any(not n for n in nodes):
        problems.append('expected_nodes contains an empty name')
    return problems


def make_geofence(values: Mapping[str, Any]) -> Geofence:
    """The :class:`Geofence` of checked parameter values."""
    return Geofence.from_flat(values['workspace_polygon'], values['stop_deceleration'],
                              values['detection_latency'], values['geofence_margin'])


def make_supervision_config(values: Mapping[str, Any], own_name: str = 'watchdog'
                            ) -> SupervisionConfig:
    """The :class:`SupervisionConfig` of checked parameter values."""
    nodes = tuple(values['expected_nodes'])
    return SupervisionConfig(
        expected_nodes=nodes,
        heartbeat_timeout=values['heartbeat_timeout'],
        odom_timeout=values['odom_timeout'],
        max_speed=values['max_speed'],
        standstill_speed=values['standstill_speed'],
        standstill_yaw_rate=values['standstill_yaw_rate'],
        drive_status_timeout=values['drive_status_timeout'],
        expected_inverters=values['expected_inverters'],
        require_drive_status='can_bridge' in nodes,
        relay_feedback=values['relay_driver'] == 'can_keepalive',
        relay_status_timeout=values['relay_status_timeout'],
        relay_feedback_grace=values['relay_feedback_grace'],
        loop_overrun=values['loop_overrun'],
        own_name=own_name,
    )
