"""The plan of one session of the whole graph: which nodes, with which parameters, in what order.

Pure: ``wmds run`` turns its command line into a :class:`SessionPlan` here and the
runner (``wmds_bringup.graph``) only executes it. Precedence of a node's
parameters, lowest first: the profile (``--params-file``), what the runner
derives from its options (``--maneuver``, ``--setup``, ``--scaling``,
``--no-mca``, the CAN options, the low-pass tuning of the manoeuvre), then
every ``--param NODE:NAME:=VALUE``, which always wins.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import ipaddress
from pathlib import Path
from typing import Any

__all__ = ['NODE_PACKAGES', 'START_ORDER', 'STOP_ORDER', 'BUS_NODES', 'SETUPS',
           'SessionError', 'ParamOverride', 'parse_param', 'SessionOptions', 'NodePlan',
           'SessionPlan', 'plan_session', 'default_no_mca', 'sim_can_channel']

#: Node name (= executable) → package (interfaces.md).
NODE_PACKAGES: dict[str, str] = {
    'vehicle_input': 'wmds_mca',
    'mca': 'wmds_mca',
    'motion_control': 'wmds_motion_control',
    'can_bridge': 'wmds_drive_can',
    'watchdog': 'wmds_safety',
    'plant': 'wmds_sim',
    'recorder': 'wmds_bringup',
}

#: Start order: the recorder first (it must see every topic from the start), then
#: the plant (the inverters and the relay module must answer the bridge and the
#: watchdog), then the supervision, then the chain from its end to its source.
START_ORDER = ('recorder', 'plant', 'can_bridge', 'watchdog', 'motion_control', 'mca',
               'vehicle_input')

#: Stop order: the input first, then the chain, so the torque goes to zero; the
#: runner trips the watchdog after ``motion_control`` (inverters locked, relay
#: open), then the bridge (which locks and stops the cyclic replies), the
#: watchdog, the plant, and the recorder last (the bag holds the whole shutdown).
STOP_ORDER = ('vehicle_input', 'mca', 'motion_control', 'can_bridge', 'watchdog', 'plant',
              'recorder')

#: Nodes that open the CAN bus (the same three CAN parameters in each).
BUS_NODES = ('can_bridge', 'plant', 'watchdog')

#: Control set-ups of the motion control (method.md §3).
SETUPS = ('kinOLC', 'kinCLC', 'dynOLC', 'dynCLC')

#: The simulated bus when the profile names no multicast group [wmds_multicast group].
DEFAULT_SIM_CHANNEL = '239.74.163.2'

#: The simulated bus's interface unless ``--can-interface`` names another
#: (wmds_common.multicast_can: one port per block of 16 ids, filters below Python).
SIM_CAN_INTERFACE = 'wmds_multicast'

#: Interfaces whose channel is a multicast group (the profile's group is used).
MULTICAST_INTERFACES = ('wmds_multicast', 'udp_multicast')

#: Said when a simulated session runs on python-can's own multicast bus
#: (src/wmds_drive_can/README.md, "udp_multicast").
UDP_MULTICAST_WARNING = (
    "--can-interface udp_multicast is python-can's own simulated bus, kept to compare "
    'with: every node receives and decodes every frame of the bus (about 3400/s, its own '
    'included; filters in Python), buses on other groups of the same port hear each other, '
    "and the kernel's default receive buffer applies. A T-junction session on it tripped "
    '(exit 4) on a loaded 2-vCPU host; the cause was not traced (that CPU beside the 50 ms '
    'supervision is the likely one). Use wmds_multicast (the default) for sessions.')


class SessionError(ValueError):
    """A session cannot be planned: a bad argument, named in the message."""


@dataclass(frozen=True, slots=True)
class ParamOverride:
    """One ``--param NODE:NAME:=VALUE``; the value stays text (ROS 2 ``-p`` parses it)."""

    node: str
    name: str
    value: str


def parse_param(text: str) -> ParamOverride:
    """Parse ``NODE:NAME:=VALUE`` (ROS 2 ``-p`` syntax after the node's name).

    Raises
    ------
    SessionError
        Naming the argument and what is wrong with it.

    Examples
    --------
    >>> parse_param('watchdog:max_speed:=3.0')
    ParamOverride(node='watchdog', name='max_speed', value='3.0')
    """
    node, sep, rest = text.partition(':')
    name, assign, value = rest.partition(':=')
    if not sep or not assign or not name:
        raise SessionError(f'--param {text!r}: expected NODE:NAME:=VALUE, '
                           f'e.g. watchdog:max_speed:=3.0')
    if node not in NODE_PACKAGES:
        raise SessionError(f'--param {text!r}: unknown node {node!r} '
                           f'(nodes: {", ".join(NODE_PACKAGES)})')
    if not all(part.isidentifier() for part in name.split('.')):
        raise SessionError(f'--param {text!r}: {name!r} is not a parameter name')
    if value == '':
        raise SessionError(f'--param {text!r}: the value is empty')
    return ParamOverride(node, name, value)


def default_no_mca(maneuver: str) -> bool:
    """``eight_track*`` run without the MCA (motion control alone, cli.md)."""
    return maneuver.startswith('eight_track')


def sim_can_channel(profile_channel: object) -> str:
    """The multicast group of a simulated session: the profile's, if it is one."""
    try:
        if ipaddress.ip_address(str(profile_channel)).is_multicast:
            return str(profile_channel)
    except ValueError:
        pass
    return DEFAULT_SIM_CHANNEL


@dataclass(frozen=True, slots=True)
class SessionOptions:
    """What ``wmds run`` was asked for (cli.md); ``None`` = the profile's value.

    Attributes
    ----------
    maneuver : str
        vehicle_input's ``maneuver``.
    setup : str or None
        motion_control's ``setup``.
    scaling : float > 0 or None
        mca's ``scaling`` k [-].
    no_mca : bool or None
        mca ``bypass``; None: the manoeuvre's default (:func:`default_no_mca`).
    can_interface, can_channel : str or None
        The bus of the three bus nodes.
    record : Path or None
        Bag file; the recorder runs when it is set or ``live`` is.
    duration : float >= 0
        Session length from the start of the manoeuvre [s]; the session lasts
        until the manoeuvre has ended and at least this long.
    hardware : bool
        The real inverters and relay module: no plant.
    rate : float > 0 or None
        vehicle_input's ``rate`` [Hz].
    params : tuple of ParamOverride
        ``--param`` overrides, in order (a later one wins).
    live : bool
        The recorder serves the session to Foxglove (``--live``; without
        ``record`` it records to its default path); else its live view is off.
    """

    maneuver: str = 't_junction'
    setup: str | None = None
    scaling: float | None = None
    no_mca: bool | None = None
    can_interface: str | None = None
    can_channel: str | None = None
    record: Path | None = None
    duration: float = 0.0
    hardware: bool = False
    rate: float | None = None
    params: tuple[ParamOverride, ...] = ()
    live: bool = False

    def __post_init__(self) -> None:
        if self.setup is not None and self.setup not in SETUPS:
            raise SessionError(f'--setup {self.setup!r}: must be one of {", ".join(SETUPS)}')
        if self.scaling is not None and not 0.0 < self.scaling <= 1.0:
            raise SessionError(f'--scaling {self.scaling:g}: must be in (0, 1]')
        if not self.duration >= 0.0:
            raise SessionError(f'--duration {self.duration:g} s: must be >= 0')
        if self.rate is not None and not self.rate > 0.0:
            raise SessionError(f'--rate {self.rate:g} Hz: must be > 0')
        if self.record is not None and self.record.suffix != '.mcap':
            raise SessionError(f'--record {self.record}: the bag must be a .mcap file')
        if not self.maneuver:
            raise SessionError('--maneuver: empty')

    def user_param(self, node: str, name: str) -> str | None:
        """The last ``--param`` value given for ``node:name``, or None."""
        value = None
        for override in self.params:
            if override.node == node and override.name == name:
                value = override.value
        return value


@dataclass(frozen=True, slots=True)
class NodePlan:
    """One node of the session: its package and the ``-p`` overrides after the profile."""

    name: str
    package: str
    overrides: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class SessionPlan:
    """The nodes of a session, in start order, and facts the runner needs."""

    nodes: tuple[NodePlan, ...]
    bypass_mca: bool
    can_interface: str
    can_channel: str
    #: From the relay closing (at rest) until the wheels carry the base again [s]
    #: (the profile's ``brake_reset_delay``): the manoeuvre must not start before.
    brake_lift_time: float
    #: What the runner says before it starts (a choice that works but is not advised).
    warnings: tuple[str, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        """Node names, in start order."""
        return tuple(n.name for n in self.nodes)

    def node(self, name: str) -> NodePlan:
        """Return the plan of the node called ``name``; KeyError when it is not started."""
        for plan in self.nodes:
            if plan.name == name:
                return plan
        raise KeyError(name)

    def stop_order(self) -> tuple[str, ...]:
        """Node names in the order they are stopped."""
        return tuple(n for n in STOP_ORDER if n in self.names)


def plan_session(options: SessionOptions, shared: Mapping[str, Any],
                 lp_tuning: tuple[float, float] | None = None,
                 recorder_path_param: str = 'path',
                 expected_nodes_param: str | None = None,
                 recorder_live_param: str = 'live_port') -> SessionPlan:
    """Plan the nodes of one session.

    Parameters
    ----------
    options : SessionOptions
        The command line.
    shared : mapping
        The profile's ``/**`` section (the CAN parameters are read from it).
    lp_tuning : (float > 0, float > 0) or None
        The manoeuvre's low-pass (d [-], T [s]) for the mca, unless the user set
        either explicitly; None: the profile's values.
    recorder_path_param : str
        Name of the recorder's output-file parameter.
    expected_nodes_param : str or None
        Name of the watchdog's parameter listing the heartbeats it supervises;
        set to the nodes of this session.
    recorder_live_param : str
        Name of the recorder's live-view port parameter: set to 0 (off) unless
        ``options.live``; with it, the profile's port (or a ``--param``) applies.

    Returns
    -------
    SessionPlan

    Raises
    ------
    SessionError
        A ``--param`` names a node that this session does not start.
    """
    names = [n for n in START_ORDER
             if not (n == 'recorder' and options.record is None and not options.live)
             and not (n == 'plant' and options.hardware)]
    bypass = default_no_mca(options.maneuver) if options.no_mca is None else options.no_mca
    overrides: dict[str, dict[str, Any]] = {n: {} for n in names}
    _drive_overrides(options, overrides, bypass, lp_tuning)
    interface, channel = _can_bus(options, shared)
    for node in BUS_NODES:
        if node in overrides:
            overrides[node].update(can_interface=interface, can_channel=channel)
    warnings = (UDP_MULTICAST_WARNING,) if interface == 'udp_multicast' else ()
    if 'recorder' in overrides and options.record is not None:
        overrides['recorder'][recorder_path_param] = str(options.record)
    if 'recorder' in overrides and not options.live:
        overrides['recorder'][recorder_live_param] = 0
    if expected_nodes_param is not None:
        overrides['watchdog'][expected_nodes_param] = [n for n in names if n != 'watchdog']
    _user_params(options, overrides)
    if 'brake_reset_delay' not in shared:
        raise SessionError("the profile's /** section has no brake_reset_delay (the lifting "
                           'brake: relay closed at rest -> the wheels carry the base again, '
                           's): the runner cannot tell when the manoeuvre may start')
    nodes = tuple(NodePlan(n, NODE_PACKAGES[n], overrides[n]) for n in names)
    return SessionPlan(nodes=nodes, bypass_mca=bypass, can_interface=interface,
                       can_channel=channel,
                       brake_lift_time=float(shared['brake_reset_delay']), warnings=warnings)


def _drive_overrides(options: SessionOptions, overrides: dict[str, dict[str, Any]],
                     bypass: bool, lp_tuning: tuple[float, float] | None) -> None:
    """The manoeuvre, rate, set-up, scaling, bypass and low-pass of the session."""
    overrides['vehicle_input'].update(maneuver=options.maneuver, autostart=False)
    if options.rate is not None:
        overrides['vehicle_input']['rate'] = float(options.rate)
    if options.setup is not None:
        overrides['motion_control']['setup'] = options.setup
    if options.scaling is not None:
        overrides['mca']['scaling'] = float(options.scaling)
    overrides['mca']['bypass'] = bypass
    explicit_lp = (options.user_param('mca', 'lp_damping') is not None
                   or options.user_param('mca', 'lp_time_constant') is not None)
    if lp_tuning is not None and not bypass and not explicit_lp:
        overrides['mca']['lp_damping'] = float(lp_tuning[0])
        overrides['mca']['lp_time_constant'] = float(lp_tuning[1])


def _can_bus(options: SessionOptions, shared: Mapping[str, Any]) -> tuple[str, str]:
    """The session's CAN (interface, channel): the options', else the profile's or the sim's."""
    if options.hardware:
        interface = options.can_interface or str(shared.get('can_interface', 'socketcan'))
        channel = options.can_channel or str(shared.get('can_channel', 'can0'))
    else:
        interface = options.can_interface or SIM_CAN_INTERFACE
        channel = options.can_channel or (
            sim_can_channel(shared.get('can_channel')) if interface in MULTICAST_INTERFACES
            else str(shared.get('can_channel', 'vcan0')))
    return interface, channel


def _user_params(options: SessionOptions, overrides: dict[str, dict[str, Any]]) -> None:
    """Apply the ``--param`` overrides last; SessionError for a node not started."""
    for override in options.params:
        if override.node not in overrides:
            raise SessionError(
                f'--param {override.node}:{override.name}:={override.value}: '
                f'{override.node} is not started in this session'
                + (' (--record or --live starts the recorder)' if override.node == 'recorder'
                   else '')
                + (' (--hardware: no plant)' if override.node == 'plant' else ''))
        overrides[override.node][override.name] = override.value
