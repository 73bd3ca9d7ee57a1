"""Pure core of wmds_mca: no rclpy, no python-can, no clock.

- :mod:`.maneuvers`: the vehicle-input manoeuvres and log loaders
  (``generate``, ``sample``, ``study_tuning``).
- :mod:`.mca`: the ideal MCA (``Mca``, ``McaParams``), its pre-tuning
  (``pretune``) and the perception-violation counter.
"""

from .maneuvers import generate, ManeuverSeries, sample, study_tuning
from .mca import count_tilt_violations, Mca, McaParams, pretune

__all__ = ['generate', 'ManeuverSeries', 'sample', 'study_tuning', 'count_tilt_violations',
           'Mca', 'McaParams', 'pretune']
