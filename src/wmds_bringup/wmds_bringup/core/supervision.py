"""A profile with its supervision time-outs scaled, for a machine that pauses.

The shipped profiles supervise with tight time-outs (a heartbeat 50 ms late
trips). A machine whose host takes the CPUs for longer than that (this project's
CI VM: up to ~160 ms about once a minute, README.md, "When the machine stalls")
trips a session that the graph itself ran correctly. Two users need the same
graph with looser supervision: the whole-graph functional tests
(:mod:`wmds_bringup.graph_testing`) and ``wmds bench --timeout-factor``, whose
endurance figure (missed cycles in 10 minutes) is about the control path's
cycle, not about the watchdog. The time-outs themselves stay proven on the
shipped profile: the watchdog's tests, ``wmds bench``'s trip latencies.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ['SUPERVISION_TIMEOUTS', 'checked_factor', 'scaled_timeouts_profile']

#: The profile's supervision time-outs, which a pause of the machine runs out
#: (name → the sections that hold it). Each relation the nodes check between them
#: (e.g. the watchdog's loop_overrun against the relay module's relay_timeout_ms)
#: is linear, so one factor for all keeps every set consistent.
SUPERVISION_TIMEOUTS = {
    'heartbeat_timeout': ('watchdog',), 'loop_overrun': ('watchdog',),
    'odom_timeout': ('watchdog', 'mca'), 'drive_status_timeout': ('watchdog',),
    'relay_status_timeout': ('watchdog',), 'relay_feedback_grace': ('watchdog',),
    'state_timeout': ('motion_control',), 'input_max_age': ('mca',),
    'cmd_timeout': ('can_bridge',), 'reply_timeout': ('can_bridge',),
    'inverter_can_timeout_ms': ('/**',), 'relay_timeout_ms': ('/**',)}


def checked_factor(factor: float) -> float:
    """``factor`` if it is finite and at least 1, else ValueError naming it.

    Tighter than shipped is not a profile this project has checked.
    """
    if not math.isfinite(factor) or factor < 1.0:
        raise ValueError(f'time-out factor {factor}: a finite number >= 1')
    return factor


def scaled_timeouts_profile(directory: str | os.PathLike[str], factor: float,
                            profile: str | os.PathLike[str] = 'prototype') -> Path:
    """Write ``profile`` with :data:`SUPERVISION_TIMEOUTS` times ``factor``; return its path.

    Raises
    ------
    ValueError
        ``factor`` is not finite or below 1 (:func:`checked_factor`).
    KeyError
        A time-out is not where :data:`SUPERVISION_TIMEOUTS` says (a renamed
        parameter must not silently keep its tight value).
    """
    import yaml
    from wmds_common.core.profiles import load_profile
    checked_factor(factor)
    source = load_profile(profile)
    sections = {node: dict(params) for node, params in source.sections.items()}
    for name, nodes in SUPERVISION_TIMEOUTS.items():
        for node in nodes:
            if name not in sections.get(node, {}):
                raise KeyError(f'{name} is not in section {node} of {source.path}')
            value = sections[node][name] * factor
            sections[node][name] = int(round(value)) if isinstance(
                sections[node][name], int) else float(value)
    path = Path(directory) / f'{source.name}_timeouts_x{factor:g}.yaml'
    path.write_text(f'# {source.path} with the supervision time-outs x {factor:g} '
                    '(wmds_bringup.core.supervision)\n'
                    + yaml.safe_dump({node: {'ros__parameters': params}
                                      for node, params in sections.items()}, sort_keys=False))
    return path
