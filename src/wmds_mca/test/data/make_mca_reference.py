"""Record mca_reference.npz: MCA core outputs over three manoeuvres (test_mca_reference.py).

Run from the repository root with the core to record on the path, e.g. the core of
an earlier commit::

    mkdir -p /tmp/ref/wmds_mca/core
    for f in __init__.py core/__init__.py core/mca.py core/maneuvers.py core/types.py; do
        git show COMMIT:src/wmds_mca/wmds_mca/$f > /tmp/ref/wmds_mca/$f; done
    PYTHONPATH=/tmp/ref .venv/bin/python src/wmds_mca/test/data/make_mca_reference.py

The file was recorded from the core of commit 8e19bc1 (before the CPU work of issue 14).
"""

from __future__ import annotations

from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from mca_reference_cases import CASES, FIELDS, run_case  # noqa: E402, I100

import wmds_mca.core.mca as core  # noqa: E402


def main() -> None:
    print(f'recording from {core.__file__}')
    arrays = {}
    for name in CASES:
        rows, monitor = run_case(name)
        arrays[name] = np.array(rows, dtype=np.float64)
        arrays[name + '_monitor'] = np.array(monitor, dtype=np.float64)
        print(f'{name}: {len(rows)} rows, monitor {monitor}')
    out = Path(__file__).with_name('mca_reference.npz')
    np.savez_compressed(out, fields=np.array(FIELDS), **arrays)
    print(f'wrote {out} ({out.stat().st_size} bytes)')


if __name__ == '__main__':
    main()
