"""Arithmetic on floats and arrays alike: the motion control's formulas are written once.

The step (:class:`.control.MotionController`) calls the allocation and steering
functions with Python floats, one demand per cycle; the offline plan
(:func:`.control.plan_drive`) calls the same functions with arrays of shape (N,),
a whole drive at once. The few operations whose spelling differs between the two
(a branch, min/max, the transcendental functions) go through a namespace,
:func:`ops` of the arguments: :data:`SCALAR` (``math``, builtins, a conditional
expression) for floats, :data:`ARRAY` (numpy) for arrays.

Both use the C library's functions (``math``, element by element for arrays;
numpy's own ``hypot`` and ``arctan2`` round differently in the last bit), so that
an array result equals, element by element and bit for bit, the float result of
the same inputs (test_control.py).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np

__all__ = ['ARRAY', 'SCALAR', 'ops']


def _scalar_where(cond: Any, a: Any, b: Any) -> Any:
    return a if cond else b


def _scalar_divide(a: Any, b: Any, valid: Any, fallback: float) -> Any:
    return a / b if valid else fallback


def _scalar_on_rows(cond: Any, func: Any, base: Any, *args: Any) -> Any:
    return func(*args) if cond else base


def _elementwise(func: Any) -> Any:
    def apply(*x: Any) -> Any:
        arrays = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in x))
        flat = (a.ravel().tolist() for a in arrays)
        shape = arrays[0].shape
        return np.fromiter(map(func, *flat), np.float64, arrays[0].size).reshape(shape)
    return apply


def _array_divide(a: Any, b: Any, valid: Any, fallback: float) -> Any:
    a, b, valid = np.broadcast_arrays(a, b, valid)
    return np.divide(a, b, out=np.full(a.shape, fallback), where=valid)


def _array_on_rows(cond: Any, func: Any, base: Any, *args: Any) -> Any:
    shape = np.shape(cond)
    out = np.array(np.broadcast_to(base, shape), dtype=np.float64)
    out[cond] = func(*(np.broadcast_to(a, shape)[cond] for a in args))
    return out


#: Floats: ``math``, ``min``/``max``, conditional expressions.
#:
#: Every namespace has ``hypot(x, y)``, ``atan2(y, x)``, ``sin``, ``cos``,
#: ``minimum(a, b)``, ``maximum(a, b)``, ``where(cond, a, b)`` (``a`` where ``cond``
#: holds), ``any(cond)``, ``divide(a, b, valid, fallback)`` (a / b where ``valid``,
#: else ``fallback``, no division elsewhere) and ``on_rows(cond, func, base, *args)``
#: (``func(*args)`` where ``cond`` holds, ``base`` elsewhere; for arrays ``func``
#: sees only those elements: a costly iteration that few rows need).
SCALAR = SimpleNamespace(hypot=math.hypot, atan2=math.atan2, sin=math.sin, cos=math.cos,
                         minimum=min, maximum=max, where=_scalar_where, any=bool,
                         divide=_scalar_divide, on_rows=_scalar_on_rows)

#: Arrays: numpy, with ``math``'s functions element by element.
ARRAY = SimpleNamespace(hypot=_elementwise(math.hypot), atan2=_elementwise(math.atan2),
                        sin=_elementwise(math.sin), cos=_elementwise(math.cos),
                        minimum=np.minimum, maximum=np.maximum, where=np.where,
                        any=lambda c: bool(np.any(c)), divide=_array_divide,
                        on_rows=_array_on_rows)


def ops(*values: Any) -> SimpleNamespace:
    """:data:`SCALAR` when every value is a float (or a bool), else :data:`ARRAY`."""
    for x in values:
        if not isinstance(x, (float, bool)):
            return ARRAY
    return SCALAR
