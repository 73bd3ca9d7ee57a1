"""BAMOCAR-D3 emulation, frame by frame, with the literal bytes of bamocar.md."""

import math

import pytest
from sim_helpers import profile_config
from wmds_sim.core.inverter import AxisMode, InverterEmulator, MAX_CYCLIC, wrap_s32
from wmds_sim.core.types import CanFrame

CFG = profile_config('prototype')
TRACTION = CFG.inverters[0]
STEER = CFG.inverters[3]
RX, TX = 0x201, 0x181


def cmd(hexbytes: str, can_id: int = RX) -> CanFrame:
    return CanFrame(can_id, bytes.fromhex(hexbytes))


def read(inv: InverterEmulator, reg: int, t: float = 0.0) -> bytes:
    replies = inv.receive(CanFrame(inv.config.rx_id, bytes([0x3D, reg, 0x00])), t)
    assert len(replies) == 1, f'no reply to a read of 0x{reg:02X}'
    assert replies[0].arbitration_id == inv.config.tx_id
    return replies[0].data


def value(inv: InverterEmulator, reg: int, t: float = 0.0) -> int:
    data = read(inv, reg, t)
    assert data[0] == reg and data[-1] == 0x00  # REGID first, stuff byte last
    signed = reg in (0x20, 0x30, 0x31, 0x6D, 0x6E, 0x90, 0xA0)
    return int.from_bytes(data[1:-1], 'little', signed=signed)


def enabled(config=TRACTION, t: float = 0.0) -> InverterEmulator:
    """The enable sequence of bamocar.md, frame by frame."""
    inv = InverterEmulator(config)
    rx = config.rx_id
    assert read(inv, 0xE2, t) == bytes.fromhex('e2 01 00 00')
    inv.receive(cmd('51 04 00', rx), t)
    assert read(inv, 0xE8, t) == bytes.fromhex('e8 01 00 00')
    inv.receive(cmd('8e 00 00', rx), t)
    inv.receive(cmd('d0 32 00', rx), t)  # CAN time-out 50 ms
    inv.receive(cmd('51 00 00', rx), t)
    assert inv.enabled
    return inv


def test_ids_come_from_the_profile() -> None:
    assert [c.rx_id for c in CFG.inverters] == [0x201, 0x202, 0x203, 0x211, 0x212, 0x213]
    assert [c.tx_id for c in CFG.inverters] == [0x181, 0x182, 0x183, 0x191, 0x192, 0x193]
    assert TRACTION.mode is AxisMode.TORQUE and STEER.mode is AxisMode.POSITION


def test_enable_sequence_and_status_bits() -> None:
    inv = InverterEmulator(TRACTION)
    status = value(inv, 0x40)
    assert not status & 1 and status & (1 << 4) and status & (1 << 14) and status & (1 << 9)
    assert len(read(inv, 0x40)) == 6  # 32-bit register: DLC 6
    assert len(read(inv, 0xE2)) == 4  # 16-bit register: DLC 4
    inv = enabled()
    status = value(inv, 0x40)
    assert status & 1 and status & (1 << 4) and status & (1 << 14)
    assert not status & (1 << 7)  # traction runs in torque mode
    assert value(inv, 0x51) == 0x0000 and value(inv, 0xD0) == 50
    inv.receive(cmd('51 04 00'), 0.0)
    assert not inv.enabled and value(inv, 0x51) == 0x0004


def test_torque_setpoint_scaling_uses_torque_full_scale() -> None:
    inv = enabled()
    assert inv.torque_command(0.0) == 0.0  # holds speed 0 until the first setpoint
    inv.receive(cmd('90 ff 3f'), 0.0)     # 16383
    assert inv.torque_command(0.0) == pytest.approx(16383 / 32767 * 1200.0)
    inv.receive(cmd('90 01 80'), 0.0)     # -32767
    assert inv.torque_command(0.0) == pytest.approx(-1200.0)
    assert value(inv, 0x90) == -32767
    inv.measure(0.0, 0.0, -600.0)
    assert value(inv, 0xA0) == pytest.approx(-16384, abs=1)
    inv.receive(cmd('51 04 00'), 0.0)     # disable: no torque
    assert inv.torque_command(0.0) == 0.0


def test_after_enable_the_drive_holds_speed_zero_until_the_first_setpoint() -> None:
    inv = enabled()
    inv.measure(0.0, 5.0, 0.0)
    assert inv.torque_command(0.0) < 0.0
    inv.receive(cmd('90 00 00'), 0.0)
    assert inv.torque_command(0.0) == 0.0


def test_rtr_and_bad_dlc_frames_are_ignored() -> None:
    inv = enabled()
    inv.receive(CanFrame(RX, b'', is_remote=True), 0.0)
    assert inv.counters.ignored_rtr == 1
    inv.receive(cmd('90 ff 3f 00'), 0.0)          # DLC 4 is a reply layout
    inv.receive(cmd('90 ff 3f 00 00'), 0.0)       # 0x90 is 16 bit: DLC 5 is wrong
    inv.receive(cmd('6e 00 40'), 0.0)             # 0x6E is 32 bit: DLC 3 is wrong
    inv.receive(cmd('90'), 0.0)
    assert inv.counters.rejected_dlc == 4
    assert inv.torque_command(0.0) == 0.0 and value(inv, 0x90) == 0


def test_errors_clear_only_while_locked() -> None:
    inv = enabled()
    inv.set_fault(1 << 6)                         # motor temperature, kept present
    assert not inv.enabled
    assert read(inv, 0x8F) == bytes.fromhex('8f 40 00 00 00 00')
    assert value(inv, 0xE2) == 0 and not value(inv, 0x40) & (1 << 14)
    inv.receive(cmd('51 00 00'), 0.0)             # enable refused while an error is latched
    assert not inv.enabled and inv.counters.refused_enable == 1
    inv.set_fault(0)
    inv.receive(cmd('8e 00 00'), 0.0)
    assert value(inv, 0x8F) == 0
    inv.receive(cmd('51 00 00'), 0.0)
    assert inv.enabled
    # while enabled a clear is refused (a warning-only fault keeps the drive enabled)
    inv.set_fault(1 << 22)
    assert inv.enabled and value(inv, 0x8F) == 1 << 22
    inv.receive(cmd('8e 00 00'), 0.0)
    assert inv.counters.refused_clear == 1


def test_a_present_condition_latches_again_after_a_clear() -> None:
    inv = enabled()
    inv.set_fault(1 << 9)
    inv.receive(cmd('51 04 00'), 0.0)
    inv.receive(cmd('8e 00 00'), 0.0)
    assert value(inv, 0x8F) == 1 << 9


def test_can_timeout_sets_bus_timeout_bit_3_and_disables() -> None:
    inv = enabled(t=0.0)
    inv.receive(cmd('90 ff 3f'), 0.010)
    assert inv.torque_command(0.060) > 0.0        # 50 ms after the last frame: still fine
    assert inv.torque_command(0.0605) == 0.0      # more than 50 ms: error bit 3
    assert not inv.enabled
    assert read(inv, 0x8F, 0.061) == bytes.fromhex('8f 08 00 00 00 00')
    assert not value(inv, 0x40, 0.061) & 1
    inv.receive(cmd('51 04 00'), 0.07)
    inv.receive(cmd('8e 00 00'), 0.07)
    inv.receive(cmd('51 00 00'), 0.07)
    assert inv.enabled and value(inv, 0x8F, 0.07) == 0


def test_timeout_off_by_default_and_with_ffff() -> None:
    inv = InverterEmulator(TRACTION)
    inv.receive(cmd('51 00 00'), 0.0)
    inv.torque_command(10.0)
    assert inv.enabled
    inv.receive(cmd('d0 ff ff'), 10.0)
    inv.torque_command(20.0)
    assert inv.enabled and value(inv, 0xD0) == 0xFFFF


def test_cyclic_read_requests_at_their_periods_and_stop() -> None:
    inv = enabled()
    first = inv.receive(cmd('3d 30 0a'), 0.0)     # actual speed every 10 ms
    assert [f.data[0] for f in first] == [0x30]
    times = []
    for k in range(1, 101):
        t = k * 1e-3
        for f in inv.poll(t):
            assert f.arbitration_id == TX and f.data[0] == 0x30 and len(f.data) == 4
            times.append(round(t, 6))
    assert times == [round(0.01 * k, 6) for k in range(1, 11)]
    inv.receive(cmd('3d 30 ff'), 0.1)
    assert not any(inv.poll(0.001 * k) for k in range(101, 300))


def test_at_most_eight_cyclic_requests() -> None:
    inv = enabled()
    regs = [0x20, 0x30, 0x40, 0x49, 0x4A, 0x4B, 0x6D, 0x8F, 0xA0]
    for reg in regs:
        inv.receive(CanFrame(RX, bytes([0x3D, reg, 20])), 0.0)
    assert len(inv.cyclic_registers) == MAX_CYCLIC and inv.counters.refused_cyclic == 1
    inv.receive(CanFrame(RX, bytes([0x3D, 0x30, 5])), 0.0)  # a new period for one of them
    assert inv.cyclic_registers[0x30] == pytest.approx(0.005)
    out = [f.data[0] for k in range(1, 21) for f in inv.poll(k * 1e-3)]
    assert out.count(0x30) == 4 and 0xA0 not in out


def test_bus_voltage_temperatures_and_device_constants() -> None:
    inv = InverterEmulator(TRACTION)
    assert read(inv, 0xEB) == bytes.fromhex('eb 8f 41 00')  # 532.8 V · 31.5 = 16783
    assert value(inv, 0x49) == value(inv, 0x4A) == value(inv, 0x4B) == 2500
    assert value(inv, 0xC6) == 250 and value(inv, 0xD9) == 3277 and value(inv, 0xC8) == 6500
    assert value(inv, 0x68) == RX and value(inv, 0x69) == TX


def test_actual_speed_position_and_current_scaling() -> None:
    inv = InverterEmulator(TRACTION)
    omega = 6500 * 2 * math.pi / 60 / 5 / 2       # half of N_max at the wheel
    inv.measure(2 * math.pi, omega, 1200.0)
    assert value(inv, 0x30) == pytest.approx(16384, abs=1)
    assert value(inv, 0x6D) == 5 * 65536          # one wheel turn = 5 motor turns
    amps = 1200.0 / 5 / 0.673
    assert value(inv, 0x20) * 2 * 250 / (10 * 3277) == pytest.approx(amps, abs=0.02)
    inv.measure(-(2 ** 31 + 10) / (5 * 65536) * 2 * math.pi, 0.0, 0.0)
    assert value(inv, 0x6D) == wrap_s32(-(2 ** 31) - 10) == 2 ** 31 - 10


def test_steer_position_setpoint_and_in_position_bit() -> None:
    inv = enabled(STEER)
    status = value(inv, 0x40)
    assert status & (1 << 7)                       # position control
    inv.receive(CanFrame(0x211, bytes.fromhex('6e 00 40 01 00')), 0.0)  # 81920 = 90°
    assert value(inv, 0x6E) == 81920
    assert inv.torque_command(0.0) == pytest.approx(1200.0)
    assert not value(inv, 0x40) & (1 << 13)
    inv.measure(math.pi / 2, 0.0, 0.0)
    assert abs(inv.torque_command(0.0)) < 1e-6
    assert value(inv, 0x40) & (1 << 13)


def test_steer_setpoint_unwraps_across_the_32_bit_range() -> None:
    inv = enabled(STEER)
    angle = (2 ** 31 - 100) / (5 * 65536) * 2 * math.pi
    inv.measure(angle, 0.0, 0.0)
    inv.receive(CanFrame(0x211, b'\x6e' + (2 ** 31 - 100).to_bytes(4, 'little', signed=True)),
                0.0)
    assert abs(inv.torque_command(0.0)) < 1e-3
    # 200 counts further: wraps to a negative raw value, still a small step forward
    raw = wrap_s32(2 ** 31 + 100)
    inv.receive(CanFrame(0x211, b'\x6e' + raw.to_bytes(4, 'little', signed=True)), 0.005)
    assert 0.0 < inv.torque_command(0.005) < 1200.0


def test_run_input_off_refuses_enable_and_warns() -> None:
    inv = InverterEmulator(TRACTION)
    inv.set_run_input(False)
    inv.receive(cmd('51 00 00'), 0.0)
    assert not inv.enabled and value(inv, 0xE8) == 0
    assert value(inv, 0x8F) == 1 << 17


def test_silent_inverter_neither_receives_nor_answers() -> None:
    inv = enabled()
    inv.receive(cmd('3d 40 0a'), 0.0)
    inv.set_silent(True)
    assert inv.receive(cmd('3d 40 00'), 0.001) == []
    assert inv.poll(0.5) == []
    assert inv.torque_command(0.5) == 0.0 and inv.errors & (1 << 3)  # its time-out expired


def test_unknown_and_write_only_registers_get_no_reply() -> None:
    inv = InverterEmulator(TRACTION)
    assert inv.receive(cmd('3d 8e 00'), 0.0) == [] and inv.receive(cmd('3d 77 00'), 0.0) == []
    assert inv.counters.unknown_reads == 2
    inv.receive(cmd('30 10 00'), 0.0)             # writing a measured value: ignored
    assert inv.counters.unsupported_writes == 1


def test_torque_mode_stops_driving_beyond_n_max() -> None:
    inv = enabled()
    inv.receive(cmd('90 ff 3f'), 0.0)
    n_max_wheel = 6500 * 2 * math.pi / 60 / 5
    inv.measure(0.0, 1.01 * n_max_wheel, 0.0)
    assert inv.torque_command(0.0) == 0.0
    inv.receive(cmd('90 01 c0'), 0.0)             # braking torque is still allowed
    assert inv.torque_command(0.0) < 0.0
