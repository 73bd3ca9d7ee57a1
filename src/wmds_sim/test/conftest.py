"""Test set-up of wmds_sim: the helper modules beside the tests are importable.

The workspace runs pytest in importlib mode (test files of different packages may
share a name), which does not put this folder on sys.path; the helpers have
package-unique names (sim_helpers, sim_bus_client).
"""

from pathlib import Path
import sys

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
