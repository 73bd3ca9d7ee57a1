"""The bridge's side of the codec on the bus: frames out, replies in, never a raise on bad input.

- :class:`Frame`: one frame to send (CAN id and data bytes); sending is the node's job.
- :class:`FeedbackStore`: what the six inverters replied, frame by frame, decoded
  with :mod:`.bamocar` (unknown and malformed frames counted, never raised).
- :class:`Feedback`: the latest replies of one inverter.
- :func:`joint_state`: positions, velocities and efforts of the six joints, in SI
  units, from the replies.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import enum
import math

from . import bamocar
from .bamocar import Reg, StatusFlag
from .bridge_config import BridgeConfig
from .inverter_config import InverterConfig

__all__ = ['Frame', 'FrameKind', 'Feedback', 'FeedbackStore', 'joint_state']


@dataclass(frozen=True, slots=True)
class Frame:
    """One frame to send: 11-bit id and data bytes."""

    can_id: int
    data: bytes


class FrameKind(enum.Enum):
    """How a received frame was taken."""

    REPLY = 'reply'
    FOREIGN = 'foreign'              # an id that is none of the inverters' transmit ids
    MALFORMED = 'malformed'          # RTR, extended id, error frame, DLC not 4 or 6
    UNKNOWN_REGISTER = 'unknown_register'


@dataclass(slots=True)
class Feedback:
    """The latest replies of one inverter.

    Attributes
    ----------
    values : dict
        Last value per REGID.
    stamps : dict
        Receive time of that value per REGID [s].
    last_reply : float
        Receive time of the last valid reply [s] (-inf: none yet).
    position_total : int or None
        Continuous position count (0x6D unwrapped) [counts].
    """

    values: dict[int, int] = field(default_factory=dict)
    stamps: dict[int, float] = field(default_factory=dict)
    last_reply: float = -math.inf
    position_total: int | None = None
    replies: int = 0

    def apply(self, reg: int, value: int, t: float) -> None:
        """Record one reply received at ``t`` [s]."""
        if reg == Reg.ACTUAL_POSITION:
            self.position_total = bamocar.unwrap_counts(
                self.values.get(reg), value, self.position_total or 0)
        self.values[reg] = value
        self.stamps[reg] = t
        self.last_reply = t
        self.replies += 1

    def get(self, reg: int) -> int | None:
        """Last value of a register, None when it never came."""
        return self.values.get(reg)

    def fresh_since(self, reg: int, t: float) -> int | None:
        """The value of ``reg`` if it was received after ``t``, else None."""
        stamp = self.stamps.get(reg)
        return self.values[reg] if stamp is not None and stamp > t else None

    def copy(self) -> Feedback:
        """Return an independent copy, for a snapshot taken under the node's lock.

        Every field by hand: ``dataclasses.replace`` cost about half of a snapshot.
        """
        return Feedback(self.values.copy(), self.stamps.copy(), self.last_reply,
                        self.position_total, self.replies)

    @property
    def status(self) -> StatusFlag:
        """Register 0x40 as flags (empty before the first status)."""
        return bamocar.decode_status(self.values.get(Reg.STATUS, 0))


class FeedbackStore:
    """Take the frames from the bus: replies of the six inverters, everything else counted.

    Parameters
    ----------
    cfg : InverterConfig
        Which ids the inverters transmit on.
    """

    def __init__(self, cfg: InverterConfig) -> None:
        self._index = {inv.tx_id: inv.index for inv in cfg.inverters}
        self.feedback = [Feedback() for _ in cfg.inverters]
        self.counts = dict.fromkeys(FrameKind, 0)
        self.last_problem = ''

    def handle(self, can_id: int, data: bytes, t: float, is_remote: bool = False,
               is_extended: bool = False, is_error: bool = False) -> FrameKind:
        """Classify and record one received frame; never raises on bad input."""
        kind = self._classify(can_id, bytes(data), t, is_remote, is_extended, is_error)
        self.counts[kind] += 1
        return kind

    def _classify(self, can_id: int, data: bytes, t: float, is_remote: bool,
                  is_extended: bool, is_error: bool) -> FrameKind:
        if is_error:
            self.last_problem = 'error frame'
            return FrameKind.MALFORMED
        index = None if is_extended else self._index.get(can_id)
        if index is None:
            return FrameKind.FOREIGN
        if is_remote:
            self.last_problem = f'RTR frame on 0x{can_id:03X}'
            return FrameKind.MALFORMED
        try:
            reply = bamocar.decode_reply(data)
        except bamocar.MalformedFrameError as exc:
            self.last_problem = f'0x{can_id:03X}: {exc}'
            return FrameKind.MALFORMED
        if reply.reg not in bamocar.REGISTERS:
            self.last_problem = f'0x{can_id:03X}: unknown REGID 0x{int(reply.reg):02X}'
            return FrameKind.UNKNOWN_REGISTER
        self.feedback[index].apply(int(reply.reg), reply.value, t)
        return FrameKind.REPLY

    def snapshot(self) -> list[Feedback]:
        """Copies of the six inverters' feedback."""
        return [fb.copy() for fb in self.feedback]


def joint_state(feedback: Sequence[Feedback], cfg: BridgeConfig
                ) -> tuple[list[float | None], list[float | None], list[float | None]]:
    """Positions [rad], velocities [rad/s] and efforts [N m] of the six joints.

    Order of WHEEL_JOINTS (three drive, three steer); None where the inverter has
    not sent the register yet. Positions are continuous (0x6D unwrapped), the
    steer offset subtracted; efforts come from 0xA0.
    """
    inv = cfg.inverters
    signs = cfg['inverter_signs']
    positions: list[float | None] = []
    velocities: list[float | None] = []
    efforts: list[float | None] = []
    for i, fb in enumerate(feedback):
        sign = signs[i]
        steer = i >= 3
        total = fb.position_total
        if total is None:
            positions.append(None)
        else:
            angle = sign * bamocar.counts_to_angle(total, inv.position_counts_per_rev,
                                                   cfg.gear_ratio)
            positions.append(angle + (cfg['steer_angle_offsets'][i - 3] if steer else 0.0))
        speed = fb.get(Reg.ACTUAL_SPEED)
        velocities.append(None if speed is None else sign * bamocar.digits_to_speed(
            speed, inv.speed_max_rpm, cfg.gear_ratio))
        torque = fb.get(Reg.TORQUE_ACTUAL)
        full = inv.steer_torque_full_scale if steer else inv.torque_full_scale
        efforts.append(None if torque is None else sign * bamocar.digits_to_torque(
            torque, full))
    return positions, velocities, efforts
