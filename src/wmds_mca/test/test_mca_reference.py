"""The MCA core equals its recorded reference (data/mca_reference.npz) to 1e-12.

The reference was recorded from the core before its CPU work (issue 14, commit
8e19bc1) by data/make_mca_reference.py: a T-junction with the study's tuning and a
washout acting on a test-local base, the 8-track in bypass, and the first 120 s of
the urban drive with the second-order limiter and the method_formula convention.
"""

from __future__ import annotations

from pathlib import Path
import sys

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mca_reference_cases import CASES, FIELDS, run_case  # noqa: E402, I100

REFERENCE = Path(__file__).with_name('data') / 'mca_reference.npz'


@pytest.fixture(scope='module')
def reference() -> dict[str, np.ndarray]:
    with np.load(REFERENCE) as data:
        assert tuple(data['fields']) == FIELDS
        return {key: data[key] for key in data.files}


@pytest.mark.parametrize('name', list(CASES))
def test_core_equals_the_recorded_reference(name: str, reference: dict) -> None:
    rows, monitor = run_case(name)
    got = np.array(rows, dtype=np.float64)
    want = reference[name]
    assert got.shape == want.shape
    assert np.all(np.isfinite(got))
    diff = np.abs(got - want)
    worst = np.unravel_index(np.argmax(diff), diff.shape)
    assert diff.max() <= 1e-12, (f'{name}: {FIELDS[worst[1]]} at row {worst[0]} differs by '
                                 f'{diff.max():.3g} from the reference')
    np.testing.assert_allclose(monitor, reference[name + '_monitor'], rtol=0, atol=1e-9)
    if name != 'eight_track_bypass':    # the cases cover a real tilt, washout and limiting
        assert np.max(np.abs(want[:, FIELDS.index('tilt_x')])) > 0.5
        assert np.max(np.abs(want[:, FIELDS.index('washout_x')])) > 0.01
        assert want[:, FIELDS.index('rate_limited')].sum() > 0
