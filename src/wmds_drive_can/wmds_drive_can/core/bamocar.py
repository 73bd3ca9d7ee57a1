"""Codec of the Unitek BAMOCAR-D3 CAN protocol (bamocar.md): bytes to values and back.

No bus, no clock: every function turns the data bytes of one frame into values or
values into data bytes. The CAN identifier is the caller's business (each inverter
receives on one id and transmits on another, see :mod:`.inverter_config`).

Frame layout
------------
- To the inverter (command): ``REGID, value little-endian``; DLC 3 for a 16-bit
  value, DLC 5 for a 32-bit value (:func:`encode_command`, :func:`decode_command`).
- From the inverter (reply): ``REGID, value little-endian, stuff byte``; DLC 4 for
  16 bit, DLC 6 for 32 bit. Decoded by DLC, the last byte ignored
  (:func:`encode_reply`, :func:`decode_reply`).
- Read request: ``3D reg t`` with t = 0 once, 1…254 the cyclic period [ms],
  0xFF stop (:func:`encode_read_request`, :func:`decode_read_request`).
- RTR frames are ignored by the inverter; callers drop them before decoding.

Value rules
-----------
Signed registers are two's complement. Encoding a signed value clamps it to the
symmetric range (±32767 for 16 bit, ±2147483647 for 32 bit): 0x8000 (and
0x80000000) is never sent. An unsigned value outside its range is refused
(:class:`ValueOutOfRangeError`): configuration values are not silently changed.

Examples
--------
>>> encode_command(Reg.MODE, MODE_LOCK).hex(' ')
'51 04 00'
>>> encode_command(Reg.TORQUE_SETPOINT, -40000).hex(' ')
'90 01 80'
>>> decode_reply(bytes([0x30, 0xFF, 0x7F, 0x00]))
RegValue(reg=<Reg.ACTUAL_SPEED: 48>, value=32767)
>>> encode_read_request(Reg.ACTUAL_SPEED, 10).hex(' ')
'3d 30 0a'
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

__all__ = [
    'Reg', 'RegisterInfo', 'REGISTERS', 'RegValue', 'ReadRequest',
    'StatusFlag', 'ErrorFlag', 'WarningFlag', 'LIMIT_FLAGS_MASK',
    'CodecError', 'MalformedFrameError', 'UnknownRegisterError', 'ValueOutOfRangeError',
    'MODE_LOCK', 'MODE_ENABLE', 'READ_ONCE', 'READ_STOP', 'CAN_TIMEOUT_OFF',
    'INT16_LIMIT', 'INT32_LIMIT',
    'register_info', 'clamp_signed', 'encode_command', 'decode_command',
    'encode_reply', 'decode_reply', 'encode_read_request', 'decode_read_request',
    'decode_status', 'decode_errors', 'flag_names',
    'torque_to_digits', 'digits_to_torque', 'angle_to_counts', 'counts_to_angle',
    'speed_to_digits', 'digits_to_speed', 'rpm_to_digits', 'digits_to_rpm',
    'voltage_to_digits', 'digits_to_voltage', 'current_from_digits', 'unwrap_counts',
]

#: Largest magnitude of a signed 16-bit value on the bus (0x8000 is never sent).
INT16_LIMIT = 0x7FFF
#: Largest magnitude of a signed 32-bit value on the bus.
INT32_LIMIT = 0x7FFFFFFF
#: Register 0x51 values.
MODE_LOCK = 0x0004
MODE_ENABLE = 0x0000
#: Read-request periods (third byte of ``3D reg t``).
READ_ONCE = 0x00
READ_STOP = 0xFF
#: Register 0xD0 value that switches the CAN time-out off.
CAN_TIMEOUT_OFF = 0xFFFF


class Reg(enum.IntEnum):
    """REGIDs used by the WMDS (bamocar.md, "Registers used")."""

    ACTUAL_CURRENT = 0x20
    ACTUAL_SPEED = 0x30
    SPEED_SETPOINT = 0x31
    READ_REQUEST = 0x3D
    STATUS = 0x40
    MOTOR_TEMPERATURE = 0x49
    IGBT_TEMPERATURE = 0x4A
    AIR_TEMPERATURE = 0x4B
    MODE = 0x51
    RX_ID = 0x68
    TX_ID = 0x69
    ACTUAL_POSITION = 0x6D
    POSITION_SETPOINT = 0x6E
    CAN_BITRATE = 0x73
    CLEAR_ERRORS = 0x8E
    ERRORS = 0x8F
    TORQUE_SETPOINT = 0x90
    TORQUE_ACTUAL = 0xA0
    DEVICE_CURRENT = 0xC6
    SPEED_MAX = 0xC8
    CAN_TIMEOUT = 0xD0
    CURRENT_200PC = 0xD9
    BTB_READY = 0xE2
    RUN_INPUT = 0xE8
    BUS_VOLTAGE = 0xEB


@dataclass(frozen=True, slots=True)
class RegisterInfo:
    """What the codec knows about one register.

    Attributes
    ----------
    width : {16, 32}
        Value width [bit].
    signed : bool
        Two's complement (clamped symmetric when encoded) or unsigned.
    description : str
        Meaning and scaling.
    """

    width: int
    signed: bool
    description: str

    def __post_init__(self) -> None:
        if self.width not in (16, 32):
            raise ValueError(f'register width = {self.width} bit, must be 16 or 32')


#: Width and signedness of every register of bamocar.md.
REGISTERS: dict[Reg, RegisterInfo] = {
    Reg.ACTUAL_CURRENT: RegisterInfo(16, True, 'actual current, A = raw·2·I_dev/(10·I_200%)'),
    Reg.ACTUAL_SPEED: RegisterInfo(16, True, 'actual speed, rpm = raw·N_max/32767'),
    Reg.SPEED_SETPOINT: RegisterInfo(16, True, 'speed setpoint, ±32767 = ±N_max'),
    Reg.READ_REQUEST: RegisterInfo(16, False, 'read request: byte 1 register, byte 2 period'),
    Reg.STATUS: RegisterInfo(32, False, 'status bits (StatusFlag)'),
    Reg.MOTOR_TEMPERATURE: RegisterInfo(16, False, 'motor temperature, raw'),
    Reg.IGBT_TEMPERATURE: RegisterInfo(16, False, 'IGBT temperature, raw'),
    Reg.AIR_TEMPERATURE: RegisterInfo(16, False, 'air temperature, raw'),
    Reg.MODE: RegisterInfo(16, False, 'mode: 0x0004 lock, 0x0000 enable'),
    Reg.RX_ID: RegisterInfo(16, False, 'CAN id the inverter receives on'),
    Reg.TX_ID: RegisterInfo(16, False, 'CAN id the inverter transmits on'),
    Reg.ACTUAL_POSITION: RegisterInfo(32, True, 'actual position, 65536 counts per motor rev'),
    Reg.POSITION_SETPOINT: RegisterInfo(32, True, 'position setpoint, 65536 counts per rev'),
    Reg.CAN_BITRATE: RegisterInfo(16, False, 'CAN bitrate code'),
    Reg.CLEAR_ERRORS: RegisterInfo(16, False, 'clear errors (8E 00 00, only while locked)'),
    Reg.ERRORS: RegisterInfo(32, False, 'errors (bits 0-15) and warnings (bits 16-31)'),
    Reg.TORQUE_SETPOINT: RegisterInfo(16, True, 'torque setpoint, ±32767 = ± full scale'),
    Reg.TORQUE_ACTUAL: RegisterInfo(16, True, 'torque actually applied, scaled like 0x90'),
    Reg.DEVICE_CURRENT: RegisterInfo(16, False, 'device current I_dev'),
    Reg.SPEED_MAX: RegisterInfo(16, False, 'N_max [rpm]'),
    Reg.CAN_TIMEOUT: RegisterInfo(16, False, 'CAN time-out [ms], 0xFFFF off'),
    Reg.CURRENT_200PC: RegisterInfo(16, False, 'I_200% current scaling'),
    Reg.BTB_READY: RegisterInfo(16, False, 'BTB ready, 1 = active'),
    Reg.RUN_INPUT: RegisterInfo(16, False, 'RUN input, 1 = active'),
    Reg.BUS_VOLTAGE: RegisterInfo(16, False, 'DC bus voltage, D3-700: raw ≈ 31.5·V'),
}


class StatusFlag(enum.IntFlag, boundary=enum.KEEP):
    """Bits of register 0x40 (bits 17-28: limit and derating flags, unnamed)."""

    ENABLED = 1 << 0
    DRIVE_OK = 1 << 4
    POSITION_CONTROL = 1 << 7
    SPEED_CONTROL = 1 << 8
    STANDSTILL = 1 << 9
    IN_POSITION = 1 << 13
    READY = 1 << 14
    BRAKE = 1 << 15


#: :attr:`StatusFlag.ENABLED` as a plain int, for per-cycle bit tests (``word &
#: StatusFlag.ENABLED`` builds a StatusFlag on every call).
STATUS_ENABLED_BIT = int(StatusFlag.ENABLED)


#: Status bits 17-28: limit and derating flags.
LIMIT_FLAGS_MASK = ((1 << 29) - 1) ^ ((1 << 17) - 1)


class ErrorFlag(enum.IntFlag, boundary=enum.KEEP):
    """Error bits 0-15 of register 0x8F (bit 13 is not documented)."""

    BAD_PARAMETERS = 1 << 0
    POWER_FAULT = 1 << 1
    RFE_FAULT = 1 << 2
    BUS_TIMEOUT = 1 << 3
    FEEDBACK = 1 << 4
    POWER_VOLTAGE = 1 << 5
    MOTOR_TEMPERATURE = 1 << 6
    DEVICE_TEMPERATURE = 1 << 7
    OVERVOLTAGE = 1 << 8
    PEAK_CURRENT = 1 << 9
    RACE_AWAY = 1 << 10
    USER = 1 << 11
    I2R = 1 << 12
    HARDWARE_FAIL = 1 << 14
    BALLAST = 1 << 15


class WarningFlag(enum.IntFlag, boundary=enum.KEEP):
    """Warning bits 16-31 of register 0x8F, at their position in the 32-bit word."""

    NO_DEVICE_ID = 1 << 16
    ILLEGAL_STATUS = 1 << 17
    RFE_INACTIVE = 1 << 18
    LOW_POWER_VOLTAGE = 1 << 21
    MOTOR_TEMPERATURE = 1 << 22
    DEVICE_TEMPERATURE = 1 << 23
    OVERVOLTAGE = 1 << 24
    PEAK_CURRENT_200PC = 1 << 25
    I2R = 1 << 28
    BALLAST = 1 << 31


class CodecError(ValueError):
    """Base of the codec's errors: the bytes or the value do not fit the protocol."""


class MalformedFrameError(CodecError):
    """A frame whose length (DLC) is not one the protocol allows in that direction."""


class UnknownRegisterError(CodecError):
    """A REGID the codec has no width and signedness for."""


class ValueOutOfRangeError(CodecError):
    """An unsigned value outside its register's range, or a value that is not finite."""


@dataclass(frozen=True, slots=True)
class RegValue:
    """One register and its value, as carried by a command or a reply frame.

    Attributes
    ----------
    reg : Reg or int
        REGID (a :class:`Reg` when known).
    value : int
        The value as an integer (sign applied for signed registers).
    """

    reg: Reg | int
    value: int


@dataclass(frozen=True, slots=True)
class ReadRequest:
    """A ``3D reg t`` read request.

    Attributes
    ----------
    reg : Reg or int
        The register asked for.
    period_ms : int within [0, 255]
        0 once, 1…254 cyclic period [ms], 255 (0xFF) stop.
    """

    reg: Reg | int
    period_ms: int

    @property
    def once(self) -> bool:
        """True for a single read (t = 0)."""
        return self.period_ms == READ_ONCE

    @property
    def stop(self) -> bool:
        """True for stopping a cyclic transmission (t = 0xFF)."""
        return self.period_ms == READ_STOP


#: The :class:`Reg` of each known REGID: a dictionary look-up instead of an enum call
#: (``Reg(reg)``) per decoded frame, which cost about a third of a reply's decoding.
_REG_OF: dict[int, Reg] = {int(r): r for r in Reg}


def _as_reg(reg: int) -> Reg | int:
    return _REG_OF.get(reg, reg)


def register_info(reg: int) -> RegisterInfo:
    """Width and signedness of a register.

    Raises
    ------
    UnknownRegisterError
        The REGID is not in :data:`REGISTERS`.
    """
    known = _REG_OF.get(reg)
    if known is None:
        raise UnknownRegisterError(f'REGID 0x{reg:02X} is not a register of bamocar.md')
    return REGISTERS[known]


def _check_regid(reg: int) -> None:
    if not 0 <= int(reg) <= 0xFF:
        raise ValueOutOfRangeError(f'REGID = {reg}, must be within [0, 0xFF]')


def clamp_signed(value: int, width: int = 16) -> int:
    """Clamp to the symmetric signed range of ``width`` bits (never -2^(width-1)).

    Examples
    --------
    >>> clamp_signed(-32768), clamp_signed(40000), clamp_signed(-5)
    (-32767, 32767, -5)
    """
    limit = INT16_LIMIT if width == 16 else INT32_LIMIT
    return max(-limit, min(limit, int(value)))


def _value_bytes(reg: int, value: int, width: int, signed: bool) -> bytes:
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueOutOfRangeError(f'register 0x{reg:02X} value = {value}, must be finite')
        value = round(value)
    if signed:
        return clamp_signed(value, width).to_bytes(width // 8, 'little', signed=True)
    top = (1 << width) - 1
    if not 0 <= value <= top:
        raise ValueOutOfRangeError(f'register 0x{reg:02X} value = {value}, must be within '
                                   f'[0, 0x{top:X}] (unsigned {width} bit)')
    return int(value).to_bytes(width // 8, 'little', signed=False)


def _layout(reg: int, width: int | None, signed: bool | None) -> tuple[int, bool]:
    if width is None or signed is None:
        info = register_info(reg)
        width = info.width if width is None else width
        signed = info.signed if signed is None else signed
    if width not in (16, 32):
        raise ValueOutOfRangeError(f'width = {width} bit, must be 16 or 32')
    return width, signed


def encode_command(reg: int, value: int, width: int | None = None,
                   signed: bool | None = None) -> bytes:
    """Data bytes of a command to the inverter: REGID, value LE (DLC 3 or 5).

    Parameters
    ----------
    reg : int within [0, 0xFF]
        REGID.
    value : int
        The value; signed values are clamped to ±(2^(width-1) - 1).
    width, signed : optional
        Override the register table (needed for a register not in it) [bit].

    Returns
    -------
    bytes
        3 bytes for a 16-bit register, 5 for a 32-bit one.

    Raises
    ------
    UnknownRegisterError
        ``reg`` is not in the table and ``width``/``signed`` are not given.
    ValueOutOfRangeError
        An unsigned value outside its range, or a non-finite value.

    Examples
    --------
    >>> encode_command(Reg.POSITION_SETPOINT, -1).hex(' ')
    '6e ff ff ff ff'
    """
    _check_regid(reg)
    width, signed = _layout(reg, width, signed)
    return bytes([int(reg)]) + _value_bytes(reg, value, width, signed)


#: Value width [bit] by DLC of a reply and of a command.
_REPLY_WIDTHS = {4: 16, 6: 32}
_COMMAND_WIDTHS = {3: 16, 5: 32}


def _decode(data: bytes, lengths: dict[int, int], direction: str) -> RegValue:
    data = bytes(data)
    width = lengths.get(len(data))
    if width is None:
        allowed = ' or '.join(str(n) for n in lengths)
        raise MalformedFrameError(f'{direction} frame of DLC {len(data)} ({data.hex(" ")}), '
                                  f'must be DLC {allowed}')
    reg = data[0]
    try:
        signed = register_info(reg).signed
    except UnknownRegisterError:
        signed = False
    value = int.from_bytes(data[1:1 + width // 8], 'little', signed=signed)
    return RegValue(_as_reg(reg), value)


def decode_command(data: bytes) -> RegValue:
    """Decode a command to the inverter (the device side, and captures).

    The width follows the DLC (3: 16 bit, 5: 32 bit); the sign follows the
    register table (unknown registers decode as unsigned). A read request decodes
    as register 0x3D with value ``reg | t << 8``; see :func:`decode_read_request`.

    Raises
    ------
    MalformedFrameError
        DLC is not 3 or 5.
    """
    return _decode(data, _COMMAND_WIDTHS, 'command')


def encode_reply(reg: int, value: int, width: int | None = None,
                 signed: bool | None = None) -> bytes:
    """Data bytes of a reply from the inverter: REGID, value LE, stuff byte 0x00.

    Returns
    -------
    bytes
        4 bytes for a 16-bit register, 6 for a 32-bit one.

    Raises
    ------
    UnknownRegisterError, ValueOutOfRangeError
        As :func:`encode_command`.

    Examples
    --------
    >>> encode_reply(Reg.BUS_VOLTAGE, 18900).hex(' ')
    'eb d4 49 00'
    """
    return encode_command(reg, value, width, signed) + b'\x00'


def decode_reply(data: bytes) -> RegValue:
    """Decode a reply from the inverter by its DLC (4: 16 bit, 6: 32 bit), last byte ignored.

    Raises
    ------
    MalformedFrameError
        DLC is not 4 or 6.
    """
    return _decode(data, _REPLY_WIDTHS, 'reply')


def encode_read_request(reg: int, period_ms: int = READ_ONCE) -> bytes:
    """Data bytes of ``3D reg t``.

    Parameters
    ----------
    reg : int within [0, 0xFF]
        The register asked for.
    period_ms : int within [0, 255]
        0 once, 1…254 cyclic period [ms], 0xFF stop.

    Examples
    --------
    >>> encode_read_request(Reg.STATUS, READ_STOP).hex(' ')
    '3d 40 ff'
    """
    _check_regid(reg)
    if not 0 <= int(period_ms) <= 0xFF:
        raise ValueOutOfRangeError(f'read request period = {period_ms} ms, '
                                   f'must be within [0, 255]')
    return bytes([Reg.READ_REQUEST, int(reg), int(period_ms)])


def decode_read_request(data: bytes) -> ReadRequest:
    """Decode ``3D reg t``.

    Raises
    ------
    MalformedFrameError
        Not DLC 3, or the first byte is not 0x3D.
    """
    data = bytes(data)
    if len(data) != 3 or data[0] != Reg.READ_REQUEST:
        raise MalformedFrameError(f'read request must be 3D reg t (DLC 3), got {data.hex(" ")}')
    return ReadRequest(_as_reg(data[1]), data[2])


def decode_status(word: int) -> StatusFlag:
    """Status bits of register 0x40 as flags (unknown bits kept)."""
    return StatusFlag(int(word) & 0xFFFFFFFF)


def decode_errors(word: int) -> tuple[ErrorFlag, WarningFlag]:
    """Split register 0x8F into its error (bits 0-15) and warning (bits 16-31) flags.

    Examples
    --------
    >>> errors, warnings = decode_errors(0x00400008)
    >>> flag_names(errors), flag_names(warnings)
    (['BUS_TIMEOUT'], ['MOTOR_TEMPERATURE'])
    """
    word = int(word) & 0xFFFFFFFF
    return ErrorFlag(word & 0xFFFF), WarningFlag(word & 0xFFFF0000)


def flag_names(flags: enum.IntFlag) -> list[str]:
    """Names of the set bits, lowest first; undocumented bits as ``bit_<n>``."""
    known = {int(member): name for name, member in type(flags).__members__.items()}
    value = int(flags)
    return [known.get(1 << bit, f'bit_{bit}') for bit in range(32) if value & (1 << bit)]


def _finite(name: str, value: float, unit: str) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueOutOfRangeError(f'{name} = {value} {unit}, must be finite')
    return value


def _positive(name: str, value: float, unit: str) -> float:
    value = _finite(name, value, unit)
    if value <= 0.0:
        raise ValueOutOfRangeError(f'{name} = {value:g} {unit}, must be > 0')
    return value


def torque_to_digits(torque: float, full_scale: float) -> int:
    """Torque setpoint digits (register 0x90): 32767 at ``full_scale``, clamped.

    Parameters
    ----------
    torque : float, finite
        Torque at the wheel (or the steer axis) [N m].
    full_scale : float > 0
        Torque at digit 32767 (``torque_full_scale``) [N m].

    Returns
    -------
    int within [-32767, 32767]

    Examples
    --------
    >>> torque_to_digits(600.0, 1200.0), torque_to_digits(-5000.0, 1200.0)
    (16384, -32767)
    """
    torque = _finite('torque', torque, 'N m')
    full_scale = _positive('torque_full_scale', full_scale, 'N m')
    return clamp_signed(round(torque / full_scale * INT16_LIMIT))


def digits_to_torque(digits: int, full_scale: float) -> float:
    """Torque [N m] of torque digits (registers 0x90, 0xA0)."""
    return int(digits) * _positive('torque_full_scale', full_scale, 'N m') / INT16_LIMIT


def angle_to_counts(angle: float, counts_per_rev: int = 65536, gear_ratio: float = 1.0) -> int:
    """Position counts (register 0x6E) of an output angle, clamped to ±2^31-1.

    Parameters
    ----------
    angle : float, finite
        Angle of the output shaft (the steer axis) [rad].
    counts_per_rev : int > 0
        Counts per motor revolution (``position_counts_per_rev``) [counts].
    gear_ratio : float > 0
        Motor revolutions per output revolution (5 for the steer gearbox) [-].

    Examples
    --------
    >>> angle_to_counts(math.pi / 2, 65536, 5.0)
    81920
    """
    angle = _finite('angle', angle, 'rad')
    scale = _positive('position_counts_per_rev', counts_per_rev, 'counts') * _positive(
        'gear_ratio', gear_ratio, '')
    return clamp_signed(round(angle / (2.0 * math.pi) * scale), 32)


def counts_to_angle(counts: int, counts_per_rev: int = 65536, gear_ratio: float = 1.0) -> float:
    """Output angle [rad] of position counts (registers 0x6D, 0x6E)."""
    scale = _positive('position_counts_per_rev', counts_per_rev, 'counts') * _positive(
        'gear_ratio', gear_ratio, '')
    return int(counts) * 2.0 * math.pi / scale


def rpm_to_digits(rpm: float, speed_max_rpm: float) -> int:
    """Speed digits (registers 0x30, 0x31) of a motor speed [rpm], clamped."""
    rpm = _finite('speed', rpm, 'rpm')
    n_max = _positive('speed_max_rpm', speed_max_rpm, 'rpm')
    return clamp_signed(round(rpm / n_max * INT16_LIMIT))


def digits_to_rpm(digits: int, speed_max_rpm: float) -> float:
    """Motor speed [rpm] of speed digits: rpm = raw · N_max / 32767."""
    return int(digits) * _positive('speed_max_rpm', speed_max_rpm, 'rpm') / INT16_LIMIT


def speed_to_digits(omega: float, speed_max_rpm: float, gear_ratio: float = 1.0) -> int:
    """Speed digits of an output angular speed.

    Parameters
    ----------
    omega : float, finite
        Output (wheel or steer axis) angular speed [rad/s].
    speed_max_rpm : float > 0
        N_max, the motor speed at digit 32767 [rpm].
    gear_ratio : float > 0
        Motor revolutions per output revolution [-].

    Examples
    --------
    >>> speed_to_digits(6500.0 * 2 * math.pi / 60.0 / 5.0, 6500.0, 5.0)
    32767
    """
    omega = _finite('angular speed', omega, 'rad/s')
    rpm = omega * _positive('gear_ratio', gear_ratio, '') * 60.0 / (2.0 * math.pi)
    return rpm_to_digits(rpm, speed_max_rpm)


def digits_to_speed(digits: int, speed_max_rpm: float, gear_ratio: float = 1.0) -> float:
    """Output angular speed [rad/s] of speed digits."""
    rpm = digits_to_rpm(digits, speed_max_rpm)
    return rpm * 2.0 * math.pi / 60.0 / _positive('gear_ratio', gear_ratio, '')


def voltage_to_digits(voltage: float, digits_per_volt: float = 31.5) -> int:
    """Register 0xEB digits of a DC bus voltage [V] (D3-700: 31.5 digits per volt).

    Raises
    ------
    ValueOutOfRangeError
        Negative, non-finite, or above the unsigned 16-bit range.
    """
    voltage = _finite('bus voltage', voltage, 'V')
    digits = round(voltage * _positive('bus_voltage_digits_per_volt', digits_per_volt, '/V'))
    if not 0 <= digits <= 0xFFFF:
        raise ValueOutOfRangeError(f'bus voltage = {voltage:g} V, must be within '
                                   f'[0, {0xFFFF / digits_per_volt:.1f}] V')
    return digits


def digits_to_voltage(digits: int, digits_per_volt: float = 31.5) -> float:
    """DC bus voltage [V] of register 0xEB digits."""
    return int(digits) / _positive('bus_voltage_digits_per_volt', digits_per_volt, '/V')


def current_from_digits(digits: int, device_current: float, current_200pc: float) -> float:
    """Actual current [A] of register 0x20: raw · (2 · I_device) / (10 · I_200%).

    ``device_current`` and ``current_200pc`` are the device constants read from
    registers 0xC6 and 0xD9 (bamocar.md gives the formula as here; check it
    against a real unit).
    """
    i_dev = _positive('device current (0xC6)', device_current, '')
    i_200 = _positive('I_200% (0xD9)', current_200pc, '')
    return int(digits) * 2.0 * i_dev / (10.0 * i_200)


def unwrap_counts(previous_raw: int | None, raw: int, total: int) -> int:
    """Continue a position count across the wrap of the signed 32-bit register 0x6D.

    Parameters
    ----------
    previous_raw : int or None
        The last raw value seen (None for the first sample).
    raw : int
        The new raw value (signed 32 bit).
    total : int
        The continuous count so far (ignored for the first sample).

    Returns
    -------
    int
        The continuous count: ``raw`` for the first sample, else ``total`` plus
        the shortest signed step from ``previous_raw`` to ``raw`` modulo 2^32.

    Examples
    --------
    >>> unwrap_counts(2**31 - 10, -2**31 + 5, 2**31 - 10)
    2147483653
    """
    if previous_raw is None:
        return int(raw)
    step = (int(raw) - int(previous_raw)) & 0xFFFFFFFF
    if step >= 1 << 31:
        step -= 1 << 32
    return int(total) + step
