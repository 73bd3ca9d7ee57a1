"""The step gives the results recorded from the original (numpy) step: golden_steps.npz.

The reference was recorded with golden_steps.py from the code before the scalar
rewrite of MotionController.step (issue 14); the present step must give the same
results, to 1e-12 relative (1e-12 absolute for values that are ~0), over the four
set-ups and their limit cases (friction, wheel lift, torque, steer rate,
integrator clamp, gaps, repeated stamps, standstill, resets).
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_SPEC = importlib.util.spec_from_file_location('golden_steps',
                                               Path(__file__).parent / 'golden_steps.py')
assert _SPEC is not None and _SPEC.loader is not None
golden = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(golden)

DATA = np.load(Path(__file__).parent / 'data' / 'golden_steps.npz')
CASES = golden.cases()


@pytest.mark.parametrize('index', range(len(CASES)), ids=[c[0] for c in CASES])
def test_step_equals_the_recorded_reference(index: int) -> None:
    name, vehicle, config = CASES[index]
    got = golden.run(vehicle, config, *golden.inputs(seed=index))
    for key in golden.FIELDS + golden.FLAG_FIELDS:
        want = DATA[f'{name}/{key}']
        assert got[key].shape == want.shape, key
        np.testing.assert_allclose(got[key], want, rtol=1e-12, atol=1e-12, err_msg=f'{name} {key}')
