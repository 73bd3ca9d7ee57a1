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
