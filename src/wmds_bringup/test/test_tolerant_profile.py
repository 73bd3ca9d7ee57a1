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
