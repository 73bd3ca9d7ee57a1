"""The plant's steps give the trajectory and the frames they gave before they were made cheaper.

``reference_golden.json`` was written by ``sim_reference.py`` with the plant's code
before the per-step Python was streamlined (tire and dynamics inlined, early-outs in
the emulators); the rewrite keeps every floating-point operation, so the frames are
byte for byte the same and the states agree to rounding.
"""

import json

import pytest
from sim_reference import GOLDEN, reference_run


@pytest.mark.parametrize('profile', ['prototype', 'mbs_study'])
def test_the_reference_run_gives_the_recorded_frames_and_states(profile: str) -> None:
    golden = json.loads(GOLDEN.read_text())[profile]
    run = reference_run(profile)
    assert len(run['states']) == len(golden['states'])
    for k, (got, want) in enumerate(zip(run['states'], golden['states'], strict=True)):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-9), f'state {k} ({(k + 1) * 0.1:.1f} s)'
    assert run['frames'] == golden['frames']
    assert run['frames_sha256'] == golden['frames_sha256']
