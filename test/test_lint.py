"""ament's flake8 and pep257 checks over every package, as ``colcon test`` runs them."""

from pathlib import Path

from ament_flake8.main import main_with_errors as flake8_main
from ament_pep257.main import main as pep257_main
import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
CONFIG = Path(__file__).resolve().parent / 'ament_flake8.ini'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())


@pytest.mark.parametrize('package', PACKAGES)
def test_flake8(package: str) -> None:
    rc, errors = flake8_main(argv=['--config', str(CONFIG), str(SRC / package)])
    assert rc == 0, f'{len(errors)} flake8 errors in {package}:\n' + '\n'.join(errors)


@pytest.mark.parametrize('package', PACKAGES)
def test_pep257(package: str) -> None:
    rc = pep257_main(argv=[str(SRC / package / package), '--convention', 'numpy',
                           '--add-ignore', 'D105', 'D401'])
    assert rc == 0, f'pep257 errors in {package} (see output)'
