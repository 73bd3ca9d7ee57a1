"""The BAMOCAR-D3 codec: frames of bamocar.md byte for byte, round trips, clamping."""

import doctest
import math

from hypothesis import given
from hypothesis import strategies as st
import pytest
from wmds_drive_can.core import bamocar
from wmds_drive_can.core.bamocar import (
    ErrorFlag,
    MalformedFrameError,
    Reg,
    RegValue,
    StatusFlag,
    UnknownRegisterError,
    ValueOutOfRangeError,
    WarningFlag,
)

REGISTERS = bamocar.REGISTERS
decode_command = bamocar.decode_command
decode_errors = bamocar.decode_errors
decode_read_request = bamocar.decode_read_request
decode_reply = bamocar.decode_reply
decode_status = bamocar.decode_status
encode_command = bamocar.encode_command
encode_read_request = bamocar.encode_read_request
encode_reply = bamocar.encode_reply
flag_names = bamocar.flag_names

SIGNED = sorted(r for r, info in REGISTERS.items() if info.signed)
UNSIGNED = sorted(r for r, info in REGISTERS.items() if not info.signed)


def test_doctests() -> None:
    result = doctest.testmod(bamocar)
    assert result.attempted > 10 and result.failed == 0


# --- bamocar.md, literally ------------------------------------------------------------


@pytest.mark.parametrize(('frame', 'reg', 'value'), [
    ('51 04 00', Reg.MODE, bamocar.MODE_LOCK),            # lock
    ('51 00 00', Reg.MODE, bamocar.MODE_ENABLE),          # enable
    ('8e 00 00', Reg.CLEAR_ERRORS, 0),                    # clear errors
    ('90 00 00', Reg.TORQUE_SETPOINT, 0),                 # torque 0 (disable)
    ('d0 32 00', Reg.CAN_TIMEOUT, 50),                    # CAN time-out 50 ms
    ('d0 ff ff', Reg.CAN_TIMEOUT, bamocar.CAN_TIMEOUT_OFF),
    ('90 ff 7f', Reg.TORQUE_SETPOINT, 32767),             # + full scale
    ('90 01 80', Reg.TORQUE_SETPOINT, -32767),            # - full scale, never 0x8000
    ('31 01 80', Reg.SPEED_SETPOINT, -32767),
    ('6e 00 00 01 00', Reg.POSITION_SETPOINT, 65536),     # one motor revolution
    ('6e 00 00 ff ff', Reg.POSITION_SETPOINT, -65536),
])
def test_commands_of_bamocar_md(frame: str, reg: Reg, value: int) -> None:
    data = bytes.fromhex(frame)
    assert encode_command(reg, value) == data
    assert decode_command(data) == RegValue(reg, value)


@pytest.mark.parametrize(('frame', 'reg', 'period'), [
    ('3d 30 00', Reg.ACTUAL_SPEED, 0),     # once
    ('3d 30 0a', Reg.ACTUAL_SPEED, 10),    # every 10 ms
    ('3d 40 fe', Reg.STATUS, 254),         # longest period
    ('3d 8f ff', Reg.ERRORS, 255),         # stop
])
def test_read_requests_of_bamocar_md(frame: str, reg: Reg, period: int) -> None:
    data = bytes.fromhex(frame)
    assert encode_read_request(reg, period) == data
    request = decode_read_request(data)
    assert (request.reg, request.period_ms) == (reg, period)
    assert request.once == (period == 0) and request.stop == (period == 255)
    # The generic decoder sees register 0x3D with byte 1 | byte 2 << 8.
    assert decode_command(data) == RegValue(Reg.READ_REQUEST, reg | period << 8)


@pytest.mark.parametrize(('frame', 'reg', 'value'), [
    ('30 ff 7f 00', Reg.ACTUAL_SPEED, 32767),                # DLC 4: 16 bit + stuff byte
    ('30 00 80 00', Reg.ACTUAL_SPEED, -32768),               # a device may send it
    ('20 9c ff 00', Reg.ACTUAL_CURRENT, -100),
    ('a0 10 27 5a', Reg.TORQUE_ACTUAL, 10000),               # stuff byte ignored
    ('eb d4 49 00', Reg.BUS_VOLTAGE, 18900),                 # 600 V at 31.5 / V
    ('49 00 80 00', Reg.MOTOR_TEMPERATURE, 32768),           # unsigned
    ('e2 01 00 00', Reg.BTB_READY, 1),
    ('6d 00 00 fb ff 00', Reg.ACTUAL_POSITION, -5 * 65536),  # DLC 6: 32 bit + stuff byte
    ('40 11 40 00 00 00', Reg.STATUS, 0x4011),
    ('8f 08 00 40 80 00', Reg.ERRORS, 0x80400008),           # unsigned 32 bit
])
def test_replies_of_bamocar_md(frame: str, reg: Reg, value: int) -> None:
    data = bytes.fromhex(frame)
    assert decode_reply(data) == RegValue(reg, value)
    if value != -32768:
        assert encode_reply(reg, value)[:-1] == data[:-1]


def test_signedness_is_the_one_of_bamocar_md() -> None:
    assert set(SIGNED) == {Reg.ACTUAL_CURRENT, Reg.ACTUAL_SPEED, Reg.SPEED_SETPOINT,
                           Reg.ACTUAL_POSITION, Reg.POSITION_SETPOINT, Reg.TORQUE_SETPOINT,
                           Reg.TORQUE_ACTUAL}
    for reg in (Reg.STATUS, Reg.ERRORS, Reg.BUS_VOLTAGE, Reg.MOTOR_TEMPERATURE,
                Reg.IGBT_TEMPERATURE, Reg.AIR_TEMPERATURE):
        assert not REGISTERS[reg].signed
    assert REGISTERS[Reg.STATUS].width == REGISTERS[Reg.ERRORS].width == 32
    assert REGISTERS[Reg.POSITION_SETPOINT].width == REGISTERS[Reg.ACTUAL_POSITION].width == 32


def test_dlc_follows_the_width() -> None:
    for reg, info in REGISTERS.items():
        assert len(encode_command(reg, 0)) == (3 if info.width == 16 else 5)
        assert len(encode_reply(reg, 0)) == (4 if info.width == 16 else 6)
        assert encode_reply(reg, 0)[-1] == 0


# --- properties -----------------------------------------------------------------------


def _in_range(reg: Reg) -> st.SearchStrategy[int]:
    info = REGISTERS[reg]
    if info.signed:
        limit = (1 << (info.width - 1)) - 1
        return st.integers(-limit, limit)
    return st.integers(0, (1 << info.width) - 1)


@st.composite
def register_values(draw: st.DrawFn) -> tuple[Reg, int]:
    reg = draw(st.sampled_from(sorted(REGISTERS)))
    return reg, draw(_in_range(reg))


@given(register_values())
def test_command_round_trip(rv: tuple[Reg, int]) -> None:
    reg, value = rv
    assert decode_command(encode_command(reg, value)) == RegValue(reg, value)


@given(register_values(), st.integers(0, 255))
def test_reply_round_trip_ignores_the_stuff_byte(rv: tuple[Reg, int], stuff: int) -> None:
    reg, value = rv
    data = bytearray(encode_reply(reg, value))
    data[-1] = stuff
    assert decode_reply(bytes(data)) == RegValue(reg, value)


@given(st.sampled_from(SIGNED), st.integers(-(1 << 40), 1 << 40))
def test_signed_values_are_clamped_and_never_the_most_negative(reg: Reg, value: int) -> None:
    info = REGISTERS[reg]
    limit = (1 << (info.width - 1)) - 1
    data = encode_command(reg, value)
    decoded = decode_command(data).value
    assert decoded == max(-limit, min(limit, value))
    assert data[1:] != (1 << (info.width - 1)).to_bytes(info.width // 8, 'little')


@given(st.sampled_from(UNSIGNED), st.one_of(st.integers(max_value=-1),
                                            st.integers(min_value=1 << 32)))
def test_unsigned_values_out_of_range_are_refused(reg: Reg, value: int) -> None:
    with pytest.raises(ValueOutOfRangeError, match=f'0x{int(reg):02X}'):
        encode_command(reg, value)


@given(st.integers(0, 255), st.integers(0, 255))
def test_read_request_round_trip(reg: int, period: int) -> None:
    request = decode_read_request(encode_read_request(reg, period))
    assert (int(request.reg), request.period_ms) == (reg, period)


@given(st.binary(max_size=8))
def test_decoders_raise_only_codec_errors(data: bytes) -> None:
    for decode, lengths in ((decode_reply, (4, 6)), (decode_command, (3, 5))):
        if len(data) in lengths:
            assert decode(data).reg == data[0]
        else:
            with pytest.raises(MalformedFrameError, match=f'DLC {len(data)}'):
                decode(data)


def test_errors_name_the_cause() -> None:
    with pytest.raises(UnknownRegisterError, match='0x01'):
        encode_command(0x01, 0)
    assert encode_command(0x01, 7, width=16, signed=False) == b'\x01\x07\x00'
    assert decode_reply(b'\x01\x07\x00\x00') == RegValue(0x01, 7)  # unknown: kept, unsigned
    with pytest.raises(ValueOutOfRangeError, match='REGID'):
        encode_command(0x100, 0, width=16, signed=False)
    with pytest.raises(ValueOutOfRangeError, match='period'):
        encode_read_request(Reg.STATUS, 256)
    with pytest.raises(MalformedFrameError):
        decode_read_request(b'\x51\x04\x00')
    with pytest.raises(ValueOutOfRangeError, match='finite'):
        encode_command(Reg.TORQUE_SETPOINT, math.nan)  # type: ignore[arg-type]
    assert issubclass(MalformedFrameError, ValueError)


# --- flags ----------------------------------------------------------------------------


def test_status_bits() -> None:
    status = decode_status(0x4011 | 1 << 20)
    assert StatusFlag.ENABLED in status and StatusFlag.DRIVE_OK in status
    assert StatusFlag.READY in status and StatusFlag.BRAKE not in status
    assert flag_names(status) == ['ENABLED', 'DRIVE_OK', 'READY', 'bit_20']
    assert status & bamocar.LIMIT_FLAGS_MASK == 1 << 20
    assert bamocar.LIMIT_FLAGS_MASK == sum(1 << b for b in range(17, 29))


def test_error_and_warning_bits_of_bamocar_md() -> None:
    errors = {0: 'BAD_PARAMETERS', 1: 'POWER_FAULT', 2: 'RFE_FAULT', 3: 'BUS_TIMEOUT',
              4: 'FEEDBACK', 5: 'POWER_VOLTAGE', 6: 'MOTOR_TEMPERATURE',
              7: 'DEVICE_TEMPERATURE', 8: 'OVERVOLTAGE', 9: 'PEAK_CURRENT', 10: 'RACE_AWAY',
              11: 'USER', 12: 'I2R', 14: 'HARDWARE_FAIL', 15: 'BALLAST'}
    warnings = {16: 'NO_DEVICE_ID', 17: 'ILLEGAL_STATUS', 18: 'RFE_INACTIVE',
                21: 'LOW_POWER_VOLTAGE', 22: 'MOTOR_TEMPERATURE', 23: 'DEVICE_TEMPERATURE',
                24: 'OVERVOLTAGE', 25: 'PEAK_CURRENT_200PC', 28: 'I2R', 31: 'BALLAST'}
    for bit in range(32):
        err, warn = decode_errors(1 << bit)
        if bit < 16:
            assert not warn and flag_names(err) == [errors.get(bit, f'bit_{bit}')]
        else:
            assert not err and flag_names(warn) == [warnings.get(bit, f'bit_{bit}')]
    err, warn = decode_errors(0xFFFFFFFF)
    assert isinstance(err, ErrorFlag) and isinstance(warn, WarningFlag)
    assert int(err) == 0xFFFF and int(warn) == 0xFFFF0000


# --- unit conversions -----------------------------------------------------------------


@given(st.floats(-1200.0, 1200.0), st.floats(10.0, 5000.0))
def test_torque_round_trip_within_half_a_digit(torque: float, full_scale: float) -> None:
    torque = min(max(torque, -full_scale), full_scale)
    digits = bamocar.torque_to_digits(torque, full_scale)
    assert abs(bamocar.digits_to_torque(digits, full_scale) - torque) <= (
        0.5 * full_scale / 32767 + 1e-9)


@given(st.floats(-1e9, 1e9))
def test_torque_saturates(torque: float) -> None:
    digits = bamocar.torque_to_digits(torque, 1200.0)
    assert -32767 <= digits <= 32767
    assert digits == 32767 if torque >= 1200.0 else True


def test_torque_scaling_examples() -> None:
    assert bamocar.torque_to_digits(1200.0, 1200.0) == 32767
    assert bamocar.torque_to_digits(-1200.0, 1200.0) == -32767
    assert bamocar.torque_to_digits(0.0, 1200.0) == 0
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueOutOfRangeError, match='torque'):
            bamocar.torque_to_digits(bad, 1200.0)
    with pytest.raises(ValueOutOfRangeError, match='torque_full_scale'):
        bamocar.torque_to_digits(1.0, 0.0)


@given(st.floats(-100.0, 100.0), st.sampled_from([1.0, 5.0, 7.5]))
def test_angle_round_trip(angle: float, ratio: float) -> None:
    counts = bamocar.angle_to_counts(angle, 65536, ratio)
    back = bamocar.counts_to_angle(counts, 65536, ratio)
    assert abs(back - angle) <= math.pi / (65536 * ratio) + 1e-12


def test_steer_counts_are_65536_per_motor_rev_times_the_gearbox() -> None:
    assert bamocar.angle_to_counts(2 * math.pi, 65536, 5.0) == 5 * 65536
    assert bamocar.angle_to_counts(-math.pi, 65536, 5.0) == -5 * 32768
    assert bamocar.counts_to_angle(65536, 65536, 5.0) == pytest.approx(2 * math.pi / 5)
    assert bamocar.angle_to_counts(1e12, 65536, 5.0) == 2 ** 31 - 1


@given(st.floats(-136.0, 136.0))  # |ω| < N_max · 2π / 60 / 5
def test_speed_round_trip(omega: float) -> None:
    digits = bamocar.speed_to_digits(omega, 6500.0, 5.0)
    step = 6500.0 / 32767 * 2 * math.pi / 60 / 5.0
    assert abs(bamocar.digits_to_speed(digits, 6500.0, 5.0) - omega) <= 0.5 * step + 1e-9


def test_speed_scaling_of_bamocar_md() -> None:
    assert bamocar.digits_to_rpm(32767, 6500.0) == 6500.0
    assert bamocar.digits_to_rpm(-16384, 6500.0) == pytest.approx(-3250.1, abs=0.1)
    assert bamocar.rpm_to_digits(6500.0, 6500.0) == 32767
    assert bamocar.digits_to_speed(32767, 6000.0, 1.0) == pytest.approx(6000 * 2 * math.pi / 60)


def test_voltage_and_current() -> None:
    assert bamocar.voltage_to_digits(600.0) == 18900
    assert bamocar.digits_to_voltage(18900) == pytest.approx(600.0)
    with pytest.raises(ValueOutOfRangeError, match='bus voltage'):
        bamocar.voltage_to_digits(-1.0)
    assert bamocar.current_from_digits(1000, 250.0, 500.0) == pytest.approx(100.0)


@given(st.lists(st.integers(-(1 << 20), 1 << 20), min_size=1, max_size=50),
       st.integers(-(1 << 31), (1 << 31) - 1))
def test_unwrap_counts_is_continuous_across_the_wrap(steps: list[int], start: int) -> None:
    true_total = start
    raw_prev: int | None = None
    total = 0
    for step in [0] + steps:
        true_total += step
        raw = ((true_total + (1 << 31)) % (1 << 32)) - (1 << 31)   # what 0x6D carries
        total = bamocar.unwrap_counts(raw_prev, raw, total)
        raw_prev = raw
    assert total == true_total
