"""``wmds tune-lp`` (wmds_mca.tune_cli), through the ``wmds`` entry point, in-process."""

import json
import math

import pytest
from wmds_bringup.cli import main


def run(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    try:
        code = main(['tune-lp', *args])
    except SystemExit as exc:          # argparse refuses an argument
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_tune_lp_prints_t_d_and_the_achieved_peaks(capsys: pytest.CaptureFixture) -> None:
    code, out, err = run(capsys, '--K', '3')
    assert code == 0, err
    assert 'lp_time_constant T = 1.7321 s' in out
    assert 'lp_damping       d = 0.4429' in out
    assert '|ẏ|max = 1.0000 m/s³' in out and '|ÿ|max = 1.0000 m/s⁴' in out


def test_tune_lp_json(capsys: pytest.CaptureFixture) -> None:
    code, out, err = run(capsys, '--K', '6', '--variant', 'drive', '--json')
    assert code == 0, err
    figures = json.loads(out)
    assert figures['lp_time_constant_s'] == pytest.approx(math.sqrt(6.0) / 1.5)
    assert figures['lp_damping'] == pytest.approx(1.52, abs=0.005)
    assert figures['tilt_rate_max_mps3'] == pytest.approx(1.0, abs=1e-9)
    assert figures['tilt_accel_max_mps4'] == pytest.approx(2.25, abs=1e-9)


@pytest.mark.parametrize('value', ['-1', '0', 'nan', 'abc'])
def test_tune_lp_refuses_a_bad_k_naming_it(capsys: pytest.CaptureFixture, value: str) -> None:
    code, _, err = run(capsys, '--K', value)
    assert code == 2
    assert 'argument --K' in err
