"""The thin ROS shell every WMDS node shares.

- :class:`WmdsNode`: declares the node's parameters from its spec table (rclpy
  refuses out-of-range values, missing required values are refused at start-up
  with a message naming the parameter), guards later changes, and owns a
  :class:`Health`.
- :class:`Health`: the heartbeat (sent from the node's working loop, never from a
  timer of its own) and the node's status on /diagnostics, built from named
  conditions, so that several causes can be active and each one is named.
- :func:`run_node`: ``main()`` in the Jazzy form: init, spin, clean exit on
  SIGINT/SIGTERM (code 0), refused configuration (code 2); a
  :class:`~wmds_common.clockstep.ClockStepWaker` keeps the spin going across a
  step of the system clock.
"""

from __future__ import annotations

import array
from collections.abc import Callable, Iterable, Sequence
import gc
import math
import os
import signal
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterUninitializedException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.timer import Timer
from std_msgs.msg import Header

from .clockstep import ClockStepWaker
from .core.cdr import HeaderEncoder
from .core.params import ConfigError, ParamSpec, validate_value, validate_values
from .dds_profile import apply_dds_profile
from .executor import SampledCallbackGroup, SampledSubscription, StreamExecutor
from .realtime import apply_sched_priority
from .topics import DIAGNOSTICS, HEARTBEAT, STREAM_QOS

__all__ = ['Health', 'NODE_SPECS', 'WmdsNode', 'declare_parameters', 'make_executor',
           'run_node', 'OK', 'WARN', 'ERROR', 'STALE']

#: Diagnostic levels as ints (the message field is a byte).
OK = DiagnosticStatus.OK[0]
WARN = DiagnosticStatus.WARN[0]
ERROR = DiagnosticStatus.ERROR[0]
STALE = DiagnosticStatus.STALE[0]

# Bound once: Health.beat runs every cycle of every node.
_monotonic = time.monotonic
_time_ns = time.time_ns

_PARAM_TYPES = {
    'bool': Parameter.Type.BOOL,
    'int': Parameter.Type.INTEGER,
    'float': Parameter.Type.DOUBLE,
    'str': Parameter.Type.STRING,
    'bool[]': Parameter.Type.BOOL_ARRAY,
    'int[]': Parameter.Type.INTEGER_ARRAY,
    'float[]': Parameter.Type.DOUBLE_ARRAY,
    'str[]': Parameter.Type.STRING_ARRAY,
}


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Build the rclpy descriptor of one spec (ranges only for scalars)."""
    desc = ParameterDescriptor(name=spec.name, type=_PARAM_TYPES[spec.kind].value,
                               description=spec.description, read_only=spec.read_only)
    constraints = []
    if spec.choices:
        constraints.append('one of: ' + ', '.join(spec.choices))
    if spec.safety:
        constraints.append('safety limit: cannot change while the watchdog is ARMED')
    desc.additional_constraints = '; '.join(constraints)
    if spec.kind == 'float' and (spec.lower is not None or spec.upper is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if spec.lower is None else float(spec.lower),
            to_value=math.inf if spec.upper is None else float(spec.upper), step=0.0)]
    elif spec.kind == 'int' and (spec.lower is not None or spec.upper is not None):
        desc.integer_range = [IntegerRange(
            from_value=-(2 ** 63) if spec.lower is None else int(spec.lower),
            to_value=2 ** 63 - 1 if spec.upper is None else int(spec.upper), step=0)]
    return desc


def declare_parameters(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node`` and return the checked values.

    Raises
    ------
    ConfigError
        Listing each missing, mistyped or out-of-range parameter.
    """
    specs = tuple(specs)
    given: dict[str, Any] = {}
    problems: list[str] = []
    for spec in specs:
        desc = _descriptor(spec)
        default = spec.default if spec.default is not None else _PARAM_TYPES[spec.kind]
        if spec.kind == 'float' and isinstance(default, int) and not isinstance(default, bool):
            default = float(default)
        try:
            node.declare_parameter(spec.name, default, desc)
            given[spec.name] = node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            pass  # reported by validate_values as missing
        except InvalidParameterTypeException as exc:
            problems.append(f'{spec.name}: wrong type, expected {spec.kind} ({exc})')
        except InvalidParameterValueException as exc:
            override = node._parameter_overrides.get(spec.name)  # noqa: SLF001
            if override is not None and validate_value(spec, override.value):
                given[spec.name] = override.value  # validate_values names the rule
            else:
                problems.append(f'{spec.name}: refused by rclpy ({exc})')
    try:
        values = validate_values(specs, given, source='the parameter file (--params-file)')
    except ConfigError as exc:
        problems.extend(exc.problems)
    if problems:
        raise ConfigError(problems)
    return values


class Health:
    """Heartbeat and /diagnostics status of one node.

    Conditions are named (``'odom_stale'``, ``'bad_input'``): :meth:`fault` and
    :meth:`warn` raise one, :meth:`clear` ends it. A raised condition is
    published at once and stays in the status for at least ``hold`` seconds after
    it was last raised, so a single bad sample is seen by every subscriber; its
    end (or a new level) is published at once too. Otherwise the status goes out
    every ``period`` (2 Hz): /diagnostics is for people and the bag.

    Parameters
    ----------
    node : Node
        The owner; its name is the status name and the heartbeat's frame_id.
    hold : float > 0
        Minimum time a condition stays reported after it was last raised [s].
    period : float > 0
        Period of the regular /diagnostics publication [s].
    heartbeat_period : float >= 0
        Smallest interval between two heartbeats [s] (the profile's
        ``heartbeat_period``); :meth:`beat` may be called every cycle.
    """

    def __init__(self, node: Node, heartbeat_period: float, hold: float = 1.0,
                 period: float = 0.5) -> None:
        self._node = node
        self._name = node.get_name()
        self._hold = hold
        self._heartbeat_period = heartbeat_period
        # 20 % slack: a loop whose period equals heartbeat_period beats on every
        # cycle instead of every other one when a cycle comes a little early
        self._beat_interval = 0.8 * heartbeat_period
        self._last_beat = -math.inf
        self._conditions: dict[str, tuple[int, str, float]] = {}
        self._logged: dict[str, float] = {}
        self._values: dict[str, str] = {}
        self._heartbeat = HeaderEncoder(self._name)
        self._hb_pub = node.create_publisher(Header, HEARTBEAT, STREAM_QOS)
        self._diag_pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self._timer = node.create_timer(period, self.publish)

    def beat(self) -> None:
        """Publish the heartbeat, at most once per heartbeat period; call it every cycle.

        The Header goes out as CDR bytes (:class:`~wmds_common.core.cdr.HeaderEncoder`,
        ``frame_id`` = the node's name), stamped with ``time.time_ns()``: the system
        clock, which is what the node's ROS clock reads without simulated time (the
        graph uses none), at a fraction of the cost of ``get_clock().now()``. The
        watchdog judges a stamp's age against its own ROS clock.
        """
        now = _monotonic()
        if now - self._last_beat < self._beat_interval:
            return
        self._last_beat = now
        sec, nanosec = divmod(_time_ns(), 1_000_000_000)
        self._hb_pub.publish(self._heartbeat.encode(sec, nanosec))

    def _raise(self, key: str, level: int, message: str) -> None:
        old = self._conditions.get(key)
        now = time.monotonic()
        self._conditions[key] = (level, message, now)
        # A new condition or a new level is logged and published at once. A new text
        # of an active condition (messages carry live values: "silent for 272 ms")
        # only once per hold time: logging it every cycle costs milliseconds per call
        # (rclpy inspects the caller) and floods /rosout and /diagnostics, which under
        # load makes every node later still. The regular status carries the text.
        if (old is None or old[0] != level
                or (old[1] != message and now - self._logged.get(key, -math.inf) >= self._hold)):
            self._logged[key] = now
            log = self._node.get_logger()
            # Two call sites: rclpy refuses one call site logging at two severities
            # ('Logger severity cannot be changed between calls'), which a condition
            # raised first as WARN then as ERROR would do.
            if level >= ERROR:
                log.error(message)
            else:
                log.warning(message)
            self.publish()

    def fault(self, key: str, message: str) -> None:
        """Raise (or refresh) an ERROR condition: the watchdog trips on it."""
        self._raise(key, ERROR, message)

    def warn(self, key: str, message: str) -> None:
        """Raise (or refresh) a WARN condition (a limit is active, for example)."""
        self._raise(key, WARN, message)

    def clear(self, key: str) -> None:
        """End a condition (it still shows until its hold time has passed).

        The status without it is published at once: a reader sees the condition
        go as soon as it sees it come, not at the next regular publication.
        """
        cond = self._conditions.get(key)
        if cond is not None and time.monotonic() - cond[2] >= self._hold:
            del self._conditions[key]
            self.publish()

    def active(self, key: str) -> bool:
        """True while a condition is reported."""
        return key in self._conditions

    def set_value(self, key: str, value: object) -> None:
        """Report a key-value pair (counters, latencies) with the next status."""
        self._values[key] = str(value)

    @property
    def level(self) -> int:
        """The highest level of the reported conditions (OK when none)."""
        return max((c[0] for c in self._conditions.values()), default=OK)

    def status(self) -> DiagnosticStatus:
        """The node's status as published."""
        ordered = sorted(self._conditions.values(), key=lambda c: -c[0])
        message = '; '.join(c[1] for c in ordered) if ordered else 'OK'
        values = [KeyValue(key=k, value=v) for k, v in self._values.items()]
        return DiagnosticStatus(level=bytes([self.level]), name=self._name, message=message,
                                hardware_id=self._name, values=values)

    def publish(self) -> None:
        """Publish the status now."""
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [self.status()]
        self._diag_pub.publish(msg)


def _plain(value: Any) -> Any:
    """A parameter value as the spec tables expect it: arrays set at run time as lists.

    rclpy hands number arrays of a set-parameters request over as ``array.array``.
    """
    return list(value) if isinstance(value, array.array) else value


def _never_called(msg: Any) -> None:
    """The callback of a sampled subscription (no executor runs it)."""
    raise AssertionError('a sampled subscription was dispatched by an executor')


#: Parameters every node has.
NODE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('sched_priority', 'int',
              "SCHED_FIFO priority of every thread of the node's process, 1 (low) to 98; "
              '0 = the normal time-sharing scheduler (wmds_common.realtime)',
              default=0, lower=0, upper=98, read_only=True),
    ParamSpec('heartbeat_period', 'float',
              'smallest interval between two /wmds/heartbeat messages of the node; the '
              "watchdog's heartbeat_timeout must exceed it by two of its loops [s]",
              lower=0.001, upper=1.0, unit='s', read_only=True),
)


class WmdsNode(Node):
    """Base of the graph's nodes: parameters from a spec table, and a :class:`Health`.

    Subclasses pass their spec table, read ``self.params`` (checked values), call
    ``self.health.beat()`` from their working loop, and may override
    :meth:`refuse_parameter_change`, :meth:`on_parameters_changed` and :meth:`close`.

    Raises
    ------
    ConfigError
        At construction, when the parameters are refused.
    """

    def __init__(self, name: str, specs: Sequence[ParamSpec], **kwargs: Any) -> None:
        self._steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self._sampled_group: SampledCallbackGroup | None = None
        super().__init__(name, **kwargs)
        self._ros_clock = self.get_clock()
        specs = tuple(specs) + tuple(s for s in NODE_SPECS if s not in specs)
        self.specs = {spec.name: spec for spec in specs}
        self.params = declare_parameters(self, specs)
        self.health = Health(self, self.params['heartbeat_period'])
        refused = apply_sched_priority(self.params['sched_priority'])
        if refused:
            self.health.warn('sched_priority', refused)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._closed = False

    def ros_now_ns(self) -> int:
        """The node's ROS time now [ns], what ``get_clock().now().nanoseconds`` gives.

        Without simulated time (the ROS clock's ``ros_time_is_active`` false, as the
        graph runs) that clock reads the system clock, ``time.time_ns()``, which costs
        a thirtieth of building rclpy's ``Time`` (0.07 against 2.5-3.7 µs here); with
        simulated time, the clock itself.
        """
        clock = self._ros_clock
        if clock.ros_time_is_active:
            return clock.now().nanoseconds
        return _time_ns()

    def create_timer(self, timer_period_sec: float, callback: Callable[[], Any],
                     callback_group: Any = None, clock: Clock | None = None,
                     autostart: bool = True) -> Timer:
        """Create a timer on the steady clock, unless ``clock`` names another.

        rclpy's default, the node's ROS clock, is the system clock when no simulated
        time is in use, and a timer on it waits, after the system clock is stepped
        back, until that clock comes back to its next call: a plant stopped
        publishing for the 5 s of such a step. The graph's loops, heartbeats and
        status timers keep their rate on elapsed time, as their deadlines do.
        """
        return super().create_timer(timer_period_sec, callback, callback_group,
                                    self._steady_clock if clock is None else clock, autostart)

    def create_sampled_subscription(self, msg_type: type, topic: str,
                                    qos_profile: QoSProfile | int,
                                    raw: bool = False) -> SampledSubscription:
        """Subscribe without a callback: the node takes the messages when it needs them.

        A real subscription (matched, counted in the graph, its history the QoS
        ``depth``) that no executor waits on: its messages cost no wake-up. Take
        them in the working callback with
        :meth:`~wmds_common.executor.SampledSubscription.take_latest` (an input of
        which only the newest counts: depth 1) or
        :meth:`~wmds_common.executor.SampledSubscription.take_all` (every message,
        in order: a depth that holds what arrives between two takes, with margin).
        ``raw=True`` takes the serialised bytes (CDR, :mod:`wmds_common.core.cdr`).
        """
        if self._sampled_group is None:
            self._sampled_group = SampledCallbackGroup()
        sub = self.create_subscription(msg_type, topic, _never_called, qos_profile,
                                       callback_group=self._sampled_group, raw=raw)
        return SampledSubscription(sub)

    def refuse_parameter_change(self, spec: ParamSpec, value: Any) -> str:
        """Return a reason to refuse a change at run time, or ``''`` to accept it."""
        return ''

    def on_parameters_changed(self, changed: dict[str, Any]) -> None:
        """React to accepted changes (``self.params`` is already updated)."""

    def close(self) -> None:
        """Release resources (buses, files); called once on exit, ROS may be down."""

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            spec = self.specs.get(param.name)
            if spec is None:
                continue
            value = _plain(param.value)
            reason = validate_value(spec, value) or self.refuse_parameter_change(spec, value)
            if reason:
                self.get_logger().warning(f'parameter change refused: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        changed = {p.name: _plain(p.value) for p in params if p.name in self.specs}
        if changed:
            self.params.update(changed)
            self.on_parameters_changed(changed)

    def shutdown(self) -> None:
        """Run :meth:`close` once, then destroy the node."""
        if not self._closed:
            self._closed = True
            try:
                self.close()
            finally:
                self.destroy_node()


def make_executor(context: Context | None = None) -> SingleThreadedExecutor:
    """Return the executor a node spins in: :class:`StreamExecutor` by default.

    ``WMDS_EXECUTOR=stock`` in the environment selects rclpy's own
    :class:`~rclpy.executors.SingleThreadedExecutor` instead (for comparison in
    ``wmds bench``, or to rule the executor out when chasing a problem).
    """
    choice = os.environ.get('WMDS_EXECUTOR', 'stream')
    if choice == 'stock':
        return SingleThreadedExecutor(context=context)
    if choice != 'stream':
        raise ValueError(f'WMDS_EXECUTOR = {choice!r}, must be stream or stock')
    return StreamExecutor(context=context)


class _StopSignals:
    """Python's handlers for SIGINT and SIGTERM: record the signal, raise nothing.

    Installed before ``rclpy.init``, whose own handlers (they shut the context down
    and wake the executor: the spin ends with ExternalShutdownException) call
    these after their work. Python's default SIGINT handler raised
    KeyboardInterrupt wherever the main thread was: inside ``take_message`` while
    it built a message in Python, that came out as ``RuntimeError: Unable to
    convert call argument '0' to Python object``, a traceback and exit code 1.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: Any) -> None:
        self.received = signum

    @staticmethod
    def ignore() -> None:
        """Ignore both from now on: the node is down, the process only exits.

        Python gives the signals their default action back when it finalizes
        (``SIG_DFL``: death by the signal, exit code -2 or -15), before the
        middleware's own clean-up at exit, unless they are ignored.
        """
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


def run_node(factory: Callable[[], WmdsNode], args: list[str] | None = None,
             name: str = 'wmds') -> int:
    """Run one node until SIGINT/SIGTERM; return the process exit code.

    0 after a clean stop (SIGINT or SIGTERM, whenever it comes after the start;
    :class:`_StopSignals`), 2 when the configuration was refused (each problem is
    logged with the parameter, value and rule). Any other exception propagates
    (a crash, exit code 1, that the watchdog sees as a lost heartbeat).
    """
    stop = _StopSignals()
    # UDPv4 only, unless the user has a Fast DDS profile of their own: a participant
    # joining the domain otherwise stops the node for 333 ms (docs/dds-joins.md)
    apply_dds_profile()
    rclpy.init(args=args)
    node: WmdsNode | None = None
    code = 0
    try:
        # The executor before the node: a node may show itself (the recorder beats from
        # its own thread) before its constructor returns, and a SIGINT sent then must
        # not find the executor half made (rclpy's Executor.__init__ refuses a context
        # that is shutting down, and its __del__ then fails on what it never set).
        executor = make_executor()
        node = factory()
        # What the imports and the constructor made lives as long as the process: out of
        # the collector's sight, a full collection no longer walks some 50 000 objects
        # (20-50 ms with every thread of the node stopped, against 50 ms time-outs).
        gc.collect()
        gc.freeze()
        waker = ClockStepWaker(executor, node.get_logger())
        executor.add_node(node)
        try:
            # executor.spin(), not rclpy.spin(): rclpy's loop asks Context.ok() before
            # every turn (27 us of CPU after each sleep here), StreamExecutor where a
            # shutdown can show
            executor.spin()
        finally:
            waker.stop()
            executor.remove_node(node)
    except ConfigError as exc:
        logger = rclpy.logging.get_logger(name)
        for problem in exc.problems:
            logger.error(f'configuration refused: {problem}')
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok() and stop.received is None:
            raise
        # SIGINT/SIGTERM shut the context down while a callback was still publishing
        # (RCLError 'publisher's context is invalid'): that is a clean stop, not a crash.
        # rclpy shuts the context down from a thread of its own, a moment after the
        # signal: hence the signal's own record.
    finally:
        if node is not None:
            node.shutdown()
        rclpy.try_shutdown()
        stop.ignore()
    sys.stdout.flush()
    return code
