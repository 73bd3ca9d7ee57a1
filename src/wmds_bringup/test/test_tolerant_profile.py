"""The whole-graph tests' profile: the supervision time-outs scaled, nothing else touched."""

from __future__ import annotations

from pathlib import Path

import pytest
from wmds_bringup import graph_testing
from wmds_bringup.graph_testing import SUPERVISION_TIMEOUTS, tolerant_profile
from wmds_common.core.profiles import load_profile


def test_every_supervision_timeout_is_scaled_and_nothing_else(tmp_path: Path) -> None:
    shipped = load_profile('prototype')
    scaled = load_profile(tolerant_profile(tmp_path, factor=5.0))
    assert scaled.sections.keys() == shipped.sections.keys()
    changed = set()
    for node, params in shipped.sections.items():
        assert scaled.sections[node].keys() == params.keys()
        for name, value in params.items():
            if scaled.sections[node][name] != value:
                changed.add((node, name))
                assert scaled.sections[node][name] == pytest.approx(5.0 * value)
                assert type(scaled.sections[node][name]) is type(value)
    assert changed == {(node, name) for name, nodes in SUPERVISION_TIMEOUTS.items()
                       for node in nodes}
    assert scaled.for_node('watchdog')['heartbeat_timeout'] == pytest.approx(0.25)
    assert load_profile(tolerant_profile(tmp_path)).for_node('watchdog')[
        'heartbeat_timeout'] == pytest.approx(0.05 * graph_testing.TEST_TIMEOUT_FACTOR)


def test_a_timeout_not_where_it_is_listed_is_refused(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(graph_testing.SUPERVISION_TIMEOUTS, 'no_such_timeout', ('watchdog',))
    with pytest.raises(KeyError, match='no_such_timeout'):
        tolerant_profile(tmp_path)


@pytest.mark.parametrize('factor', [0.5, float('nan'), float('inf')])
def test_a_factor_that_would_tighten_or_lose_supervision_is_refused(
        tmp_path: Path, factor: float) -> None:
    with pytest.raises(ValueError, match='time-out factor'):
        tolerant_profile(tmp_path, factor=factor)


def test_every_timing_trip_cause_has_time_outs_that_the_profiles_set() -> None:
    """A re-run needs a stall longer than the time-out behind the trip: each one exists."""
    from wmds_bringup.core.supervision import trip_timeout, TRIP_TIMEOUTS
    from wmds_common.stall_monitor import TIMING_TRIP_CAUSES
    assert set(TRIP_TIMEOUTS) == set(TIMING_TRIP_CAUSES)
    for name in ('prototype', 'full_scale_bc', 'full_scale_wc', 'mbs_study'):
        sections = load_profile(name).sections
        for cause, entries in TRIP_TIMEOUTS.items():
            for section, param in entries:
                assert param in sections[section], f'{name}: {section}.{param} ({cause})'
            got = trip_timeout(cause, lambda s, n, p=sections: p[s].get(n))
            assert got is not None and 0.0 < got < 2.0, (name, cause, got)


def test_the_trip_time_out_is_the_longest_behind_the_cause_and_scales(tmp_path: Path) -> None:
    from wmds_bringup.core.supervision import trip_timeout
    shipped = load_profile('prototype').sections
    scaled = load_profile(tolerant_profile(tmp_path, factor=2.0)).sections

    def value(sections):
        return lambda s, n: sections[s].get(n)
    hb = trip_timeout('heartbeat_lost', value(shipped))
    assert hb == pytest.approx(shipped['watchdog']['heartbeat_timeout'])
    assert trip_timeout('heartbeat_lost', value(scaled)) == pytest.approx(2.0 * hb)
    status = trip_timeout('missing_status', value(shipped))
    assert status == pytest.approx(max(shipped['watchdog']['drive_status_timeout'],
                                       shipped['watchdog']['relay_status_timeout']))
    relay = trip_timeout('relay_driver_fault', value(shipped))
    assert relay == pytest.approx(shipped['/**']['relay_timeout_ms'] * 1e-3)
    for cause in ('geofence', 'manual_trip', 'over_speed', 'emergency_stop', 'nonsense'):
        assert trip_timeout(cause, value(shipped)) is None
