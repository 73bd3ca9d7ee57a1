"""The can_bridge process against emulated inverters over a real python-can bus.

Every test runs on ``wmds_multicast`` (its own group) and, where the kernel has a
``vcan0`` (the VM run of ``make test``), again on ``socketcan``/``vcan0``: the
back2back pattern. The inverters are the plant's emulation on the bus
(:class:`wmds_sim.testing.InverterBus`, on ideal axes).
"""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import subprocess
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from wmds_common.core.can_errors import encode_error_frame
from wmds_common.core.profiles import load_profile
from wmds_common.process import NodeProcess
from wmds_common.testing import Probe
from wmds_common.topics import (
    DIAGNOSTICS,
    DRIVE_JOINT_STATES,
    DRIVE_STATUS,
    LATCHED_QOS,
    SAFETY_STOP,
    WHEEL_CMD,
    WHEEL_JOINTS,
)
from wmds_drive_can.core import bamocar
from wmds_drive_can.core.bamocar import Reg
from wmds_drive_can.testing import stretched_bridge_params
from wmds_sim.testing import InverterBus

PROFILE = load_profile('prototype').for_node('can_bridge')
RX = list(PROFILE['inverter_rx_ids'])
TX = list(PROFILE['inverter_tx_ids'])
FEEDBACK = [0x30, 0x6D, 0xA0, 0x20, 0x40, 0x8F, 0xEB, 0x49]

#: Slow machines (the VM under software emulation) stretch every wait by this factor.
SCALE = float(os.environ.get('WMDS_TEST_TIMEOUT_SCALE', '1'))


STRETCHED = stretched_bridge_params(SCALE)
TIMING = {**PROFILE, **STRETCHED}
TIMEOUT_MS = TIMING['inverter_can_timeout_ms']
PERIODS = list(TIMING['feedback_periods_ms'])
TORQUES = (100.0, -200.0, 300.0)
STEER = (0.1, 0.2, -0.3)

LOCK = bytes.fromhex('510400')
ENABLE = bytes.fromhex('510000')
ZERO = bytes.fromhex('900000')
CLEAR = bytes.fromhex('8e0000')
SET_TIMEOUT = bamocar.encode_command(Reg.CAN_TIMEOUT, TIMEOUT_MS)
#: The one-off reads of poll_registers (IGBT and air temperature), between the others.
POLLS = (bytes.fromhex('3d4a00'), bytes.fromhex('3d4b00'))


def _last_write(responder: InverterBus, i: int) -> bytes | None:
    """The last frame inverter ``i`` got other than a poll (the polls run on their own)."""
    return next((d for _, d in reversed(responder.frames(i)) if d not in POLLS), None)


def _vcan_available() -> bool:
    return Path('/sys/class/net/vcan0').exists()


@pytest.fixture(params=['wmds_multicast', 'socketcan'])
def bus(request: pytest.FixtureRequest, can_channel: str) -> dict[str, Any]:
    """The bus parameters of one run: wmds_multicast everywhere, socketcan where vcan0 is."""
    if request.param == 'socketcan':
        if not _vcan_available():
            pytest.skip('no vcan0 on this kernel (the VM run of make test covers socketcan)')
        return {'can_interface': 'socketcan', 'can_channel': 'vcan0', 'can_bitrate': 500000}
    return {'can_interface': 'wmds_multicast', 'can_channel': can_channel,
            'can_bitrate': 500000}


@pytest.fixture
def responder(bus: dict[str, Any]) -> Iterator[InverterBus]:
    r = InverterBus.from_profile(bus)
    assert [d.config.rx_id for d in r.devices] == RX
    assert [d.config.tx_id for d in r.devices] == TX
    try:
        yield r
    finally:
        r.close()


def _bridge(bus: dict[str, Any], env: dict[str, str], profile: str, **extra: Any
            ) -> NodeProcess:
    return NodeProcess('wmds_drive_can', 'can_bridge', [profile],
                       overrides={**STRETCHED, **bus, **extra}, env=env).start()


class CommandStream:
    """Publish wheel_cmd at 100 Hz (divided by SCALE) from a thread, with fresh stamps."""

    def __init__(self, probe: Probe) -> None:
        self.pub = probe.publisher(WHEEL_CMD, JointState)
        self.probe = probe
        self.torques = TORQUES
        self.stamp_offset = 0.0
        #: When set, ``spoil(msg)`` gives what is published instead (a message or bytes).
        self.spoil: Any = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='wheel-cmd', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01 * max(1.0, SCALE)):
            msg = JointState(name=list(WHEEL_JOINTS))
            msg.header.stamp = self.probe.node.get_clock().now().to_msg()
            if self.stamp_offset:
                t = self.probe.node.get_clock().now().nanoseconds - int(self.stamp_offset * 1e9)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            msg.position = [0.0, 0.0, 0.0, *STEER]
            msg.velocity = [0.0] * 6
            msg.effort = [*self.torques, 0.0, 0.0, 0.0]
            spoil = self.spoil
            self.pub.publish(msg if spoil is None else spoil(msg))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)


def _statuses(probe: Probe) -> dict[str, Any]:
    """Latest /drive/status entry per inverter name."""
    out: dict[str, Any] = {}
    for array in probe.messages(DRIVE_STATUS):
        for status in array.status:
            out[status.name] = status
    return out


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _bridge_diag(probe: Probe, since: int = 0) -> list[Any]:
    return [s for array in probe.messages(DIAGNOSTICS)[since:] for s in array.status
            if s.name == 'can_bridge']


def _index_after(frames: list[tuple[float, bytes]], data: bytes, start: int = 0) -> int:
    for i in range(start, len(frames)):
        if frames[i][1] == data:
            return i
    return -1


def _wait(condition: Any, timeout: float = 20.0) -> Any:
    return Probe.wait_for(condition, timeout * SCALE)


def _setpoint(index: int) -> bytes:
    if index < 3:
        return bamocar.encode_command(
            Reg.TORQUE_SETPOINT, bamocar.torque_to_digits(TORQUES[index], 1200.0))
    return bamocar.encode_command(Reg.POSITION_SETPOINT,
                                  bamocar.angle_to_counts(STEER[index - 3], 65536, 5.0))


@pytest.mark.graph
def test_startup_enable_setpoints_stop_and_orderly_shutdown(
        bus: dict[str, Any], responder: InverterBus, graph_env: dict[str, str], probe: Probe,
        profile_path: str) -> None:
    probe.subscribe(DRIVE_STATUS, DiagnosticArray)
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    joints = probe.subscribe(DRIVE_JOINT_STATES, JointState)
    bridge = _bridge(bus, graph_env, profile_path)
    stream = None
    try:
        # Start-up: lock, the eight cyclic requests, the CAN time-out; then the keep-alive.
        assert _wait(lambda: all(_index_after(responder.frames(i), SET_TIMEOUT) >= 0
                                 for i in range(6))), bridge.output()
        for i in range(6):
            got = [d for _, d in responder.frames(i) if d != ZERO and d not in POLLS][:10]
            expected = [LOCK] + [bamocar.encode_read_request(reg, period) for reg, period in
                                 zip(FEEDBACK, PERIODS, strict=True)] + [SET_TIMEOUT]
            assert got == expected, f'inverter {i}: start-up frames {[g.hex() for g in got]}'
        assert _wait(lambda: all(_last_write(responder, i) == ZERO for i in range(6)))
        # Until /safety/stop arrives the bridge stays locked (stop is taken as true).
        assert _wait(lambda: len(_statuses(probe)) == 6)
        assert all(_values(s)['enabled'] == 'false' for s in _statuses(probe).values())
        assert all(ENABLE not in [d for _, d in responder.frames(i)] for i in range(6))

        stream = CommandStream(probe)
        stop_pub = probe.publisher(SAFETY_STOP, Bool, LATCHED_QOS)
        stop_pub.publish(Bool(data=False))
        assert _wait(lambda: all(d.enabled for d in responder.devices)), bridge.output()
        for i in range(6):
            frames = [d for _, d in responder.frames(i)]
            start = _index_after(responder.frames(i), SET_TIMEOUT) + 1
            config = [d for d in frames[start:] if d[0] != Reg.TORQUE_SETPOINT and d not in POLLS]
            # A read may be repeated (reply late on a loaded machine): collapse repeats.
            config = [d for k, d in enumerate(config) if k == 0 or d != config[k - 1]]
            # The sequence that enabled: a first try may have failed on a loaded machine
            # (no reply within enable_reply_timeout: disabled, retried; logged).
            last = config.index(ENABLE)
            assert config[max(0, last - 5):last + 1] == [
                bamocar.encode_read_request(Reg.BTB_READY, 0), LOCK,
                bamocar.encode_read_request(Reg.RUN_INPUT, 0), CLEAR, SET_TIMEOUT, ENABLE], (
                [c.hex() for c in config[:last + 1]], bridge.output())
            # The first setpoint follows the enable at once.
            k = frames.index(ENABLE, start)
            assert _wait(lambda i=i, k=k: len(responder.frames(i)) > k + 1)
            # (its register; the value is zero when the command was stale at that moment)
            assert responder.frames(i)[k + 1][1][0] == _setpoint(i)[0]
            assert _wait(lambda i=i: _last_write(responder, i) == _setpoint(i))
            times = [t for t, d in responder.frames(i)[start:]
                     if d[0] != Reg.TORQUE_SETPOINT and d not in POLLS]
            spacing = min(b - a for a, b in zip(times[:5], times[1:6], strict=True))
            print(f'inverter {i}: smallest spacing of enable-sequence writes '
                  f'{spacing * 1e3:.1f} ms')
        # Setpoints stream; the status says enabled; joint states follow the emulation.
        assert _wait(lambda: all(_values(s)['enabled'] == 'true' and s.level == b'\x00'
                                 for s in _statuses(probe).values())), _statuses(probe)
        # Steer 1's position (0x6D of one inverter) and traction 1's torque (0xA0 of
        # another, requested in another start-up slot) come in different replies: a
        # joint state may carry the new angle before the new torque. Wait for both.
        assert _wait(lambda: joints and abs(joints[-1].position[3] - STEER[0]) < 1e-4
                     and abs(joints[-1].effort[0] - TORQUES[0]) < 0.05), (
            joints[-1] if joints else None)
        assert list(joints[-1].name) == list(WHEEL_JOINTS)

        # The command stream stops: traction torque to zero, ERROR, setpoints still repeated.
        stream.stop()
        # A wheel_cmd published before the stop may still arrive, fresh (stamp younger
        # than cmd_timeout), and be followed: only frames sent from cmd_timeout after
        # the stop on are bound to be zero torque (the responder keeps kernel times).
        quiet = time.time() + TIMING['cmd_timeout']
        n_diag = len(probe.messages(DIAGNOSTICS))
        assert _wait(lambda: any('cmd_stale' in s.message or 'wheel_cmd' in s.message
                                 for s in _bridge_diag(probe, n_diag) if s.level == b'\x02'))
        assert _wait(lambda: _last_write(responder, 0) == ZERO)
        assert _wait(lambda: len([t for t, _ in responder.frames(0) if t > quiet]) > 20)
        window = [(t, d) for t, d in responder.frames(0) if t > quiet]
        rate = (len(window) - 1) / (window[-1][0] - window[0][0])
        print(f'setpoint repeat rate without wheel_cmd: {rate:.0f} Hz '
              f'(min_rate {TIMING["min_rate"]:g} Hz)')
        assert all(d == ZERO for _, d in window if d not in POLLS), (
            [d.hex() for _, d in window if d != ZERO], bridge.output())
        assert _last_write(responder, 3) == _setpoint(3)   # steer holds its last angle

        # /safety/stop true: torque 0, then lock.
        marks = [len(responder.frames(i)) for i in range(6)]
        stop_pub.publish(Bool(data=True))
        assert _wait(lambda: not any(d.enabled for d in responder.devices))
        for i in range(6):
            after = [d for _, d in responder.frames(i)[marks[i]:]]
            assert after.index(LOCK) > after.index(ZERO), [a.hex() for a in after[:5]]
    finally:
        if stream is not None:
            stream.stop()
        code = bridge.stop(10.0 * SCALE)
    # Orderly shutdown: torque 0, lock, every cyclic request stopped.
    assert code == 0, bridge.output()
    for i in range(6):
        tail = [d for _, d in responder.frames(i)[-10:]]
        assert tail == [ZERO, LOCK] + [bamocar.encode_read_request(reg, 0xFF)
                                       for reg in FEEDBACK], [t.hex() for t in tail]
        assert not responder.devices[i].cyclic_registers
    assert 'input-to-CAN latency p50' in bridge.output(), bridge.output()


@pytest.mark.graph
def test_silent_inverter_error_bit_and_malformed_frames(
        bus: dict[str, Any], responder: InverterBus, graph_env: dict[str, str], probe: Probe,
        profile_path: str) -> None:
    probe.subscribe(DRIVE_STATUS, DiagnosticArray)
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    bridge = _bridge(bus, graph_env, profile_path)
    try:
        assert _wait(lambda: len(_statuses(probe)) == 6 and all(
            s.level == b'\x00' for s in _statuses(probe).values())), _statuses(probe)
        # Malformed and unknown frames on the inverters' ids: counted, ignored.
        for data, kwargs in ((b'\x30\x01', {}), (b'\x30\x01\x02\x03\x04\x05\x06\x07', {}),
                             (b'\x01\x02\x03\x04', {}), (b'', {'is_remote_frame': True}),
                             (b'\x30\x00\x40\x00', {'is_extended_id': True})):
            responder.send_raw(TX[0], data, **kwargs)
        assert _wait(lambda: any(
            int(_values(s).get('frames_malformed', '0')) >= 3
            and int(_values(s).get('frames_unknown_register', '0')) >= 1
            for s in _bridge_diag(probe))), [_values(s) for s in _bridge_diag(probe)[-1:]]
        assert bridge.alive()
        # An error bit: ERROR on /drive/status and /diagnostics, bit named.
        responder.devices[1].errors = 1 << 9
        assert _wait(lambda: 'PEAK_CURRENT' in _statuses(probe)['can_bridge/traction_2'].message
                     and _statuses(probe)['can_bridge/traction_2'].level == b'\x02'), (
            _values(_statuses(probe)['can_bridge/traction_2']))
        assert _wait(lambda: any(s.level == b'\x02' and 'PEAK_CURRENT' in s.message
                                 for s in _bridge_diag(probe)))
        responder.devices[1].errors = 0
        # A silent inverter: ERROR naming it.
        responder.devices[4].silent = True
        assert _wait(lambda: 'silent' in _statuses(probe)['can_bridge/steer_2'].message
                     and _statuses(probe)['can_bridge/steer_2'].level == b'\x02')
        assert _wait(lambda: any(s.level == b'\x02' and 'steer_2 silent' in s.message
                                 for s in _bridge_diag(probe)))
        assert _statuses(probe)['can_bridge/steer_1'].level == b'\x00'
        responder.devices[4].silent = False
        assert _wait(lambda: _statuses(probe)['can_bridge/steer_2'].level == b'\x00')
        assert bridge.alive()
    finally:
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()


@pytest.mark.graph
def test_error_frames_error_passive_and_bus_off_are_named_and_counted(
        bus: dict[str, Any], responder: InverterBus, graph_env: dict[str, str], probe: Probe,
        profile_path: str) -> None:
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    bridge = _bridge(bus, graph_env, profile_path)
    try:
        assert _wait(lambda: any(s.level == b'\x00' for s in _bridge_diag(probe)))
        for kind in ('bus_error', 'bus_error', 'error_passive'):
            responder.send_raw(*encode_error_frame(kind), is_error_frame=True)
        assert _wait(lambda: any(
            s.level == b'\x01' and 'error-passive' in s.message
            and '3 CAN error frames' in s.message
            and _values(s).get('can_state') == 'error-passive'
            for s in _bridge_diag(probe))), [s.message for s in _bridge_diag(probe)[-3:]]
        responder.send_raw(*encode_error_frame('bus_off'), is_error_frame=True)
        assert _wait(lambda: any(s.level == b'\x02' and 'CAN bus-off on' in s.message
                                 and _values(s).get('can_bus_offs') == '1'
                                 for s in _bridge_diag(probe)))
        n = len(probe.messages(DIAGNOSTICS))
        responder.send_raw(*encode_error_frame('restarted'), is_error_frame=True)
        assert _wait(lambda: any(_values(s).get('can_state') == 'error-active'
                                 and _values(s).get('can_restarts') == '1'
                                 for s in _bridge_diag(probe, n)))
        # the inverters' replies were taken beside the error frames all along
        assert all(s.level == b'\x00' for s in _statuses(probe).values()), _statuses(probe)
        assert bridge.alive()
    finally:
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()


@pytest.mark.graph
def test_stale_command_stamp_gives_zero_torque_and_error(
        bus: dict[str, Any], responder: InverterBus, graph_env: dict[str, str], probe: Probe,
        profile_path: str) -> None:
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    bridge = _bridge(bus, graph_env, profile_path)
    stream = CommandStream(probe)
    try:
        probe.publisher(SAFETY_STOP, Bool, LATCHED_QOS).publish(Bool(data=False))
        assert _wait(lambda: all(d.enabled for d in responder.devices)), bridge.output()
        assert _wait(lambda: _last_write(responder, 2) == _setpoint(2))
        stream.stamp_offset = 4.0 * TIMING['cmd_timeout']   # stale on arrival (200 ms)
        assert _wait(lambda: any(s.level == b'\x02' and 'on arrival' in s.message
                                 for s in _bridge_diag(probe)))
        assert _wait(lambda: _last_write(responder, 2) == ZERO)
        stream.stamp_offset = 0.0
        assert _wait(lambda: _last_write(responder, 2) == _setpoint(2))
    finally:
        stream.stop()
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()


def _nan_effort(msg: JointState) -> JointState:
    msg.effort = [float('nan'), *msg.effort[1:]]
    return msg


def _wrong_names(msg: JointState) -> JointState:
    msg.name = [*msg.name[:5], 'steer_x']
    return msg


def _short(msg: JointState) -> JointState:
    msg.position = msg.position[:5]
    return msg


def _malformed(msg: JointState) -> bytes:
    return serialize_message(msg)[:40]   # cut inside the names


@pytest.mark.graph
def test_bad_wheel_cmd_is_refused_with_an_error_and_zero_torque(
        bus: dict[str, Any], responder: InverterBus, graph_env: dict[str, str], probe: Probe,
        profile_path: str) -> None:
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    bridge = _bridge(bus, graph_env, profile_path)
    stream = CommandStream(probe)
    try:
        probe.publisher(SAFETY_STOP, Bool, LATCHED_QOS).publish(Bool(data=False))
        assert _wait(lambda: all(d.enabled for d in responder.devices)), bridge.output()
        for spoil, text in ((_nan_effort, 'must be finite'), (_wrong_names, 'names ='),
                            (_short, '5 positions'), (_malformed, 'JointState')):
            assert _wait(lambda: _last_write(responder, 2) == _setpoint(2))
            n_diag = len(probe.messages(DIAGNOSTICS))
            stream.spoil = spoil
            assert _wait(lambda text=text, n=n_diag: any(
                s.level == b'\x02' and 'refused' in s.message and text in s.message
                for s in _bridge_diag(probe, n))), (text, bridge.output())
            assert _wait(lambda: _last_write(responder, 2) == ZERO), text
            stream.spoil = None
    finally:
        stream.stop()
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()


@pytest.mark.graph
def test_refused_configuration_exits_2(graph_env: dict[str, str], profile_path: str,
                                       can_channel: str) -> None:
    bridge = NodeProcess('wmds_drive_can', 'can_bridge', [profile_path],
                         overrides={'can_channel': can_channel, 'min_rate': 15.0,
                                    'feedback_periods_ms': [20, 20]},
                         env=graph_env).start()
    assert bridge.proc is not None
    bridge.proc.wait(30.0 * SCALE)
    out = bridge.output()
    assert bridge.returncode == 2, out
    assert 'feedback_periods_ms' in out and 'min_rate = 15 Hz' in out, out


@pytest.mark.graph
@pytest.mark.skipif(_vcan_available(), reason='this kernel has SocketCAN: no failing bus here')
def test_bus_that_cannot_open_is_an_error_and_retried(
        graph_env: dict[str, str], probe: Probe, profile_path: str) -> None:
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    bridge = _bridge({'can_interface': 'socketcan', 'can_channel': 'vcan0'}, graph_env,
                     profile_path)
    try:
        assert _wait(lambda: any(s.level == b'\x02' and 'CAN bus' in s.message
                                 for s in _bridge_diag(probe))), bridge.output()
        first = _bridge_diag(probe)[-1]
        assert _wait(lambda: int(_values(_bridge_diag(probe)[-1])['send_failures'])
                     > int(_values(first)['send_failures']))
        assert bridge.alive()
    finally:
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()


@pytest.mark.graph
def test_bus_down_and_up_is_survived(bus: dict[str, Any], responder: InverterBus,
                                     graph_env: dict[str, str], probe: Probe,
                                     profile_path: str) -> None:
    """Take vcan0 down (sends fail), then up again: socketcan only, root needed."""
    if bus['can_interface'] != 'socketcan' or os.geteuid() != 0:
        pytest.skip('needs vcan0 and root to take the link down')
    probe.subscribe(DIAGNOSTICS, DiagnosticArray, 50)
    bridge = _bridge(bus, graph_env, profile_path)
    try:
        assert _wait(lambda: any(s.level == b'\x00' for s in _bridge_diag(probe)))
        subprocess.run(['ip', 'link', 'set', 'vcan0', 'down'], check=True)
        assert _wait(lambda: any(s.level == b'\x02' and 'CAN bus' in s.message
                                 for s in _bridge_diag(probe))), bridge.output()
        subprocess.run(['ip', 'link', 'set', 'vcan0', 'up'], check=True)
        n = len(probe.messages(DIAGNOSTICS))
        assert _wait(lambda: any(s.level == b'\x00' for s in _bridge_diag(probe, n)),
                     30.0), bridge.output()
        assert bridge.alive()
    finally:
        subprocess.run(['ip', 'link', 'set', 'vcan0', 'up'], check=False)
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()


def _status_facts(array: Any) -> tuple:
    """What a reader acts on in one /drive/status: level, enabled, errors, warnings."""
    return tuple((s.name, s.level, _values(s)['enabled'], _values(s)['errors'],
                  _values(s)['warnings']) for s in array.status)


@pytest.mark.graph
def test_status_at_most_at_its_rate_without_a_change(
        bus: dict[str, Any], responder: InverterBus, graph_env: dict[str, str], probe: Probe,
        profile_path: str) -> None:
    """Unchanged statuses come at most at the profile's status_rate (the bridge sent 20 Hz).

    The watchdog's drive_status_timeout covers at least three periods.
    """
    rate = TIMING['status_rate']
    watchdog = load_profile('prototype').for_node('watchdog')
    assert rate * watchdog['drive_status_timeout'] >= 3.0, (rate, watchdog)
    assert rate < 20.0 / 1.5   # the bound below is not met by the former 20 Hz
    probe.subscribe(DRIVE_STATUS, DiagnosticArray, 200)
    bridge = _bridge(bus, graph_env, profile_path)
    try:
        assert _wait(lambda: len(_statuses(probe)) == 6)
        n0 = len(probe.messages(DRIVE_STATUS))
        window = 4.0 * max(1.0, SCALE)
        time.sleep(window)
        quiet = probe.messages(DRIVE_STATUS)[n0:]
        unchanged = sum(1 for a, b in zip(quiet, quiet[1:], strict=False)
                        if _status_facts(a) == _status_facts(b))
        print(f'/drive/status over {window:g} s: {len(quiet)} messages, {unchanged} unchanged '
              f'from the one before (status_rate {rate:g} Hz)')
        assert unchanged <= 1.5 * rate * window + 1, (len(quiet), unchanged)
        assert len(quiet) >= 0.5 * rate * window, len(quiet)   # and they do come
        assert bridge.alive()
    finally:
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()


@pytest.mark.graph
def test_status_at_once_on_a_change(
        bus: dict[str, Any], responder: InverterBus, graph_env: dict[str, str], probe: Probe,
        profile_path: str) -> None:
    """/drive/status at 1 Hz: every change of an inverter's error bits is sent at once.

    Six toggles of an error bit 0.5 s apart are all seen only if each one is
    published when it happens: a 1 Hz stream shows at most four of them.
    """
    probe.subscribe(DRIVE_STATUS, DiagnosticArray, 200)
    bridge = _bridge(bus, graph_env, profile_path, status_rate=1.0)
    try:
        assert _wait(lambda: len(_statuses(probe)) == 6 and all(
            s.level == b'\x00' for s in _statuses(probe).values())), _statuses(probe)
        n1 = len(probe.messages(DRIVE_STATUS))
        toggles = 6
        for k in range(toggles):
            responder.devices[1].errors = (1 << 9) if k % 2 == 0 else 0
            time.sleep(0.5 * max(1.0, SCALE))
        seen = [_values(s)['errors'] for a in probe.messages(DRIVE_STATUS)[n1:]
                for s in a.status if s.name == 'can_bridge/traction_2']
        runs = [e for k, e in enumerate(seen) if k == 0 or e != seen[k - 1]]
        print(f'error bit toggled {toggles} times: /drive/status showed {runs}')
        assert len(runs) >= toggles, runs
        assert bridge.alive()
    finally:
        code = bridge.stop(10.0 * SCALE)
    assert code == 0, bridge.output()
