"""WallAnchor: the plant's stamps follow steps of the system clock."""

from __future__ import annotations

import pytest
from wmds_common.core.clock import WallAnchor

MS = 1_000_000
S = 1_000_000_000


def test_the_first_reading_sets_the_offset() -> None:
    a = WallAnchor()
    assert a.update(10 * S, 1000 * S + 20_000, 10 * S + 40_000) == 0
    assert a.wall_ns(11 * S) == 1001 * S
    assert a.steps == 0


def test_a_forward_step_of_the_system_clock_moves_the_stamps() -> None:
    """The CI failure: the system clock 17.6 s ahead after a pause; stamps follow it."""
    a = WallAnchor()
    a.update(10 * S, 1000 * S, 10 * S)
    step = a.update(12 * S, 1002 * S + 17_600 * MS, 12 * S)
    assert step == 17_600 * MS
    assert a.wall_ns(12 * S + 5 * MS) == 1002 * S + 17_605 * MS
    assert (a.steps, a.largest_step_ns) == (1, 17_600 * MS)


def test_a_backward_step_is_followed_too() -> None:
    a = WallAnchor()
    a.update(10 * S, 1000 * S, 10 * S)
    assert a.update(11 * S, 1001 * S - 3 * S, 11 * S) == -3 * S
    assert a.wall_ns(11 * S) == 998 * S


def test_drift_within_the_tolerance_keeps_the_offset() -> None:
    """A slewing clock's sub-millisecond drift does not re-anchor (stamps stay regular)."""
    a = WallAnchor(tolerance_ns=MS)
    a.update(0, 500 * S, 0)
    for k in range(1, 10):
        assert a.update(k * S, 500 * S + k * S + k * 100_000, k * S) == 0
    assert a.wall_ns(20 * S) == 520 * S
    # Past the tolerance it re-anchors to the reading.
    assert a.update(11 * S, 511 * S + 1_100_001, 11 * S) == 1_100_001
    assert a.wall_ns(20 * S) == 520 * S + 1_100_001


def test_a_reading_with_a_wide_bracket_is_skipped() -> None:
    """A preemption between the reads would make the offset wrong: such a reading is ignored."""
    a = WallAnchor(max_bracket_ns=200_000)
    a.update(0, 500 * S, 0)
    assert a.update(S, 501 * S + 50 * MS, S + 300_000) == 0
    assert a.wall_ns(2 * S) == 502 * S
    # A clock read out of order (the later one earlier) is skipped as well.
    assert a.update(2 * S, 502 * S + 50 * MS, 2 * S - 1) == 0
    assert a.steps == 0


def test_a_wrong_first_reading_is_mended_by_the_first_good_one() -> None:
    a = WallAnchor(max_bracket_ns=200_000)
    # Preempted for 60 ms after the first monotonic read: the offset is 30 ms off.
    a.update(0, 500 * S + 60 * MS, 60 * MS)
    assert a.wall_ns(0) == 500 * S + 30 * MS
    assert a.update(S, 501 * S, S + 1000) == -30 * MS - 500
    assert a.wall_ns(2 * S) == 502 * S - 500


def test_stamps_before_the_first_reading_and_bad_settings_are_refused() -> None:
    with pytest.raises(RuntimeError, match='before the first reading'):
        WallAnchor().wall_ns(0)
    with pytest.raises(ValueError, match='must be positive'):
        WallAnchor(tolerance_ns=0)


class _Clocks:
    """Monotonic and system readings a test scripts: each read takes the next value."""

    def __init__(self, mono: list[int], wall: list[int]) -> None:
        self.mono, self.wall = iter(mono), iter(wall)

    def read_mono(self) -> int:
        return next(self.mono)

    def read_wall(self) -> int:
        return next(self.wall)


def test_settle_skips_preempted_readings_so_the_stamps_never_step_back() -> None:
    """Settle takes the first unspoilt reading: no stamp steps back after it.

    The hazard: a loaded start-up preempts the plant for 6 ms between its first reads;
    the next tick's good reading would mend the offset by -3 ms, more than the time
    between two samples of one tick, and the watchdog would refuse the second
    /wmds/odom stamp as out of order.
    """
    a = WallAnchor(max_bracket_ns=200_000)
    clocks = _Clocks(mono=[0, 6 * MS, 10 * MS, 10 * MS + 1000],
                     wall=[500 * S + 6 * MS, 500 * S + 10 * MS])
    assert a.settle(clocks.read_mono, clocks.read_wall) == 2
    assert a.settled and a.wall_ns(20 * MS) == 500 * S + 20 * MS - 500
    # a settled anchor: nothing read, nothing changed
    assert a.settle(clocks.read_mono, clocks.read_wall, tries=1) == 0
    assert a.wall_ns(20 * MS) == 500 * S + 20 * MS - 500
    # the next good reading in a tick: no step
    assert a.update(S, 501 * S, S + 1000) == 0 and a.steps == 0


def test_settle_gives_up_after_its_tries_and_the_first_good_update_mends() -> None:
    a = WallAnchor(max_bracket_ns=200_000)
    clocks = _Clocks(mono=[0, 60 * MS, 100 * MS, 160 * MS], wall=[500 * S, 500 * S + 100 * MS])
    assert a.settle(clocks.read_mono, clocks.read_wall, tries=2) == 2
    assert not a.settled and a.wall_ns(130 * MS) == 500 * S + 100 * MS
    assert a.update(S, 501 * S, S + 1000) == 30 * MS - 500
    assert a.settled
