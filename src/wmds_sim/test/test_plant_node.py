"""The plant process over a real python-can bus (the profile's, a group of its own) and DDS.

Frame-level checks of the emulated BAMOCAR-D3 and relay module against the
running ``plant`` executable, the sensor topics, the plant-only hooks, and one
emergency stop end to end. Waits poll with generous time-outs; no timed asserts.
"""

from __future__ import annotations

from collections.abc import Iterator
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import Imu
from sim_bus_client import BusClient
from std_msgs.msg import Header
from std_srvs.srv import SetBool
from wmds_common.core.profiles import load_profile, resolve_profile
from wmds_common.msgs import stamp_seconds
from wmds_common.process import NodeProcess
from wmds_common.testing import graph_env, Probe, unique_can_channel, unique_domain_id
from wmds_common.topics import DIAGNOSTICS, HEARTBEAT, IMU, ODOM

pytestmark = pytest.mark.graph

PROFILE = str(resolve_profile('prototype'))
RX = [0x201, 0x202, 0x203, 0x211, 0x212, 0x213]
TX = [0x181, 0x182, 0x183, 0x191, 0x192, 0x193]
ENABLE = ('51 04 00', '8e 00 00', 'd0 32 00', '51 00 00')
RELAY_TIMEOUT = 0.2  # [s] of the fresh_plant fixture
E2E_TIMEOUT = 0.5    # [s] relay and inverter time-outs of the tolerant_plant fixture


class Plant:
    """A running plant with its bus and a probe on its ROS domain."""

    def __init__(self, **overrides: Any) -> None:
        self.domain = unique_domain_id()
        self.channel = unique_can_channel()
        # the profile's simulated bus (the plant opens the same interface)
        self.bus_params = {'can_interface': load_profile('prototype').for_node('plant')[
            'can_interface'], 'can_channel': self.channel, 'can_bitrate': 500000}
        self.proc = NodeProcess('wmds_sim', 'plant', params_files=[PROFILE],
                                overrides={'can_channel': self.channel, **overrides},
                                env=graph_env(self.domain))
        self.proc.start()
        self.probe = Probe(self.domain)
        self.bus = BusClient(self.bus_params)
        t = time.monotonic()
        assert self.bus.wait(0x0F1, t, timeout=30.0) is not None, (
            'no relay status frame from the plant:\n' + self.proc.output())

    def close(self) -> None:
        self.bus.close()
        self.probe.close()
        code = self.proc.stop()
        assert code == 0, f'plant exit code {code}:\n{self.proc.output()}'


@pytest.fixture(scope='module')
def plant() -> Iterator[Plant]:
    p = Plant()
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def fresh_plant() -> Iterator[Plant]:
    """A plant of its own with a relay time-out of 200 ms (``RELAY_TIMEOUT``).

    The time-out's exact value is the core's test (test_relay.py); the longer one
    keeps a stall of this test process under load from restarting a re-arm sequence.
    """
    p = Plant(relay_timeout_ms=RELAY_TIMEOUT * 1e3)
    try:
        yield p
    finally:
        p.close()


def _value(data: bytes) -> int:
    return int.from_bytes(data[1:-1], 'little', signed=data[0] in (0x20, 0x30, 0x31, 0x6D, 0x6E,
                                                                   0x90, 0xA0))


def _enable(bus: BusClient, rx: int) -> None:
    for frame in ENABLE:
        bus.send(rx, frame)
        time.sleep(0.01)  # paced, as bamocar.md asks


# ---------------------------------------------------------------------------- inverters

def test_every_register_is_answered_as_documented(plant: Plant) -> None:
    bus = plant.bus
    expected_width = {0x40: 32, 0x8F: 32, 0x6D: 32, 0x6E: 32}
    fixed = {0xE2: 1, 0xE8: 1, 0xEB: round(532.8 * 31.5), 0xC8: 6500, 0xC6: 250, 0xD9: 3277,
             0xD0: 0xFFFF, 0x49: 2500, 0x4A: 2500, 0x4B: 2500, 0x30: 0, 0x20: 0, 0xA0: 0,
             0x90: 0, 0x31: 0, 0x51: 0x0004, 0x8F: 0}
    regs = sorted(set(fixed) | {0x40, 0x6D, 0x6E, 0x68, 0x69})
    for rx, tx in zip(RX, TX, strict=True):
        for reg in regs:
            data = bus.read(rx, tx, reg)
            assert data is not None, f'no reply from 0x{tx:03X} to a read of 0x{reg:02X}'
            width = expected_width.get(reg, 16)
            assert len(data) == 1 + width // 8 + 1, f'0x{reg:02X}: DLC {len(data)}'
            assert data[0] == reg and data[-1] == 0x00
            if reg in fixed:
                assert _value(data) == fixed[reg], f'0x{tx:03X} register 0x{reg:02X}'
        assert _value(bus.read(rx, tx, 0x68)) == rx and _value(bus.read(rx, tx, 0x69)) == tx
        status = _value(bus.read(rx, tx, 0x40))
        assert status & (1 << 4) and status & (1 << 14) and not status & 1
        assert bool(status & (1 << 7)) == (rx >= 0x211)  # steer drives: position control


def test_rtr_frames_and_unknown_registers_get_no_reply(plant: Plant) -> None:
    bus = plant.bus
    t = bus.send(0x203, b'', remote=True)
    bus.send(0x203, '3d 77 00')
    time.sleep(0.5)
    assert bus.since(t, 0x183) == []


def test_enable_cyclic_replies_and_stop(plant: Plant) -> None:
    bus = plant.bus
    rx, tx = RX[1], TX[1]
    _enable(bus, rx)
    bus.send(rx, '90 00 00')
    assert _value(bus.read(rx, tx, 0x40)) & 1
    t0 = bus.send(rx, '3d 30 0a')                  # actual speed every 10 ms
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:             # keep the CAN time-out fed
        bus.send(rx, '90 00 00')
        time.sleep(0.01)
    t1 = time.monotonic()
    n = len([d for _, d in bus.since(t0, tx) if d[0] == 0x30])
    assert 40 <= n <= 1.3 * 100 * (t1 - t0) + 2, f'{n} cyclic replies in {t1 - t0:.2f} s'
    bus.send(rx, '3d 30 ff')
    bus.send(rx, '51 04 00')
    time.sleep(0.3)
    t2 = time.monotonic()
    time.sleep(0.5)
    assert not [d for _, d in bus.since(t2, tx) if d[0] == 0x30]


def test_can_timeout_disables_the_inverter(plant: Plant) -> None:
    bus = plant.bus
    rx, tx = RX[2], TX[2]
    _enable(bus, rx)
    for _ in range(20):
        bus.send(rx, '90 00 10')
        time.sleep(0.01)
    time.sleep(0.5)                                # silence: more than 50 ms
    errors = _value(bus.read(rx, tx, 0x8F))
    assert errors & (1 << 3), f'0x8F = 0x{errors:08X}: bus timeout bit 3 expected'
    assert not _value(bus.read(rx, tx, 0x40)) & 1
    assert _value(bus.read(rx, tx, 0xE2)) == 0
    bus.send(rx, '51 04 00')
    bus.send(rx, '8e 00 00')
    time.sleep(0.05)
    bus.send(rx, 'd0 ff ff')                       # time-out off, then clear again
    time.sleep(0.05)
    bus.send(rx, '8e 00 00')
    assert bus.wait(tx, bus.send(rx, '3d 8f 00'), lambda d: d[0] == 0x8F and _value(d) == 0)


def test_fault_injection_and_silence_through_parameters(plant: Plant) -> None:
    probe, bus = plant.probe, plant.bus

    def set_param(name: str, value: ParameterValue) -> None:
        req = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
        res = probe.call(SetParameters, '/plant/set_parameters', req, timeout=20.0)
        assert res.results[0].successful, res.results[0].reason

    bits = [0, 0, 0, 1 << 6, 0, 0]
    set_param('inject_error_bits', ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY,
                                                  integer_array_value=bits))
    assert _value(bus.read(RX[3], TX[3], 0x8F)) == 1 << 6
    set_param('inject_error_bits', ParameterValue(type=ParameterType.PARAMETER_INTEGER_ARRAY,
                                                  integer_array_value=[0] * 6))
    set_param('silent_inverters', ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY,
                                                 bool_array_value=[False] * 5 + [True]))
    t = bus.send(RX[5], '3d 40 00')
    time.sleep(0.5)
    assert bus.since(t, TX[5]) == []
    set_param('silent_inverters', ParameterValue(type=ParameterType.PARAMETER_BOOL_ARRAY,
                                                 bool_array_value=[False] * 6))
    assert bus.read(RX[5], TX[5], 0x40) is not None
    bad = SetParameters.Request(parameters=[Parameter(
        name='silent_inverters', value=ParameterValue(
            type=ParameterType.PARAMETER_BOOL_ARRAY, bool_array_value=[True]))])
    res = probe.call(SetParameters, '/plant/set_parameters', bad, timeout=20.0)
    assert not res.results[0].successful and '6' in res.results[0].reason


def test_odom_imu_and_diagnostics_are_published(plant: Plant) -> None:
    probe = plant.probe
    odom = probe.subscribe(ODOM, Odometry)
    imu = probe.subscribe(IMU, Imu)
    diag = probe.subscribe(DIAGNOSTICS, DiagnosticArray, 10)
    assert probe.wait_for(lambda: len(odom) >= 200 and len(imu) >= 200, 30.0)
    o, i = odom[-1], imu[-1]
    assert o.header.frame_id == 'odom' and o.child_frame_id == 'base_link'
    assert i.header.frame_id == 'base_link'
    assert i.linear_acceleration.z == pytest.approx(9.80665)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in odom[-100:]]
    steps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert all(s > 0 for s in steps)                       # strictly increasing
    assert sum(steps) / len(steps) == pytest.approx(0.005, rel=0.2)  # 200 Hz of sim time

    def plant_status() -> Any:
        for arr in reversed(diag):
            for st in arr.status:
                if st.name == 'plant' and any(kv.key == 'brake_state' for kv in st.values):
                    return st
        return None

    st = probe.wait_for(plant_status, 30.0)
    assert st is not None
    values = {kv.key: kv.value for kv in st.values}
    assert values['relay_closed'] == 'False' and values['brake_state'] == 'pads_down'


def _beat_intervals(beats: list[Header]) -> list[float]:
    stamps = [stamp_seconds(m.stamp) for m in list(beats) if m.frame_id == 'plant']
    return [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


@pytest.mark.parametrize('period', [None, 0.05])
def test_heartbeats_come_no_faster_than_the_heartbeat_period(period: float | None) -> None:
    """The profile's heartbeat_period (or an override) spaces the beats of a node.

    A beat may come early by 20 % of the period (a loop of the same period beats
    every cycle), never earlier; slower beats are the watchdog's concern.
    """
    shipped = load_profile('prototype').for_node('plant')['heartbeat_period']
    p = Plant(**({} if period is None else {'heartbeat_period': period}))
    expected = shipped if period is None else period
    try:
        beats = p.probe.subscribe(HEARTBEAT, Header)
        assert p.probe.wait_for(lambda: len(_beat_intervals(beats)) >= 30, 30.0), (
            f'{len(beats)} heartbeats')
        intervals = _beat_intervals(beats)
        assert min(intervals) >= 0.8 * expected - 1e-3, (
            f'beats {min(intervals) * 1e3:.1f} ms apart, heartbeat_period {expected * 1e3:g} ms')
    finally:
        p.close()


def _clock_not_settable() -> str:
    """Why this process cannot step the system clock ('' when it can)."""
    try:
        time.clock_settime_ns(time.CLOCK_REALTIME, time.time_ns())  # a step of about 0
    except OSError as exc:
        return f'stepping the system clock needs CAP_SYS_TIME: {exc}'
    return ''


CLOCK_STEP = 4.0  # [s] longer than the wait below: a stopped plant cannot pass
_CLOCK_REFUSED = _clock_not_settable()


@pytest.mark.skipif(bool(_CLOCK_REFUSED), reason=_CLOCK_REFUSED)
def test_rate_and_stamps_follow_steps_of_the_system_clock() -> None:
    """The system clock stepped forward, then back (net 0): the plant goes on, stamped right.

    Forward: with the stamp offset fixed at start-up, one CI run's plant stamped
    17.6 s in the past after such a step, for good. Back: the wheels' rmw waits on
    the system clock, and a plant on its own timers stopped for the step's length.
    """
    p = Plant()
    stepped = 0.0
    try:
        odom = p.probe.subscribe(ODOM, Odometry)
        diag = p.probe.subscribe(DIAGNOSTICS, DiagnosticArray, 10)
        assert p.probe.wait_for(lambda: len(odom) >= 50, 30.0), 'no odometry'
        for step in (CLOCK_STEP, -CLOCK_STEP):
            time.clock_settime_ns(time.CLOCK_REALTIME, time.time_ns() + int(step * 1e9))
            stepped += step
            n0 = len(odom)
            arrived = p.probe.wait_for(lambda n0=n0: len(odom) >= n0 + 100, CLOCK_STEP - 1.0)
            assert arrived, (f'{len(odom) - n0} odometry messages within {CLOCK_STEP - 1.0:g} s '
                             f'of a {step:+g} s step of the system clock (200 Hz nominal)')
            last = odom[-1].header.stamp
            age = time.time() - (last.sec + 1e-9 * last.nanosec)
            assert abs(age) < 1.0, f'odometry stamped {age:+.3f} s off after a {step:+g} s step'

        def clock_steps() -> Any:
            for arr in reversed(diag):
                for st in arr.status:
                    values = {kv.key: kv.value for kv in st.values}
                    if st.name == 'plant' and 'clock_steps' in values:
                        return values
            return None

        values = p.probe.wait_for(lambda: (clock_steps() or {}).get('clock_steps') == '2', 10.0)
        assert values, f'plant diagnostics after two steps: {clock_steps()}'
        assert float(clock_steps()['largest_clock_step_ms']) == pytest.approx(
            CLOCK_STEP * 1e3, abs=50.0)
    finally:
        if stepped:
            time.clock_settime_ns(time.CLOCK_REALTIME, time.time_ns() - int(stepped * 1e9))
        p.close()


# ---------------------------------------------------------------------------- relay module

def _relay_closed(bus: BusClient, after: float, closed: bool, timeout: float = 5.0) -> bool:
    want = b'\x01' if closed else b'\x00'
    return bus.wait(0x0F1, after, lambda d: d[:1] == want, timeout) is not None


def _keepalives(bus: BusClient, counters: list[int], period: float = 0.01) -> float:
    t = 0.0
    for c in counters:
        t = bus.send(0x0F0, bytes([c % 256, (c % 256) ^ 0xA5]))
        time.sleep(period)
    return t


def _rearm(bus: BusClient, start: int) -> int:
    """Nine valid keep-alives leave the relay open, the tenth closes it; return the next.

    Starts after a pause longer than the time-out, so the module has no previous counter.
    """
    for attempt in range(5):  # a stall longer than the time-out restarts the count
        time.sleep(RELAY_TIMEOUT + 0.05)
        c = start + 20 * attempt
        t = _keepalives(bus, list(range(c, c + 9)))
        time.sleep(0.05)  # within the time-out: status frames sent after the 9th
        assert not any(d[:1] == b'\x01' for _, d in bus.since(t, 0x0F1)), (
            'the relay closed after 9 keep-alives')
        t = _keepalives(bus, [c + 9], period=0.0)
        if _relay_closed(bus, t, True, timeout=0.2):
            return c + 10
    raise AssertionError('the relay did not close after 10 valid keep-alives')


def test_relay_module_opens_on_each_fault_and_rearms_after_ten_frames(fresh_plant: Plant
                                                                      ) -> None:
    bus = fresh_plant.bus
    t = time.monotonic()
    assert bus.wait(0x0F1, t, lambda d: d == b'\x00\x00')     # power-up: open
    time.sleep(2.0)
    n = len(bus.since(t, 0x0F1))
    # every 20 ms of simulated time: about 100 in 2 s; a plant catching up after a stall
    # sends the missed ones late, in a burst, so the count of one window is loose
    assert 40 <= n <= 200, f'{n} status frames in 2 s, expected about 100 (every 20 ms)'
    nxt = _rearm(bus, 1)
    faults = {
        'missing keep-alive': lambda c: time.sleep(RELAY_TIMEOUT + 0.2),
        'wrong counter': lambda c: bus.send(0x0F0, bytes([(c + 5) % 256, ((c + 5) % 256) ^ 0xA5])),
        'wrong check byte': lambda c: bus.send(0x0F0, bytes([c % 256, (c % 256) ^ 0x5A])),
        'open command': lambda c: bus.send(0x0F0, '00'),
    }
    for name, fault in faults.items():
        t = time.monotonic()
        fault(nxt)
        assert _relay_closed(bus, t, False), f'the relay stayed closed on a {name}'
        nxt = _rearm(bus, nxt + 30)
        _keepalives(bus, list(range(nxt, nxt + 3)))  # closed a moment, then the next fault
        nxt += 3


def test_estop_service_opens_the_relay_and_reports_the_input(fresh_plant: Plant) -> None:
    bus, probe = fresh_plant.bus, fresh_plant.probe
    nxt = _rearm(bus, 1)
    t = time.monotonic()
    res = probe.call(SetBool, '/plant/press_estop', SetBool.Request(data=True), timeout=20.0)
    assert res.success
    assert bus.wait(0x0F1, t, lambda d: d == b'\x00\x01')
    _keepalives(bus, list(range(nxt, nxt + 12)))           # do not count while pressed
    t = time.monotonic()
    assert bus.wait(0x0F1, t, lambda d: d == b'\x00\x01')
    probe.call(SetBool, '/plant/press_estop', SetBool.Request(data=False), timeout=20.0)
    assert bus.wait(0x0F1, time.monotonic(), lambda d: d == b'\x00\x00')
    _rearm(bus, nxt + 40)


# ---------------------------------------------------------------------------- end to end

@pytest.fixture
def tolerant_plant() -> Iterator[Plant]:
    """A plant with a relay time-out of 500 ms: this test process may stall under load."""
    p = Plant(relay_timeout_ms=E2E_TIMEOUT * 1e3)
    try:
        yield p
    finally:
        p.close()


def test_emergency_stop_end_to_end_over_the_bus(tolerant_plant: Plant) -> None:
    """Drive the base with traction torque, stop the keep-alive: it stops on its pads.

    The exact timing is the core's test (test_brake.py); here the time-outs are 500 ms
    (relay module and inverters) so that a stall of the test process does not trip.
    """
    bus, probe = tolerant_plant.bus, tolerant_plant.probe
    timeout_ms = round(E2E_TIMEOUT * 1e3)
    enable = ('51 04 00', '8e 00 00', 'd0 ' + timeout_ms.to_bytes(2, 'little').hex(' '),
              '51 00 00')
    odom = probe.subscribe(ODOM, Odometry)
    assert probe.wait_for(lambda: len(odom) > 10, 30.0), 'no /wmds/odom from the plant'
    counter = _rearm(bus, 1) - 1

    def keep(duration: float, torque: str, extra: tuple[str, ...] = ()) -> None:
        """Keep-alive and traction frames every 10 ms; ``extra`` frames, one per cycle.

        At least one cycle for each ``extra`` frame, however long the cycles take: on a
        loaded machine four 10 ms cycles can outlast 0.1 s, and then the enable frame was
        not sent and the base did not move (the likely cause of "the base did not
        accelerate: 0.00 m/s", twice in a day's clean-clone runs).
        """
        nonlocal counter
        end = time.monotonic() + duration
        k = 0
        while time.monotonic() < end or k < len(extra):
            counter += 1
            bus.send(0x0F0, bytes([counter % 256, (counter % 256) ^ 0xA5]))
            for rx in RX[:3]:
                bus.send(rx, extra[k] if k < len(extra) else torque)
            k += 1
            time.sleep(0.01)

    keep(0.8, '90 00 00')                                   # wheels down after 0.5 s
    keep(0.1, '90 00 00', enable)                           # paced enable sequence
    keep(1.5, '90 00 10')                                   # 4096/32767 · 1200 N m each

    def speed() -> float:
        return math.hypot(odom[-1].twist.twist.linear.x, odom[-1].twist.twist.linear.y)

    v0 = speed()
    x0 = odom[-1].pose.pose.position.x
    assert v0 > 1.0, (f'the base did not accelerate: {v0:.2f} m/s\n'
                      + tolerant_plant.proc.output())
    # trip: the keep-alive stops (the inverters also time out)
    assert probe.wait_for(lambda: speed() < 1e-9, 20.0)
    distance = odom[-1].pose.pose.position.x - x0
    decel = 0.7 * 9.80665
    print(f'emergency stop over the bus from {v0:.2f} m/s: {distance:.3f} m '
          f'(pads alone {v0 ** 2 / (2 * decel):.3f} m)')
    # the base coasts, still driven, until the time-out and the release delay (20 ms)
    # at about 3 m/s², then slides on the pads (the drop: a little longer than on pads
    # carrying m g from the start, the airborne phases)
    coast = E2E_TIMEOUT + 0.05
    v1 = v0 + 3.5 * coast
    assert v0 ** 2 / (2 * decel) < distance < coast * v1 + v1 ** 2 / (2 * decel)
    n = len(odom)
    time.sleep(0.5)
    assert odom[-1].pose.pose.position.x == odom[n - 1].pose.pose.position.x  # at rest
