"""What the bridge reports from the feedback: the health of each inverter.

- :func:`assess`: one health verdict per inverter (silent, error bits, warnings,
  disabled while it should be enabled); :func:`status_key`: what a reader of
  /drive/status acts on, cheap enough for every cycle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

from . import bamocar
from .bamocar import Reg, STATUS_ENABLED_BIT, StatusFlag
from .drive import DriveController, Phase
from .feedback import Feedback

__all__ = ['LEVEL_OK', 'LEVEL_WARN', 'LEVEL_ERROR', 'InverterHealth', 'assess', 'status_key']

#: Diagnostic levels (the values of the ROS DiagnosticStatus message).
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2


@dataclass(frozen=True, slots=True)
class InverterHealth:
    """The verdict on one inverter.

    Attributes
    ----------
    level : int
        LEVEL_OK, LEVEL_WARN or LEVEL_ERROR.
    message : str
        The cause, naming the inverter, the quantity and the rule.
    values : dict of str
        Decoded figures for /drive/status.
    """

    level: int
    message: str
    values: dict[str, str]


def assess(feedback: Sequence[Feedback], controller: DriveController, t: float
           ) -> list[InverterHealth]:
    """One verdict per inverter, in the order of INVERTER_ROLES.

    ERROR: silent for longer than ``reply_timeout`` (after ``startup_grace`` when
    it never replied), any error bit, or status bit 0 clear while ENABLED (after
    ``enable_confirm_timeout``). WARN: a warning bit, or no reply yet within the
    grace time.
    """
    cfg = controller.cfg
    out = []
    for inv, fb in zip(cfg.inverters.inverters, feedback, strict=True):
        errors, warnings = bamocar.decode_errors(fb.get(Reg.ERRORS) or 0)
        status = fb.status
        age = t - fb.last_reply
        values = {
            'enabled': str(StatusFlag.ENABLED in status).lower(),
            'phase': controller.phase.value,
            'errors': ' '.join(bamocar.flag_names(errors)) or 'none',
            'warnings': ' '.join(bamocar.flag_names(warnings)) or 'none',
            'status_bits': ' '.join(bamocar.flag_names(status)) or 'none',
            'last_reply_age_ms': f'{age * 1e3:.1f}' if math.isfinite(age) else 'never',
            'rx_id': f'0x{inv.rx_id:03X}', 'tx_id': f'0x{inv.tx_id:03X}',
            'replies': str(fb.replies),
        }
        raw_voltage = fb.get(Reg.BUS_VOLTAGE)
        if raw_voltage is not None:
            volts = bamocar.digits_to_voltage(raw_voltage,
                                              cfg.inverters.bus_voltage_digits_per_volt)
            values['bus_voltage_v'] = f'{volts:.1f}'
        for reg, key in ((Reg.MOTOR_TEMPERATURE, 'motor_temperature_raw'),
                         (Reg.IGBT_TEMPERATURE, 'igbt_temperature_raw'),
                         (Reg.AIR_TEMPERATURE, 'air_temperature_raw'),
                         (Reg.ACTUAL_CURRENT, 'current_raw')):
            raw = fb.get(reg)
            if raw is not None:
                values[key] = str(raw)
        problems: list[tuple[int, str]] = []
        if not math.isfinite(fb.last_reply):
            if t - controller.t_start > cfg['startup_grace']:
                problems.append((LEVEL_ERROR, f'{inv.role} (0x{inv.tx_id:03X}) never replied '
                                              f'within startup_grace '
                                              f'{cfg["startup_grace"]:g} s'))
            else:
                problems.append((LEVEL_WARN, f'{inv.role}: waiting for the first reply'))
        elif age > cfg['reply_timeout']:
            problems.append((LEVEL_ERROR, f'{inv.role} silent: no reply for longer than '
                                          f'reply_timeout {cfg["reply_timeout"] * 1e3:.0f} ms'))
        if errors:
            problems.append((LEVEL_ERROR, f'{inv.role} error bits (0x8F): '
                                          f'{", ".join(bamocar.flag_names(errors))}'))
        if (controller.phase == Phase.ENABLED
                and t - controller.t_enabled > cfg['enable_confirm_timeout']
                and fb.stamps.get(Reg.STATUS, -math.inf) > controller.t_enabled
                and StatusFlag.ENABLED not in status):
            problems.append((LEVEL_ERROR, f'{inv.role} reports disabled (0x40 bit 0 clear) '
                                          f'while the bridge has enabled it'))
        if warnings:
            problems.append((LEVEL_WARN, f'{inv.role} warning bits (0x8F): '
                                         f'{", ".join(bamocar.flag_names(warnings))}'))
        if problems:
            level = max(p[0] for p in problems)
            message = '; '.join(p[1] for p in sorted(problems, key=lambda p: -p[0]))
        else:
            level, message = LEVEL_OK, controller.phase.value
        out.append(InverterHealth(level, message, values))
    return out


def status_key(feedback: Sequence[Feedback], controller: DriveController, t: float
               ) -> tuple[Any, ...]:
    """What a reader of /drive/status acts on, without building the statuses.

    The value changes whenever the level of an inverter in :func:`assess` could
    change, or its enabled flag (0x40 bit 0) or its error or warning bits (0x8F):
    the phase, and per inverter whether it replied (and the grace time is over),
    is silent past ``reply_timeout``, its raw 0x8F, its enabled flag, and whether
    it reports disabled while the bridge has enabled it. Cheap enough for every
    cycle: the node publishes /drive/status at once when it changes.
    """
    cfg = controller.cfg
    grace_over = t - controller.t_start > cfg['startup_grace']
    reply_timeout = cfg['reply_timeout']
    confirm = (controller.phase == Phase.ENABLED
               and t - controller.t_enabled > cfg['enable_confirm_timeout'])
    key: list[Any] = [controller.phase]
    for fb in feedback:
        values = fb.values
        enabled = bool(values.get(Reg.STATUS, 0) & STATUS_ENABLED_BIT)
        if math.isfinite(fb.last_reply):
            heard = 'silent' if t - fb.last_reply > reply_timeout else 'replying'
        else:
            heard = 'never (grace over)' if grace_over else 'never'
        disabled = (confirm and not enabled
                    and fb.stamps.get(Reg.STATUS, -math.inf) > controller.t_enabled)
        key.append((heard, values.get(Reg.ERRORS, 0), enabled, disabled))
    return tuple(key)
