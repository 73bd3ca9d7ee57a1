"""Type aliases of the wmds_mca core."""  # noqa: A005 (STYLE.md: aliases in core/types.py)

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ['FloatArray']

#: A float64 array; shapes are given in the docstrings.
FloatArray = NDArray[np.float64]
