"""The can_bridge's sequences without a bus or a clock (bamocar.md, "Sequences").

:class:`DriveController` is the bridge's state machine (:class:`Phase`): start-up
writes, the enable sequence (:class:`EnableStep`) and the disable sequence with
paced configuration writes, and the setpoint frames of every cycle. The rest of
the bridge's core sits beside it:

- :mod:`.bridge_config`: the parameters (:class:`~.bridge_config.BridgeConfig`);
- :mod:`.wheel_cmd`: the wheel_cmd sample, checked;
- :mod:`.feedback`: frames out (:class:`~.feedback.Frame`), replies in
  (:class:`~.feedback.FeedbackStore`) and the joint states from them;
- :mod:`.health`: the verdict per inverter;
- :mod:`.bamocar`: the codec of bamocar.md (bytes to and from values).

Time ``t`` is always passed in (a monotonic clock, seconds).
"""

from __future__ import annotations

from collections.abc import Sequence
import enum
import math

from . import bamocar
from .bamocar import Reg
from .bridge_config import BridgeConfig
from .feedback import Feedback, Frame, joint_state
from .wheel_cmd import WheelCommand

__all__ = ['Phase', 'EnableStep', 'DriveController', 'steer_torque']


class Phase(enum.Enum):
    """What the bridge is doing with the inverters."""

    CONFIGURING = 'configuring'   # start-up: lock, cyclic requests, CAN time-out
    LOCKED = 'locked'             # disabled, zero torque streamed as keep-alive
    ENABLING = 'enabling'         # the enable sequence of bamocar.md
    ENABLED = 'enabled'           # setpoints streamed
    DISABLING = 'disabling'       # torque 0 sent, lock next


class EnableStep(enum.Enum):
    """The enable sequence of bamocar.md, in order.

    ``PRE_LOCK`` and ``PRE_CLEAR`` run only when error bits are latched at the
    start: a latched error (a CAN time-out, say) takes BTB ready away, so the read
    of 0xE2 could never succeed before the errors are cleared (locked first).
    """

    PRE_LOCK = 'lock before clearing latched errors (51 04 00)'
    PRE_CLEAR = 'clear latched errors (8E 00 00)'
    READ_BTB = 'read BTB ready (0xE2)'
    LOCK = 'lock (51 04 00)'
    READ_RUN = 'read RUN input (0xE8)'
    CLEAR_ERRORS = 'clear errors (8E 00 00)'
    SET_TIMEOUT = 'set CAN time-out (0xD0)'
    ENABLE = 'enable (51 00 00)'


_READ_STEPS = {EnableStep.READ_BTB: Reg.BTB_READY, EnableStep.READ_RUN: Reg.RUN_INPUT}


def steer_torque(delta_ref: float, rate_ref: float, delta: float, rate: float, kp: float,
                 kd: float, limit: float) -> float:
    """Steer-axis torque of the bridge's own position loop (torque mode), saturated.

    ``kp (δ_ref - δ) + kd (δ̇_ref - δ̇)`` limited to ±``limit`` [N m]; angles [rad],
    rates [rad/s], ``kp`` [N m/rad], ``kd`` [N m s/rad].

    Examples
    --------
    >>> steer_torque(0.1, 0.0, 0.0, 0.0, 1000.0, 10.0, 50.0)
    50.0
    """
    torque = kp * (delta_ref - delta) + kd * (rate_ref - rate)
    return max(-limit, min(limit, torque))


class DriveController:
    """Start-up, enable/disable and the setpoint frames of the six inverters.

    The node calls :meth:`tick` at ``min_rate`` with the stop flag and a feedback
    snapshot and sends the configuration frames it returns; it calls
    :meth:`setpoints` on every wheel_cmd and whenever :meth:`repeat_due` says so.
    Configuration writes go one per inverter per slot, slots at least
    ``config_write_interval`` apart (bamocar.md: back-to-back writes are dropped).

    Parameters
    ----------
    cfg : BridgeConfig
        The checked parameters.
    t : float
        Start time [s].
    """

    def __init__(self, cfg: BridgeConfig, t: float) -> None:
        self.cfg = cfg
        self.inv = cfg.inverters
        self.phase = Phase.CONFIGURING
        self.step: EnableStep | None = None
        self.t_start = t
        self.t_enabled = math.nan
        self._slots: list[list[Frame]] = self.startup_slots()
        self._last_write = -math.inf
        self._last_setpoints = -math.inf
        self._step_issued = -math.inf
        self._step_tries = 0
        self._retry_after = -math.inf
        self._steer_hold: list[float] | None = None
        self._command: WheelCommand | None = None
        self._command_t = -math.inf
        self._command_age = 0.0
        self._poll_next = t + cfg['poll_period']
        self._poll_index = 0
        self._clear_next = -math.inf
        self.failure = ''       # why the last enable failed ('' while none)
        self._feedback: Sequence[Feedback] = ()
        self.events: list[str] = []

    # frames --------------------------------------------------------------------------

    def _all(self, data: bytes) -> list[Frame]:
        return [Frame(inv.rx_id, data) for inv in self.inv.inverters]

    def startup_slots(self) -> list[list[Frame]]:
        """Start-up writes: lock, the cyclic requests, then the CAN time-out."""
        slots = [self._all(bamocar.encode_command(Reg.MODE, bamocar.MODE_LOCK))]
        for reg, period in zip(self.cfg['feedback_registers'], self.cfg['feedback_periods_ms'],
                               strict=True):
            slots.append(self._all(bamocar.encode_read_request(reg, period)))
        slots.append(self._all(bamocar.encode_command(Reg.CAN_TIMEOUT,
                                                      self.inv.can_timeout_ms)))
        return slots

    def shutdown_slots(self) -> list[list[Frame]]:
        """Orderly stop: torque 0, lock, then stop every cyclic request (0xFF)."""
        slots = [self._all(bamocar.encode_command(Reg.TORQUE_SETPOINT, 0)),
                 self._all(bamocar.encode_command(Reg.MODE, bamocar.MODE_LOCK))]
        for reg in self.cfg['feedback_registers']:
            slots.append(self._all(bamocar.encode_read_request(reg, bamocar.READ_STOP)))
        return slots

    # commands ------------------------------------------------------------------------

    def command(self, cmd: WheelCommand, t: float, stamp_age: float) -> None:
        """Take a new wheel_cmd received at ``t`` whose stamp was ``stamp_age`` old [s]."""
        self._command = cmd
        self._command_t = t
        self._command_age = stamp_age

    def command_age(self, t: float) -> float:
        """Age of the last command now, from its stamp [s] (inf when none)."""
        if self._command is None:
            return math.inf
        return self._command_age + (t - self._command_t)

    @property
    def has_command(self) -> bool:
        """True once a wheel_cmd has been taken."""
        return self._command is not None

    def command_fresh(self, t: float) -> bool:
        """True while the last command is not older than ``cmd_timeout``."""
        return self.command_age(t) <= self.cfg['cmd_timeout']

    @property
    def sends_on_command(self) -> bool:
        """True when a new wheel_cmd goes out at once (LOCKED: zeros, ENABLED: setpoints).

        In the other phases configuration writes are being paced; the keep-alive
        of :meth:`tick`'s caller covers the inverters' CAN time-out meanwhile.
        """
        return self.phase in (Phase.LOCKED, Phase.ENABLED)

    def repeat_due(self, t: float) -> bool:
        """True when the last setpoints are older than the repeat period."""
        return t - self._last_setpoints >= 0.9 / self.cfg['min_rate']

    def setpoints(self, t: float, feedback: Sequence[Feedback]) -> list[Frame]:
        """The six setpoint frames for now (zero torque unless ENABLED with a fresh command)."""
        self._last_setpoints = t
        if self.phase != Phase.ENABLED:
            return self._all(bamocar.encode_command(Reg.TORQUE_SETPOINT, 0))
        fresh = self.command_fresh(t)
        cmd = self._command
        signs = self.cfg['inverter_signs']
        frames = []
        for i, inv in enumerate(self.inv.inverters[:3]):
            torque = cmd.torque[i] if (cmd is not None and fresh) else 0.0
            limit = self.cfg.wheel_torque_max
            torque = max(-limit, min(limit, torque)) * signs[i]
            digits = bamocar.torque_to_digits(torque, self.inv.torque_full_scale)
            frames.append(Frame(inv.rx_id, bamocar.encode_command(Reg.TORQUE_SETPOINT, digits)))
        if cmd is not None:
            self._steer_hold = list(cmd.steer)
        hold = self._steer_hold or [0.0, 0.0, 0.0]
        for k, inv in enumerate(self.inv.inverters[3:]):
            rate_ref = cmd.steer_rate[k] if (cmd is not None and fresh) else 0.0
            frames.append(self._steer_frame(k, inv.rx_id, hold[k], rate_ref, feedback))
        return frames

    def _steer_frame(self, k: int, rx_id: int, delta_ref: float, rate_ref: float,
                     feedback: Sequence[Feedback]) -> Frame:
        sign = self.cfg['inverter_signs'][3 + k]
        offset = self.cfg['steer_angle_offsets'][k]
        if self.cfg['steer_mode'] == 'position':
            counts = bamocar.angle_to_counts(sign * (delta_ref - offset),
                                             self.inv.position_counts_per_rev,
                                             self.cfg.gear_ratio)
            return Frame(rx_id, bamocar.encode_command(Reg.POSITION_SETPOINT, counts))
        angle, rate, _ = self._steer_measured(k, feedback)
        if angle is None or rate is None:
            torque = 0.0
        else:
            torque = steer_torque(delta_ref, rate_ref, angle, rate, self.cfg['steer_kp'],
                                  self.cfg['steer_kd'], self.cfg.steer_torque_max)
        digits = bamocar.torque_to_digits(sign * torque, self.inv.steer_torque_full_scale)
        return Frame(rx_id, bamocar.encode_command(Reg.TORQUE_SETPOINT, digits))

    def _steer_measured(self, k: int, feedback: Sequence[Feedback]
                        ) -> tuple[float | None, float | None, float | None]:
        positions, velocities, efforts = joint_state(feedback, self.cfg)
        return positions[3 + k], velocities[3 + k], efforts[3 + k]

    def reconfigure(self, why: str) -> None:
        """Start again from the start-up writes: lock, cyclic requests, CAN time-out.

        For a bus that failed and is back (:class:`~wmds_drive_can.canlink.CanLink`
        drops the frames of a failing bus): the cyclic requests or the lock may have
        been lost, and an inverter whose CAN time-out ran out has disabled itself.
        Locking first is the safe start; the enable sequence follows as after a
        start-up.
        """
        self.phase = Phase.CONFIGURING
        self.step = None
        self._slots = self.startup_slots()
        self._last_write = -math.inf
        self._log(f'start-up writes again: {why}')

    # the sequence --------------------------------------------------------------------

    def _emit_slot(self, t: float) -> list[Frame]:
        if self._slots and t - self._last_write >= self.cfg['config_write_interval']:
            self._last_write = t
            return self._slots.pop(0)
        return []

    def _log(self, text: str) -> None:
        self.events.append(text)

    def tick(self, t: float, stop: bool, feedback: Sequence[Feedback]) -> list[Frame]:
        """Advance start-up and the enable/disable sequences; return frames to send now.

        Parameters
        ----------
        t : float
            Now [s].
        stop : bool
            /safety/stop (true until the first message arrives).
        feedback : sequence of 6 Feedback
            Snapshot of the replies.
        """
        if self.phase == Phase.CONFIGURING:
            frames = self._emit_slot(t)
            if not self._slots:
                self.phase = Phase.LOCKED
                self._log('start-up writes done: locked, cyclic feedback requested, '
                          f'CAN time-out {self.inv.can_timeout_ms} ms')
            return frames
        if stop and self.phase in (Phase.ENABLING, Phase.ENABLED):
            self._begin_disable(t, 'stop requested')
        if self.phase == Phase.DISABLING:
            frames = self._emit_slot(t)
            if not self._slots:
                self.phase = Phase.LOCKED
                self._log('disabled: torque 0, locked')
            return frames
        self._feedback = feedback
        if self.phase == Phase.LOCKED:
            if not stop and t >= self._retry_after:
                self._begin_enable(t)
            else:
                return self._clear_latched(t) or self._poll(t)
        if self.phase == Phase.ENABLING:
            return self._enable_tick(t, feedback)
        if self.phase == Phase.ENABLED:
            problem = self._confirm_enabled(t, feedback)
            if problem:
                self._fail(t, problem)
                return []
            return self._poll(t)
        return []

    def _clear_latched(self, t: float) -> list[Frame]:
        """While locked, clear a latched CAN time-out (8E 00 00, allowed only while locked).

        Only the bus-timeout bit, which the bridge's own stall causes (a gap in the
        zero-torque stream while the base stands): it would otherwise keep the bridge
        in ERROR and the watchdog from ever arming. Every other error stays latched
        until the enable sequence (after an explicit arm) clears it. At most once per
        ``enable_retry_interval``.
        """
        if t < self._clear_next:
            return []
        timeout_bit = int(bamocar.ErrorFlag.BUS_TIMEOUT)
        latched = [inv for inv, fb in zip(self.inv.inverters, self._feedback, strict=True)
                   if (fb.get(Reg.ERRORS) or 0) & 0xFFFF == timeout_bit]
        if not latched:
            return []
        self._clear_next = t + self.cfg['enable_retry_interval']
        self._log('locked: clearing latched errors of '
                  + ', '.join(inv.role for inv in latched))
        data = bamocar.encode_command(Reg.CLEAR_ERRORS, 0)
        return [Frame(inv.rx_id, data) for inv in latched]

    def _poll(self, t: float) -> list[Frame]:
        regs = self.cfg['poll_registers']
        if not regs or t < self._poll_next:
            return []
        self._poll_next = t + self.cfg['poll_period']
        reg = regs[self._poll_index % len(regs)]
        self._poll_index += 1
        return self._all(bamocar.encode_read_request(reg, bamocar.READ_ONCE))

    def _begin_enable(self, t: float) -> None:
        self.phase = Phase.ENABLING
        latched = any((fb.get(Reg.ERRORS) or 0) & 0xFFFF for fb in self._feedback)
        self.step = EnableStep.PRE_LOCK if latched else EnableStep.READ_BTB
        self._step_issued = -math.inf
        self._step_tries = 0
        self._log('enable sequence started')

    def _begin_disable(self, t: float, why: str) -> None:
        self.phase = Phase.DISABLING
        self.step = None
        self._slots = [self._all(bamocar.encode_command(Reg.TORQUE_SETPOINT, 0)),
                       self._all(bamocar.encode_command(Reg.MODE, bamocar.MODE_LOCK))]
        self._last_write = -math.inf
        self._log(f'disabling ({why})')

    def _fail(self, t: float, problem: str) -> None:
        self.failure = problem
        self._retry_after = t + self.cfg['enable_retry_interval']
        self._log(f'enable failed: {problem}')
        self._begin_disable(t, problem)

    def _enable_tick(self, t: float, feedback: Sequence[Feedback]) -> list[Frame]:
        step = self.step
        assert step is not None
        if t - self._last_write < self.cfg['config_write_interval']:
            return []
        reg = _READ_STEPS.get(step)
        if reg is not None:
            if self._step_tries == 0 or t - self._step_issued > self.cfg['enable_reply_timeout']:
                if self._step_tries >= 3:
                    silent = [inv.role for inv, fb in zip(self.inv.inverters, feedback,
                                                          strict=True)
                              if fb.fresh_since(reg, self._step_issued) is None]
                    self._fail(t, f'no reply to the read of 0x{int(reg):02X} ({reg.name}) '
                                  f'from {", ".join(silent)} after 3 tries of '
                                  f'{self.cfg["enable_reply_timeout"]:g} s')
                    return []
                self._step_tries += 1
                self._step_issued = self._last_write = t
                return self._all(bamocar.encode_read_request(reg, bamocar.READ_ONCE))
            values = [fb.fresh_since(reg, self._step_issued) for fb in feedback]
            if any(v is None for v in values):
                return []
            bad = [f'{inv.role} = {v}' for inv, v in zip(self.inv.inverters, values, strict=True)
                   if v != 1]
            if bad:
                self._fail(t, f'{reg.name} (0x{int(reg):02X}) must be 1: {", ".join(bad)}')
                return []
            self._next_step()
            return []
        self._last_write = t
        if step in (EnableStep.LOCK, EnableStep.PRE_LOCK):
            data = bamocar.encode_command(Reg.MODE, bamocar.MODE_LOCK)
        elif step in (EnableStep.CLEAR_ERRORS, EnableStep.PRE_CLEAR):
            data = bamocar.encode_command(Reg.CLEAR_ERRORS, 0)
        elif step == EnableStep.SET_TIMEOUT:
            data = bamocar.encode_command(Reg.CAN_TIMEOUT, self.inv.can_timeout_ms)
        else:
            data = bamocar.encode_command(Reg.MODE, bamocar.MODE_ENABLE)
            self.phase = Phase.ENABLED
            self.step = None
            self.t_enabled = t
            self.failure = ''
            self._last_setpoints = -math.inf     # the first setpoint goes out at once
            if self._command is None or not self.command_fresh(t):
                self._steer_hold = self._measured_steer(feedback)
            self._log('enabled')
            return self._all(data) + self.setpoints(t, feedback)
        self._next_step()
        return self._all(data)

    def _measured_steer(self, feedback: Sequence[Feedback]) -> list[float]:
        positions = joint_state(feedback, self.cfg)[0]
        return [p if p is not None else 0.0 for p in positions[3:]]

    def _next_step(self) -> None:
        order = list(EnableStep)
        assert self.step is not None
        self.step = order[order.index(self.step) + 1]
        self._step_tries = 0

    def _confirm_enabled(self, t: float, feedback: Sequence[Feedback]) -> str:
        if t - self.t_enabled < self.cfg['enable_confirm_timeout']:
            return ''
        off = []
        for inv, fb in zip(self.inv.inverters, feedback, strict=True):
            stamp = fb.stamps.get(Reg.STATUS, -math.inf)
            # bit 0 of 0x40 as an int: fb.status builds a StatusFlag per call
            if stamp > self.t_enabled + 0.5 * self.cfg['enable_confirm_timeout'] and not (
                    fb.values.get(Reg.STATUS, 0) & bamocar.STATUS_ENABLED_BIT):
                off.append(inv.role)
            elif stamp <= self.t_enabled:
                off.append(f'{inv.role} (no status since the enable)')
        if off:
            return (f'status bit 0 (enabled) of 0x40 is not set on {", ".join(off)} '
                    f'{t - self.t_enabled:.2f} s after the enable')
        return ''
