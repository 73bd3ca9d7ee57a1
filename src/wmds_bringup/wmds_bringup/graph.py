"""Running the whole graph: one process per node, supervised, armed, stopped in order.

:class:`GraphRunner` executes a :class:`~wmds_bringup.core.session.SessionPlan`:

1. start every node in its own process (``ros2 run`` where the ROS 2 CLI exists,
   else the installed executable, see :func:`wmds_common.process.resolve_executable`),
   with the profile as ``--params-file`` and the plan's ``-p`` overrides; each
   output line is printed with the node's name in front;
2. wait for every node's heartbeat and for the watchdog's state;
3. arm the watchdog (``/safety/arm``) and wait until the relay is closed;
4. start the manoeuvre (``/vehicle_input/start``), wait for ``/vehicle/done``
   and for the session's duration, watching for a crashed node and a trip;
5. stop in order (``STOP_ORDER``): vehicle_input, mca, motion_control (the
   input stops, the torque goes to zero), then the watchdog is tripped
   (inverters locked, relay open) unless it already is, then can_bridge,
   watchdog, plant, and the recorder last (the bag is finalised).

The runner watches the graph through :class:`GraphMonitor`, an rclpy node of its
own on its own context (the domain is the environment's ``ROS_DOMAIN_ID``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import contextlib
from dataclasses import dataclass, field
import enum
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Any, TextIO

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool, Header
from std_srvs.srv import Trigger
from wmds_common.background import BackgroundNode
from wmds_common.core.profiles import load_profile
from wmds_common.process import NodeProcess
from wmds_common.stall_monitor import (EXPLAINS_TRIP, of_the_host, split, Stall,
                                       stall_explaining, StallMonitor, summarise,
                                       TIMING_TRIP_CAUSES)
import wmds_common.topics as topics

from .core.session import SessionPlan
from .core.supervision import trip_timeout
from .live_view import LIVE_FAILED, LIVE_STARTED

__all__ = ['ExitCode', 'SafetyView', 'parse_safety_state', 'GraphProcess', 'GraphMonitor',
           'GraphRunner', 'SessionResult', 'ros2_cli', 'PLATFORM_STALL_AT_TRIP']

#: The runner's line when a stall of the whole machine explains a trip
#: (:mod:`wmds_common.stall_monitor`); tests re-run such a session.
PLATFORM_STALL_AT_TRIP = 'platform stall at the trip'

#: The runner's line, at the end, listing each host stall long enough to explain a
#: trip: ``<start, system time [s]> (<length> ms)``, comma-separated. Tests leave
#: these spans out of what they judge of the closed loop.
LONG_HOST_STALLS = f'host stalls of {EXPLAINS_TRIP * 1e3:g} ms or more (start [s], length)'


#: Nodes whose heartbeat is awaited before the next ones start (see GraphRunner.start).
START_BEFORE_THE_REST = ('plant',)

#: How long a node may take to go after SIGKILL before the runner gives up on it [s].
KILL_WAIT = 30.0
#: GraphProcess.stop's code for a process that outlived SIGKILL by KILL_WAIT.
STILL_RUNNING = -1000

#: How long the watchdog must have been ready to arm, without a break, before the
#: runner arms it [s] (see GraphRunner.wait_until_up).
READY_SETTLE = 1.0


class ExitCode(enum.IntEnum):
    """Exit codes of ``wmds run`` (and ``wmds demo``)."""

    OK = 0
    FAILED = 1          # the graph did not come up, arming refused, a step timed out
    USAGE = 2           # a bad argument or profile
    NODE_CRASHED = 3    # a node exited while the session ran (named in the output)
    TRIPPED = 4         # the watchdog tripped during the session (cause printed)
    INTERRUPTED = 130   # Ctrl-C / SIGTERM (the graph was still stopped in order)


def ros2_cli() -> str | None:
    """Path of the ``ros2`` command, or None where the ROS 2 CLI is not installed."""
    return shutil.which('ros2')


@dataclass(frozen=True, slots=True)
class SafetyView:
    """What the runner reads from one /safety/state message."""

    state: str           # 'DISARMED', 'ARMED', 'TRIPPED' or '' when not found
    cause: str           # trip cause ('' when none)
    message: str         # the status message as sent
    values: dict[str, str] = field(default_factory=dict)

    @property
    def ready(self) -> bool:
        """True when the watchdog says it would accept an arm request."""
        for key in ('ready', 'arm_ready', 'armable', 'can_arm'):
            if key in self.values:
                return self.values[key].strip().lower() in ('true', '1', 'yes')
        return self.state == 'DISARMED'


_STATES = ('TRIPPED', 'DISARMED', 'ARMED')


def parse_safety_state(msg: DiagnosticArray) -> SafetyView:
    """Read the watchdog's state, trip cause and values out of /safety/state."""
    if not msg.status:
        return SafetyView('', '', '')
    status = msg.status[0]
    values = {kv.key: kv.value for kv in status.values}
    state = values.get('state', '').strip().upper()
    if state not in _STATES:
        words = status.message.upper().replace(':', ' ').replace(',', ' ').split()
        state = next((s for s in _STATES if s in words), '')
    cause = ''
    for key in ('trip_message', 'trip_cause', 'cause'):
        if values.get(key):
            cause = values[key]
            if key == 'trip_cause' and values.get('trip_detail'):
                cause += f': {values["trip_detail"]}'
            break
    if not cause and state == 'TRIPPED':
        cause = status.message
    return SafetyView(state, cause, status.message, values)


#: Module-level name: inside GraphProcess, ``signal`` is the method.
_SIGINT = signal.SIGINT


class GraphProcess(NodeProcess):
    """A node process started through ``ros2 run`` (where it exists) or directly.

    Signals go to the process group (``ros2 run`` itself is a parent process), and
    an optional command prefix (``ros2 run --prefix`` semantics: ``ip netns exec
    ns``, ``taskset -c 1``) runs before the executable.
    """

    def __init__(self, package: str, executable: str, params_files: Sequence[Path],
                 overrides: Mapping[str, object], env: Mapping[str, str],
                 on_line: Callable[[str], None], prefix: Sequence[str] = (),
                 use_ros2_cli: bool | None = None) -> None:
        super().__init__(package, executable, params_files, overrides, env, on_line)
        ros2 = ros2_cli() if use_ros2_cli is None or use_ros2_cli else None
        if ros2:
            # the same arguments NodeProcess built, after `ros2 run <package> <executable>`
            self.command = [ros2, 'run', package, executable] + self.command[1:]
        self.command = list(prefix) + self.command
        self.stop_code: int | None = None

    def signal(self, sig: int) -> None:
        """Send a signal to the node's process group."""
        if self.alive():
            try:
                os.killpg(self.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = 10.0, sig: int = _SIGINT) -> int:
        """SIGINT to the group, SIGKILL after ``timeout``; return the exit code.

        Never raises: a process that outlives SIGKILL by ``KILL_WAIT`` (stuck in the
        kernel, e.g. on I/O) is returned as :data:`STILL_RUNNING`, so that the runner
        still stops every other node and says which one is left.
        """
        if self.proc is None:
            return 0
        if self.proc.poll() is None:
            self.signal(signal.SIGCONT)
            self.signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                try:
                    self.proc.wait(KILL_WAIT)
                except subprocess.TimeoutExpired:
                    return STILL_RUNNING
        if self._reader is not None:
            self._reader.join(2.0)
        self.stop_code = self.proc.returncode
        return self.proc.returncode


class GraphMonitor(BackgroundNode):
    """The runner's own view of the graph: heartbeats, safety state, done flag.

    Parameters
    ----------
    domain_id : int or None
        ROS domain; None: ``ROS_DOMAIN_ID`` from the environment (0 when unset).
    """

    def __init__(self, domain_id: int | None = None) -> None:
        if domain_id is None:
            domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
        super().__init__('wmds_run', domain_id)
        self._lock = threading.Lock()
        self.heartbeats: dict[str, float] = {}
        self.safety: SafetyView | None = None
        self.safety_history: list[tuple[float, SafetyView]] = []
        self.done = False
        self.relay_closed: bool | None = None
        self.safety_stop: bool | None = None
        self.drive_status: DiagnosticArray | None = None
        self.drive_status_time = 0.0
        node = self.node
        self._heartbeat_sub = node.create_subscription(Header, topics.HEARTBEAT,
                                                       self._on_heartbeat, topics.STREAM_QOS)
        node.create_subscription(DiagnosticArray, topics.SAFETY_STATE, self._on_safety, 10)
        node.create_subscription(Bool, topics.VEHICLE_DONE, self._on_done, topics.LATCHED_QOS)
        node.create_subscription(Bool, topics.RELAY_CLOSED, self._on_relay, topics.LATCHED_QOS)
        node.create_subscription(Bool, topics.SAFETY_STOP, self._on_stop, topics.LATCHED_QOS)
        node.create_subscription(DiagnosticArray, topics.DRIVE_STATUS, self._on_drive, 10)

    def _on_heartbeat(self, msg: Header) -> None:
        with self._lock:
            self.heartbeats[msg.frame_id] = time.monotonic()

    def _on_safety(self, msg: DiagnosticArray) -> None:
        view = parse_safety_state(msg)
        with self._lock:
            previous = self.safety
            self.safety = view
            if previous is None or previous.state != view.state or previous.cause != view.cause:
                self.safety_history.append((time.monotonic(), view))

    def _on_done(self, msg: Bool) -> None:
        with self._lock:
            self.done = self.done or bool(msg.data)

    def _on_relay(self, msg: Bool) -> None:
        with self._lock:
            self.relay_closed = bool(msg.data)

    def _on_stop(self, msg: Bool) -> None:
        with self._lock:
            self.safety_stop = bool(msg.data)

    def _on_drive(self, msg: DiagnosticArray) -> None:
        with self._lock:
            self.drive_status = msg
            self.drive_status_time = time.monotonic()

    def stop_heartbeats(self) -> None:
        """Stop receiving /wmds/heartbeat (once the graph is up the watchdog supervises it)."""
        if self._heartbeat_sub is not None:
            self.node.destroy_subscription(self._heartbeat_sub)
            self._heartbeat_sub = None

    def heartbeat_age(self, name: str) -> float:
        """Seconds since the last heartbeat of ``name`` (inf if none yet)."""
        with self._lock:
            last = self.heartbeats.get(name)
        return float('inf') if last is None else time.monotonic() - last

    def state(self) -> SafetyView | None:
        """The latest /safety/state."""
        with self._lock:
            return self.safety

    def inverters_enabled(self) -> list[bool] | None:
        """Per-inverter 'enabled' flag from the latest /drive/status (None if unknown)."""
        with self._lock:
            msg = self.drive_status
        if msg is None:
            return None
        flags = []
        for status in msg.status:
            values = {kv.key: kv.value.strip().lower() for kv in status.values}
            if 'enabled' not in values:
                return None
            flags.append(values['enabled'] in ('true', '1', 'yes'))
        return flags

    def trigger(self, service: str, timeout: float = 10.0) -> Trigger.Response:
        """Call a std_srvs/Trigger service; raises TimeoutError."""
        return self.call(Trigger, service, timeout=timeout)


@dataclass
class SessionResult:
    """How a session ended."""

    code: ExitCode = ExitCode.OK
    reason: str = ''
    trip_cause: str = ''
    crashed: list[str] = field(default_factory=list)
    exit_codes: dict[str, int] = field(default_factory=dict)
    started_at: float | None = None     # monotonic time of the manoeuvre start
    done_after: float | None = None     # manoeuvre length seen by the runner [s]
    events: list[tuple[float, str]] = field(default_factory=list)
    platform_stalls: list[Stall] = field(default_factory=list)   # the machine's, not the graph's
    trip_explained_by: Stall | None = None  # a platform stall that the trip followed
    trip_stamp: float | None = None     # system time of the trip, the watchdog's [s]

    def fail(self, code: ExitCode, reason: str) -> None:
        """Record the first failure (later ones do not overwrite it)."""
        if self.code == ExitCode.OK:
            self.code, self.reason = code, reason


class _StopSessionError(Exception):
    """Internal: the session cannot continue (the result holds why)."""


class GraphRunner:
    """Start, supervise and stop the nodes of one session.

    Parameters
    ----------
    plan : SessionPlan
        Nodes and overrides.
    profile : Path
        The parameter file every node gets.
    env : mapping or None
        Environment of the node processes (default: this process's).
    out : text stream
        Where the runner writes its own lines (and the nodes' prefixed lines).
    prefixes : mapping
        Per node, a command prefix (``ros2 run --prefix`` semantics).
    use_ros2_cli : bool or None
        Force (True) or avoid (False) ``ros2 run``; None: use it where it exists.
    startup_timeout : float > 0
        Time for every node to send its heartbeat [s].
    stall_monitor : bool
        Watch for stalls of the whole machine during the session
        (:class:`~wmds_common.stall_monitor.StallMonitor`): they are reported at the
        end, and a trip on a timing cause that follows one is said to.
    stall_threshold : float > 0
        A probe's wake-up this late is a stall [s] (``wmds bench``: half an input
        period, the delay that makes a cycle miss).
    """

    def __init__(self, plan: SessionPlan, profile: Path, env: Mapping[str, str] | None = None,
                 out: TextIO | None = None, prefixes: Mapping[str, Sequence[str]] | None = None,
                 use_ros2_cli: bool | None = None, startup_timeout: float = 90.0,
                 quiet_nodes: bool = False, stall_monitor: bool = True,
                 stall_threshold: float = 0.005) -> None:
        self.plan = plan
        self.profile = profile
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.out = out or sys.stdout
        #: Why the output failed (then the session stops in order), None while it works.
        self.output_lost: str | None = None
        self.prefixes = dict(prefixes or {})
        self.use_ros2_cli = use_ros2_cli
        self.startup_timeout = startup_timeout
        self.quiet_nodes = quiet_nodes
        self.processes: dict[str, GraphProcess] = {}
        self.monitor: GraphMonitor | None = None
        self.stall_monitor = StallMonitor(threshold=stall_threshold,
                                          period=min(0.002, stall_threshold / 2)
                                          ) if stall_monitor else None
        self.result = SessionResult()
        self.interrupted = threading.Event()
        self._stopping: set[str] = set()
        self._second_interrupt = False
        self._width = max(len(n) for n in plan.names)
        self._print_lock = threading.RLock()   # a signal handler may say while a line is out
        self._t0 = time.monotonic()
        self._profile_sections: dict[str, dict[str, Any]] | None = None

    # -- output -------------------------------------------------------------------------

    def say(self, text: str) -> None:
        """Print one line of the runner's own."""
        self._write(f'[{"wmds run":<{self._width}}] {text}')
        self.result.events.append((time.monotonic(), text))

    def _printer(self, name: str) -> Callable[[str], None]:
        def show(line: str) -> None:
            if not self.quiet_nodes:
                self._write(f'[{name:<{self._width}}] {line}')
        return show

    def _write(self, line: str) -> None:
        """One line to the output; when it is gone, stop the session in order.

        The output is the operator's view of the session: when it fails (a closed
        pipe, ``wmds run | head``, a terminal gone with its SSH connection), the
        session is stopped as on Ctrl-C, silently, instead of the runner dying
        with its nodes left running, armed.
        """
        with self._print_lock:
            if self.output_lost is not None:
                return
            try:
                print(line, file=self.out, flush=True)
                return
            except (OSError, ValueError) as exc:   # ValueError: the file was closed
                self.output_lost = f'{type(exc).__name__}: {exc}'
        text = f'output lost ({self.output_lost}): stopping in order'
        self.result.events.append((time.monotonic(), text))
        with contextlib.suppress(OSError, ValueError):
            print(f'wmds run: {text}', file=sys.stderr, flush=True)
        self.interrupt()

    # -- the session --------------------------------------------------------------------

    def run(self, duration: float = 0.0, done_timeout: float | None = None,
            wait_done: bool = True, on_playing: Callable[[], None] | None = None,
            before_stop: Callable[[], None] | None = None,
            before_arm: Callable[[], None] | None = None) -> SessionResult:
        """Run the whole session (start, arm, play, stop in order); never raises on a fault.

        Parameters
        ----------
        duration : float >= 0
            Least session length from the manoeuvre start [s].
        done_timeout : float or None
            Longest wait for /vehicle/done after the start [s]; None: no limit.
        wait_done : bool
            False: end after ``duration`` even if the manoeuvre goes on (benchmarks).
        on_playing : callable or None
            Called once the manoeuvre has started (benchmarks start measuring).
        before_stop : callable or None
            Called before the shutdown begins (benchmarks stop measuring).
        before_arm : callable or None
            Called once every node is up, before arming (e.g. :meth:`restart`).
        """
        for warning in self.plan.warnings:     # every command's sessions say them
            self.say(f'warning: {warning}')
        try:
            self.start()
            self.wait_until_up()
            if before_arm is not None:
                before_arm()
            self.arm()
            self.play(duration, done_timeout, wait_done, on_playing)
        except _StopSessionError:
            pass
        except Exception as exc:  # noqa: BLE001 - report it, then still stop in order
            self.result.fail(ExitCode.FAILED, f'runner error: {type(exc).__name__}: {exc}')
        finally:
            if before_stop is not None:
                try:
                    before_stop()
                except Exception as exc:  # noqa: BLE001 - the graph must still be stopped
                    self.say(f'before_stop failed: {type(exc).__name__}: {exc}')
            self.shutdown()
        return self.result

    def start(self) -> None:
        """Start the monitor and every node process, in the plan's order.

        The nodes after the plant start once the plant's heartbeat came: its
        emulated inverters and relay module must be on the bus before the
        can_bridge sends its start-up writes (CAN time-out, the cyclic feedback
        requests, sent once) and the watchdog its keep-alives, as the real devices
        are powered before the PCs start the graph.
        """
        self.monitor = GraphMonitor(int(self.env.get('ROS_DOMAIN_ID', '0') or 0))
        if self.stall_monitor is not None:
            self.stall_monitor.start()
            if not self.stall_monitor.realtime:
                why = '; '.join(sorted({w for w in self.stall_monitor.refusals.values() if w}))
                self.say(f'platform stall monitor not real-time ({why}): its stalls include '
                         'ordinary scheduling delays and explain no trip')
        for node in self.plan.nodes:
            proc = GraphProcess(node.package, node.name, [self.profile], node.overrides,
                                self.env, self._printer(node.name),
                                prefix=self.prefixes.get(node.name, ()),
                                use_ros2_cli=self.use_ros2_cli)
            self.processes[node.name] = proc
            proc.start()
            if node.name in START_BEFORE_THE_REST:
                self._wait(lambda n=node.name, m=self.monitor: m.heartbeat_age(n) < 1.0,
                           self.startup_timeout, f'the heartbeat of {node.name}')
        how = 'ros2 run' if ros2_cli() and self.use_ros2_cli is not False else 'executables'
        self.say(f'started {len(self.processes)} nodes ({how}): '
                 f'{", ".join(self.processes)}; profile {self.profile}')

    def check(self) -> None:
        """Raise _StopSessionError when a node died, the watchdog tripped or Ctrl-C came.

        A dead node is named first: it is the cause, a trip it led to (lost
        heartbeat) the consequence.
        """
        view = self.monitor.state() if self.monitor else None
        tripped = view is not None and view.state == 'TRIPPED'
        if tripped:
            time.sleep(0.2)  # a crash that caused the trip: let its exit be seen
        dead = [n for n, p in self.processes.items() if n not in self._stopping and not p.alive()]
        for name in dead:
            proc = self.processes[name]
            if proc._reader is not None:  # noqa: SLF001 - the last lines of a dead process
                proc._reader.join(2.0)  # noqa: SLF001
            self.result.crashed.append(name)
            tail = '\n'.join(proc.lines[-15:])
            self.say(f'node {name} exited with code {proc.returncode} during the session; '
                     f'its last output:\n{tail}')
        if dead:
            codes = ', '.join(f'{n} (exit code {self.processes[n].returncode})' for n in dead)
            self.result.fail(ExitCode.NODE_CRASHED, f'node crashed: {codes}')
            if tripped:
                self._report_trip(view)
            raise _StopSessionError
        if tripped:
            self._report_trip(view)
            self.result.fail(ExitCode.TRIPPED, f'tripped: {view.cause}')
            raise _StopSessionError
        if self.interrupted.is_set():
            self.say('interrupted: stopping the graph in order')
            self.result.fail(ExitCode.INTERRUPTED, 'interrupted')
            raise _StopSessionError

    def _report_trip(self, view: SafetyView) -> None:
        """Print the trip cause, and the platform stall it followed if there is one."""
        self.result.trip_cause = view.cause
        self.say(f'watchdog TRIPPED: {view.cause}')
        try:
            self.result.trip_stamp = float(view.values.get('trip_stamp', ''))
        except ValueError:
            pass
        monitor = self.stall_monitor
        if monitor is None or not monitor.realtime:
            return
        trip_time = self.result.trip_stamp
        if view.values.get('trip_cause', '') not in TIMING_TRIP_CAUSES or trip_time is None:
            return
        cause = view.values.get('trip_cause', '')
        timeout = trip_timeout(cause, self._session_param)
        if timeout is None:
            return
        time.sleep(0.1)  # the probes' lines of a stall that just ended
        stalls = monitor.stalls()
        stall = stall_explaining(stalls, trip_time, min_late=timeout)
        if stall is None:
            near = [x for x in stalls if trip_time - 1.0 <= x.end <= trip_time + 0.1]
            if near:
                self.say(f'stalls of this machine in the second before the trip (none '
                         f'as long as the {timeout * 1e3:g} ms time-out of {cause}): '
                         + ', '.join(
                             f'{"host" if of_the_host(x, stalls) else "queued"} '
                             f'{x.late * 1e3:.0f} ms '
                             f'at {x.end - trip_time:+.2f} s' for x in near))
            return
        self.result.trip_explained_by = stall
        after = trip_time - stall.end
        when = f'{after * 1e3:.0f} ms after it ended' if after > 0 else 'while it lasted'
        self.say(f'{PLATFORM_STALL_AT_TRIP}: this machine held every process on CPU '
                 f'{stall.cpu} up for {stall.late * 1e3:.0f} ms (a SCHED_FIFO {monitor.priority} '
                 f'probe that does nothing else woke that late), longer than the '
                 f'{timeout * 1e3:g} ms time-out of {cause}; the trip came {when}. A '
                 'pause of the host or the hardware, not of the graph (docs/realtime.md, "When '
                 'the machine stalls")')

    def _session_param(self, section: str, name: str) -> float | None:
        """A parameter as this session runs it: the node's override, its section, '/**'."""
        if self._profile_sections is None:
            self._profile_sections = load_profile(self.profile).sections
        sections = self._profile_sections
        shared = sections.get('/**', {})
        if section == '/**':
            return shared.get(name)
        if section in self.plan.names and name in self.plan.node(section).overrides:
            return self.plan.node(section).overrides[name]
        return sections.get(section, {}).get(name, shared.get(name))

    def _wait(self, condition: Callable[[], bool], timeout: float, what: str,
              progress: Callable[[], str] | None = None) -> None:
        deadline = time.monotonic() + timeout
        next_progress = time.monotonic() + 10.0
        while not condition():
            self.check()
            if time.monotonic() > deadline:
                self.result.fail(ExitCode.FAILED, f'timed out after {timeout:g} s waiting for '
                                 f'{what}')
                self.say(self.result.reason)
                raise _StopSessionError
            if progress is not None and time.monotonic() > next_progress:
                self.say(progress())
                next_progress += 10.0
            time.sleep(0.05)

    def wait_until_up(self) -> None:
        """Wait for every node's heartbeat and for the watchdog's state."""
        assert self.monitor is not None
        monitor = self.monitor

        def missing() -> list[str]:
            return [n for n in self.processes if monitor.heartbeat_age(n) > 1.0]

        self._wait(lambda: not missing(), self.startup_timeout, 'the heartbeats',
                   lambda: f'waiting for the heartbeats of {", ".join(missing())}')
        self.say(f'every node is up ({len(self.processes)} heartbeats)')
        self.announce_live()
        monitor.stop_heartbeats()  # ~1400 messages/s: from here on the watchdog's job
        self._wait_ready_to_arm()

    def _wait_ready_to_arm(self) -> None:
        """Wait until the watchdog has been ready to arm for READY_SETTLE without a break."""
        monitor = self.monitor
        assert monitor is not None
        if 'watchdog' in self.processes:
            # Ready for READY_SETTLE without a break: a node's first ERROR (mca: no
            # /wmds/odom yet, because its reader matched the plant after its first
            # input) can reach the watchdog just after its first heartbeat did, and
            # would trip a watchdog armed in between.
            ready_since: float | None = None

            def settled() -> bool:
                nonlocal ready_since
                view = monitor.state()
                if view is None or not view.ready:
                    ready_since = None
                    return False
                if ready_since is None:
                    ready_since = time.monotonic()
                return time.monotonic() - ready_since >= READY_SETTLE

            self._wait(settled, 60.0, 'the watchdog to be ready to arm',
                       lambda: f'watchdog: {monitor.state().message if monitor.state() else "-"}')

    def announce_live(self, timeout: float = 5.0) -> None:
        """Say where the recorder's live view is (or why there is none), once it is up.

        Only when the plan leaves the view on (``wmds run --live``); the recorder
        says it in its log line (:data:`~wmds_bringup.live_view.LIVE_STARTED`).
        """
        proc = self.processes.get('recorder')
        if proc is None or self.plan.node('recorder').overrides.get('live_port') in (0, '0'):
            return
        deadline = time.monotonic() + timeout
        while True:
            for line in list(proc.lines):
                if LIVE_STARTED in line:
                    where = line.split(LIVE_STARTED, 1)[1].split()[0]
                    self.say(f'live view: {where} (Foxglove: Open connection, Foxglove '
                             'WebSocket; layout config/foxglove/wmds_session.json)')
                    return
                if LIVE_FAILED in line:
                    self.say(f'no live view: {line.split(LIVE_FAILED, 1)[1].lstrip(": ")}')
                    return
            if time.monotonic() > deadline:
                self.say('no live view: the recorder did not say where it serves it')
                return
            time.sleep(0.05)

    def restart(self, name: str) -> int:
        """Stop node ``name`` and start it again, while DISARMED; wait until armable.

        As a person restarts a node on the prototype: its participant leaves the
        domain and a new one joins. Armed, the watchdog trips on the lost heartbeat
        (as it must), so this is for a DISARMED graph. Returns the old process's
        exit code.
        """
        old = self.processes[name]
        node = self.plan.node(name)
        self._stopping.add(name)
        code = old.stop(timeout=10.0)
        proc = GraphProcess(node.package, node.name, [self.profile], node.overrides,
                            self.env, self._printer(node.name),
                            prefix=self.prefixes.get(node.name, ()),
                            use_ros2_cli=self.use_ros2_cli)
        self.processes[name] = proc
        proc.start()
        self._stopping.discard(name)
        self.say(f'restarted {name} (exit code {code}), pid {proc.pid}')
        self._wait_ready_to_arm()
        return code

    def arm(self, timeout: float = 30.0) -> None:
        """Arm the watchdog and wait until it is ARMED and the relay holds."""
        assert self.monitor is not None
        if 'watchdog' not in self.processes:
            return
        monitor = self.monitor
        deadline = time.monotonic() + timeout
        while True:
            self.check()
            response = monitor.trigger(topics.SRV_ARM, timeout=10.0)
            if response.success:
                break
            if time.monotonic() > deadline:
                self.result.fail(ExitCode.FAILED, f'arming refused: {response.message}')
                self.say(self.result.reason)
                raise _StopSessionError
            self.say(f'arming refused, retrying: {response.message}')
            time.sleep(1.0)
        self._wait(lambda: monitor.state() is not None and monitor.state().state == 'ARMED',
                   10.0, 'ARMED on /safety/state')
        self._wait(lambda: monitor.relay_closed is True, 10.0,
                   'the clamp relay to close (/safety/relay_closed)')
        closed_at = time.monotonic()
        if 'can_bridge' not in self.processes:
            self.say('ARMED, relay closed')
            return
        # The bridge runs the enable sequence once /safety/stop is false, and the lifting
        # units need brake_reset_delay to put the base back on its wheels: a manoeuvre
        # started earlier spins the wheels of a base that stands on its pads, and the
        # PI winds up until the pads lift (a jolt of several m/s²).
        self._wait(lambda: all(monitor.inverters_enabled() or [False]),
                   10.0, 'the inverters to be enabled (/drive/status)',
                   lambda: f'enabled: {monitor.inverters_enabled()}')
        lift = self.plan.brake_lift_time
        self._wait(lambda: time.monotonic() - closed_at >= lift, lift + 1.0,
                   f'the lifting brake (brake_reset_delay {lift:g} s)')
        self.say(f'ARMED, relay closed, inverters enabled, on the wheels '
                 f'(brake_reset_delay {lift:g} s)')

    def play(self, duration: float, done_timeout: float | None, wait_done: bool = True,
             on_playing: Callable[[], None] | None = None) -> None:
        """Start the manoeuvre, wait for its end and for ``duration``.

        ``duration`` counts from the return of ``on_playing`` (at once without one): a
        benchmark's measuring window opened in the callback is never cut short by the
        callback's own time.
        """
        assert self.monitor is not None
        monitor = self.monitor
        response = monitor.trigger('/vehicle_input/start', timeout=10.0)
        if not response.success:
            self.result.fail(ExitCode.FAILED, f'vehicle_input refused to start: '
                             f'{response.message}')
            self.say(self.result.reason)
            raise _StopSessionError
        t0 = time.monotonic()
        self.result.started_at = t0
        self.say(f'manoeuvre started ({response.message or "ok"})')
        if on_playing is not None:
            on_playing()
        t_duration = time.monotonic()
        tty = hasattr(self.out, 'isatty') and self.out.isatty()

        def finished() -> bool:
            if monitor.done and self.result.done_after is None:
                self.result.done_after = time.monotonic() - t0
                self.say(f'manoeuvre done after {self.result.done_after:.1f} s')
            return (monitor.done or not wait_done) and time.monotonic() - t_duration >= duration

        def progress() -> str:
            view = monitor.state()
            return (f't = {time.monotonic() - t_duration:.0f} s of {max(duration, 0.0):g} s, '
                    f'watchdog {view.state if view else "?"}'
                    + ('' if monitor.done else ', manoeuvre running'))

        self._wait(finished, float('inf') if done_timeout is None else done_timeout + duration,
                   '/vehicle/done', progress if tty or duration > 30.0 else None)
        self.say('session complete')

    # -- shutdown -----------------------------------------------------------------------

    def _trip_for_shutdown(self) -> None:
        """Put the safety chain in its safe state: watchdog not ARMED, relay open."""
        monitor = self.monitor
        if monitor is None or 'watchdog' not in self.processes:
            return
        proc = self.processes['watchdog']
        if not proc.alive():
            return
        view = monitor.state()
        if view is not None and view.state == 'ARMED':
            try:
                response = monitor.trigger(topics.SRV_TRIP, timeout=5.0)
                self.say(f'session end: watchdog tripped on request ({response.message})')
            except TimeoutError as exc:
                self.say(f'session end: could not trip the watchdog: {exc}')
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            if monitor.safety_stop is True and monitor.relay_closed is not True:
                break
            time.sleep(0.05)
        else:
            self.say(f'warning: after the trip /safety/stop = {monitor.safety_stop}, '
                     f'/safety/relay_closed = {monitor.relay_closed}')
        # Give the bridge time to command zero torque and lock (it follows /safety/stop).
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            enabled = monitor.inverters_enabled()
            if enabled is None or not any(enabled):
                break
            time.sleep(0.05)
        enabled = monitor.inverters_enabled()
        if enabled is not None and any(enabled):
            self.say(f'warning: inverters still enabled after the trip: {enabled}')
        state = monitor.state()
        self.say(f'safe state: watchdog {state.state if state else "?"}, relay '
                 f'{"open" if monitor.relay_closed is not True else "CLOSED"}'
                 + ('' if enabled is None else ', inverters locked' if not any(enabled)
                    else ''))

    def shutdown(self) -> None:
        """Trip the watchdog on request, then stop every node in STOP_ORDER.

        The trip comes first, while the chain still runs: /safety/stop makes the
        bridge command zero torque and lock the inverters, and the relay opens (the
        pads hold the base). Stopping vehicle_input first would end the chain's
        heartbeats and make the watchdog trip on its own, with an ERROR naming a
        node that did nothing wrong.
        """
        self._trip_for_shutdown()
        for name in self.plan.stop_order():
            proc = self.processes.get(name)
            if proc is None:
                continue
            self._stopping.add(name)
            was_alive = proc.alive()
            hurry = self._second_interrupt
            timeout = 2.0 if hurry else (30.0 if name == 'recorder' else 10.0)
            code = proc.stop(timeout=timeout)
            self.result.exit_codes[name] = code
            if code == STILL_RUNNING:
                self.say(f'node {name} (pid {proc.pid}) still runs {KILL_WAIT:g} s after '
                         'SIGKILL (stuck in the kernel?): stopping the others; kill it by hand')
                self.result.fail(ExitCode.NODE_CRASHED, f'node {name} did not stop')
                continue
            if was_alive and code not in (0, -signal.SIGINT):
                self.say(f'node {name} exited with code {code} when stopped')
                if name not in self.result.crashed:
                    self.result.crashed.append(name)
                self.result.fail(ExitCode.NODE_CRASHED,
                                 f'node {name} exited with code {code} when stopped')
            elif was_alive:
                self.say(f'stopped {name}')
        if self.monitor is not None:
            self.monitor.close()
            self.monitor = None
        if self.stall_monitor is not None and self.stall_monitor.started:
            stalls = self.stall_monitor.stop()
            self.result.platform_stalls = stalls
            self.say(f'platform stalls of {self.stall_monitor.threshold * 1e3:g} ms or more '
                     f'during the session: {summarise(stalls)}')
            long = [x for x in split(stalls)[0] if x.late >= EXPLAINS_TRIP]
            if long:
                self.say(f'{LONG_HOST_STALLS}: ' + ', '.join(
                    f'{x.start:.3f} ({x.late * 1e3:.0f} ms)' for x in long))

    def interrupt(self) -> None:
        """Ctrl-C: stop the session in order (a second one shortens the waits)."""
        if self.interrupted.is_set():
            self._second_interrupt = True
        self.interrupted.set()
