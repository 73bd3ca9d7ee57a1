"""The plant's steps give the trajectory and the frames they gave before they were made cheaper.

``reference_golden.json`` (see ``sim_reference.py``): until the relay opens, what the
plant's code gave before the per-step Python was streamlined (tire and dynamics inlined,
early-outs in the emulators; the rewrite keeps every floating-point operation, so the
frames are byte for byte the same and the states agree to rounding) and before the
drop of the pads was modelled (nothing of it acts while the relay is closed); from the
opening on, what the drop model gave when it was introduced.
"""

import json

import pytest
from sim_reference import GOLDEN, reference_run, states_before_open


@pytest.mark.parametrize('profile', ['prototype', 'mbs_study'])
def test_the_reference_run_gives_the_recorded_frames_and_states(profile: str) -> None:
    golden = json.loads(GOLDEN.read_text())[profile]
    run = reference_run(profile)
    # until the relay opens: the plant before the drop model, frame for frame
    assert run['opened_step'] == golden['opened_step']
    assert run['frames_until_open'] == golden['frames_until_open']
    assert run['frames_sha256_until_open'] == golden['frames_sha256_until_open']
    n = states_before_open(run)
    assert n == 35   # the keep-alives stop at 3.5 s: states 0.1 ... 3.5 s before it
    assert len(run['states']) == len(golden['states'])
    for k, (got, want) in enumerate(zip(run['states'], golden['states'], strict=True)):
        where = f'state {k} ({(k + 1) * 0.1:.1f} s, {"before" if k < n else "after"} the opening)'
        assert got == pytest.approx(want, rel=1e-9, abs=1e-9), where
    # the whole run, the drop of the pads included
    assert run['frames'] == golden['frames']
    assert run['frames_sha256'] == golden['frames_sha256']
