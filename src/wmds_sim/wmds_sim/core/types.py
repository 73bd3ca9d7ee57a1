"""Type aliases and value types of the wmds_sim core."""  # noqa: A005 (STYLE.md: core/types.py)

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ['FloatArray', 'CanFrame']

#: A float64 array; the shape is given where it is used.
FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CanFrame:
    """One classic CAN frame as the emulations see it (no bus, no clock).

    Attributes
    ----------
    arbitration_id : int within [0, 0x7FF]
        11-bit identifier.
    data : bytes
        0 to 8 data bytes; the DLC is ``len(data)`` for a data frame.
    is_remote : bool
        A remote (RTR) frame: it carries no data and the emulated devices ignore it.
    """

    arbitration_id: int
    data: bytes = b''
    is_remote: bool = False

    def __post_init__(self) -> None:
        if not 0 <= self.arbitration_id <= 0x7FF:
            raise ValueError(f'CAN id = 0x{self.arbitration_id:X}, must be an 11-bit id '
                             f'within [0, 0x7FF]')
        if len(self.data) > 8:
            raise ValueError(f'CAN frame of {len(self.data)} data bytes, must have at most 8')

    @property
    def dlc(self) -> int:
        """Data length code (the number of data bytes) [-]."""
        return len(self.data)
