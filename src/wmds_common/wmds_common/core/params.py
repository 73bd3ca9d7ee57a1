"""Parameter specifications: each node's parameters declared once, as data.

A node keeps one tuple of :class:`ParamSpec`; the ROS shell declares every entry
with a descriptor (description, range, read-only) so that rclpy itself refuses
out-of-range values, and offline tools (``wmds analyze``) check a profile against
the same table. Validators return an empty string or a sentence that names the
parameter, its value with the unit and the rule, as
``lp_time_constant = -0.2 s, must be > 0``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any

__all__ = ['ConfigError', 'ParamSpec', 'validate_value', 'validate_values', 'format_value']

ParamValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]


class ConfigError(ValueError):
    """A parameter set is refused: missing, out of range or inconsistent.

    ``problems`` lists one sentence per broken rule; ``str()`` joins them.
    """

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__('; '.join(self.problems))


_TYPES = ('bool', 'int', 'float', 'str', 'bool[]', 'int[]', 'float[]', 'str[]')


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One node parameter.

    Parameters
    ----------
    name : str
        The ROS parameter name (interfaces.md fixes some of them).
    kind : str
        The type: one of ``bool int float str bool[] int[] float[] str[]``.
    description : str
        Meaning, with the unit in brackets, e.g. ``'low-pass damping d [-]'``.
    default : value or None
        ``None`` means required: the value must come from the profile, and a
        missing value is refused at start-up.
    lower, upper : float or None
        Inclusive range of a number, or of every element of a number array.
    choices : tuple of str or None
        Allowed values of a string parameter.
    unit : str
        Unit used in messages (``'s'``, ``'m/s²'``); empty for none.
    read_only : bool
        Refuse changes after start-up.
    safety : bool
        A safety limit: refused while the watchdog is ARMED.
    min_length : int
        Smallest length of an array parameter.
    """

    name: str
    kind: str
    description: str
    default: ParamValue | None = None
    lower: float | None = None
    upper: float | None = None
    choices: tuple[str, ...] | None = None
    unit: str = ''
    read_only: bool = False
    safety: bool = False
    min_length: int = 0

    def __post_init__(self) -> None:
        if self.kind not in _TYPES:
            raise ValueError(f'ParamSpec {self.name}: kind {self.kind!r} not in {_TYPES}')
        if self.lower is not None and self.upper is not None and self.lower > self.upper:
            raise ValueError(f'ParamSpec {self.name}: min {self.lower} > max {self.upper}')
        if self.default is not None:
            problem = validate_value(self, self.default)
            if problem:
                raise ValueError(f'ParamSpec default refused: {problem}')

    @property
    def required(self) -> bool:
        """Tell whether the value must come from the profile (no default)."""
        return self.default is None

    @property
    def is_array(self) -> bool:
        """Tell whether this is one of the ``[]`` types."""
        return self.kind.endswith('[]')


def format_value(value: Any, unit: str = '') -> str:
    """Format a parameter value for a message, with its unit."""
    text = repr(value) if isinstance(value, str) else str(value)
    return f'{text} {unit}' if unit else text


def _check_scalar(spec: ParamSpec, value: Any, base: str) -> str | None:
    """Return the broken rule for one scalar element, or None."""
    if base == 'bool':
        return None if isinstance(value, bool) else 'must be true or false'
    if base == 'str':
        if not isinstance(value, str):
            return 'must be a string'
        if spec.choices is not None and value not in spec.choices:
            return f'must be one of {", ".join(spec.choices)}'
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f'must be a number ({base})'
    if base == 'int' and not isinstance(value, int):
        return 'must be an integer'
    if not math.isfinite(value):
        return 'must be finite'
    if spec.lower is not None and value < spec.lower:
        return f'must be >= {spec.lower:g}'
    if spec.upper is not None and value > spec.upper:
        return f'must be <= {spec.upper:g}'
    return None


def validate_value(spec: ParamSpec, value: Any) -> str:
    """Check one value against its spec.

    Returns
    -------
    str
        ``''`` when the value is valid, else a sentence naming the parameter, the
        value and the rule.

    Examples
    --------
    >>> s = ParamSpec('lp_time_constant', 'float', 'T [s]', lower=0.01, unit='s')
    >>> validate_value(s, -0.2)
    'lp_time_constant = -0.2 s, must be >= 0.01'
    >>> validate_value(s, 1.6)
    ''
    """
    base = spec.kind.removesuffix('[]')
    if spec.is_array:
        if not isinstance(value, list | tuple):
            return f'{spec.name} = {format_value(value, spec.unit)}, must be a list of {base}'
        if len(value) < spec.min_length:
            return (f'{spec.name} has {len(value)} elements, '
                    f'must have at least {spec.min_length}')
        for i, element in enumerate(value):
            if base == 'float' and isinstance(element, int) and not isinstance(element, bool):
                element = float(element)
            rule = _check_scalar(spec, element, base)
            if rule:
                return f'{spec.name}[{i}] = {format_value(element, spec.unit)}, {rule}'
        return ''
    if base == 'float' and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    rule = _check_scalar(spec, value, base)
    return f'{spec.name} = {format_value(value, spec.unit)}, {rule}' if rule else ''


def validate_values(specs: Iterable[ParamSpec], values: Mapping[str, Any],
                    source: str = 'the profile') -> dict[str, Any]:
    """Check a whole set of values and fill in defaults.

    Parameters
    ----------
    specs : iterable of ParamSpec
        The node's table.
    values : mapping
        Values given (by a profile, overrides); unknown names are ignored here.
    source : str
        Where missing values should be given, for the message.

    Returns
    -------
    dict
        Every spec's name with its value (floats as float).

    Raises
    ------
    ConfigError
        Listing every missing or invalid value.
    """
    out: dict[str, Any] = {}
    problems: list[str] = []
    for spec in specs:
        if spec.name in values:
            value = values[spec.name]
        elif spec.default is not None:
            value = spec.default
        else:
            problems.append(f'{spec.name} is not set: give it in {source} ({spec.description})')
            continue
        problem = validate_value(spec, value)
        if problem:
            problems.append(problem)
            continue
        if spec.kind == 'float':
            value = float(value)
        elif spec.kind == 'float[]':
            value = [float(v) for v in value]
        out[spec.name] = value
    if problems:
        raise ConfigError(problems)
    return out
