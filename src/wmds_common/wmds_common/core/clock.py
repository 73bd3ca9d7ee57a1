"""Steps of the system clock against the monotonic clock.

The nodes stamp with, and judge a stamp's age by, the ROS clock: the system
clock, which can be stepped (an NTP or chrony correction, a virtual machine
resumed after a pause). Deadlines and the plant's simulated time run on the
monotonic clock, which never jumps. :class:`WallAnchor` keeps the offset between
the two current and reports its steps:

- the plant maps its samples' monotonic times onto the ROS clock with it (with a
  fixed offset taken at start-up, one step left every plant stamp 17.6 s old for
  the rest of a CI run, and the watchdog refused every reset as "stale state");
- :class:`wmds_common.clockstep.ClockStepWaker` wakes a node's executor on a step.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ['LOGGED_STEP_NS', 'WallAnchor', 'describe_step']

#: A step of the system clock this large [ns] is logged; smaller ones are counted.
LOGGED_STEP_NS = 50_000_000


def describe_step(step_ns: int) -> str:
    """One phrase for a step of the system clock, for the logs."""
    return f'system clock stepped by {step_ns * 1e-9:+.3f} s against the monotonic clock'


class WallAnchor:
    """The offset from the monotonic clock to the system clock, kept current.

    Feed it, once a tick, a system-clock reading bracketed by two monotonic
    readings (:meth:`update`). The first reading sets the offset; a later one whose
    bracket is wider than ``max_bracket_ns`` is skipped, since a preemption between
    the reads would make it wrong (a wrong first offset is mended by the first
    good reading, which differs from it by more than the tolerance; :meth:`settle`
    before the first stamp spares the stamps that step). The offset
    is replaced when a reading differs from it by more than ``tolerance_ns``,
    which is below the plant's sensor period, so that a slewed clock's small
    corrections keep the stamps in order.

    Parameters
    ----------
    tolerance_ns : int
        Change of the offset [ns] that re-anchors the stamps.
    max_bracket_ns : int
        Widest accepted span [ns] of the two monotonic reads around the system read.
    """

    def __init__(self, tolerance_ns: int = 1_000_000, max_bracket_ns: int = 200_000) -> None:
        if tolerance_ns <= 0 or max_bracket_ns <= 0:
            raise ValueError(f'tolerance_ns ({tolerance_ns}) and max_bracket_ns '
                             f'({max_bracket_ns}) must be positive')
        self.tolerance_ns = tolerance_ns
        self.max_bracket_ns = max_bracket_ns
        self.offset_ns: int | None = None
        #: Whether a reading within ``max_bracket_ns`` has set the offset (see :meth:`settle`).
        self.settled = False
        #: Re-anchorings after the first reading, and the largest of their steps [ns].
        self.steps = 0
        self.largest_step_ns = 0

    def update(self, mono_before_ns: int, wall_ns: int, mono_after_ns: int) -> int:
        """Take one reading; return the step of the offset [ns] it caused (0 for none).

        The first reading sets the offset and returns 0.
        """
        bracket = mono_after_ns - mono_before_ns
        offset = wall_ns - (mono_before_ns + bracket // 2)
        if self.offset_ns is None:
            self.offset_ns = offset
            self.settled = 0 <= bracket <= self.max_bracket_ns
            return 0
        if not self.settled and 0 <= bracket <= self.max_bracket_ns:
            self.settled = True
        if bracket < 0 or bracket > self.max_bracket_ns:
            return 0
        step = offset - self.offset_ns
        if abs(step) <= self.tolerance_ns:
            return 0
        self.offset_ns = offset
        self.steps += 1
        self.largest_step_ns = max(self.largest_step_ns, abs(step))
        return step

    def settle(self, read_mono_ns: Callable[[], int], read_wall_ns: Callable[[], int],
               tries: int = 1000) -> int:
        """Take readings until one within ``max_bracket_ns`` has set the offset.

        Before the first stamp: a first reading with a wide bracket (the process
        preempted between the reads, as at a loaded start-up) would be mended by the
        next good one, and the stamps would step by the error, back in time when the
        first offset was too large: a consumer refuses such a stamp as out of order.
        Returns the readings taken (0 when settled already); after ``tries`` the
        offset is the last reading's and :attr:`settled` false (the next good reading
        mends it).
        """
        if self.settled:
            return 0
        for n in range(1, tries + 1):
            before = read_mono_ns()
            wall = read_wall_ns()
            after = read_mono_ns()
            if 0 <= after - before <= self.max_bracket_ns or n == tries:
                self.offset_ns = None
                self.update(before, wall, after)
                return n
        return tries

    def wall_ns(self, mono_ns: int) -> int:
        """The system-clock time [ns] of monotonic time ``mono_ns``."""
        if self.offset_ns is None:
            raise RuntimeError('WallAnchor.wall_ns before the first reading (call update)')
        return mono_ns + self.offset_ns
