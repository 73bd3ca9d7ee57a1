"""Pure core of wmds_mca: no rclpy, no python-can, no clock.

- :mod:`.maneuvers`: the vehicle-input manoeuvres and log loaders
  (``generate``, ``sample``, ``study_tuning``).
- :mod:`.mca`: the ideal MCA (``Mca``, ``McaParams``), its pre-tuning
  (``pretune``) and the perception-violation counter.

The names are loaded on first use (PEP 562): a module that needs only the
manoeuvres or the datagrams (vehicle_input, ``wmds send``) does not import the
MCA's SciPy (about 0.6 s of CPU at every start of such a process).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ['generate', 'ManeuverSeries', 'sample', 'study_tuning', 'count_tilt_violations',
           'Mca', 'McaParams', 'pretune']

_HOME = {'generate': 'maneuvers', 'ManeuverSeries': 'maneuvers', 'sample': 'maneuvers',
         'study_tuning': 'maneuvers', 'count_tilt_violations': 'mca', 'Mca': 'mca',
         'McaParams': 'mca', 'pretune': 'mca'}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    return getattr(importlib.import_module(f'.{home}', __name__), name)
