"""The process guard (wmds_common.testing.ProcessGuard) in a pytest run of its own.

Each case writes a small test module into a temporary folder, runs pytest on it in
a subprocess with the guard registered (as the workspace's conftest.py does), and
checks what the guard said and that the processes it named are gone.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import textwrap

from wmds_common.testing import pid_gone

CONFTEST = """
from wmds_common.testing import ProcessGuard


def pytest_configure(config):
    config.pluginmanager.register(ProcessGuard(grace=1.0, hard_margin=2.0),
                                  'wmds-process-guard')
"""

#: A stand-in node: named like one (the guard names processes by executable), sleeps,
#: optionally ignores SIGINT (then only SIGKILL ends it), writes its pid to a file.
NODE = """#!{python}
import os, signal, sys, time
if 'deaf' in sys.argv:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
if 'fork' in sys.argv and os.fork():
    os._exit(0)   # the parent goes at once: its child is a grandchild of the test
with open(sys.argv[1], 'a') as f:
    f.write(f'{{os.getpid()}}\\n')
time.sleep(300)
"""

HELPERS = """
import os, subprocess, sys, time
from pathlib import Path

HERE = Path(__file__).parent


def start(tag, *how, session=True):
    pids = HERE / f'{tag}.pids'
    proc = subprocess.Popen([sys.executable, str(HERE / 'plant'), str(pids), *how],
                            start_new_session=session)
    deadline = time.monotonic() + 30
    while not (pids.is_file() and pids.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    return proc
"""


def _run(tmp: Path, tests: str, timeout: float = 180.0) -> subprocess.CompletedProcess[str]:
    (tmp / 'pytest.ini').write_text('[pytest]\n')
    (tmp / 'conftest.py').write_text(CONFTEST)
    (tmp / 'helpers.py').write_text(HELPERS)
    node = tmp / 'plant'
    node.write_text(NODE.format(python=sys.executable))
    node.chmod(0o755)
    (tmp / 'test_inner.py').write_text('from helpers import start\n' + textwrap.dedent(tests))
    env = dict(os.environ, PYTHONPATH=str(tmp))
    return subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider',
                           '-p', 'no:randomly', '-q', '-rA', 'test_inner.py'],
                          cwd=tmp, env=env, capture_output=True, text=True, timeout=timeout)


def _pids(tmp: Path, tag: str) -> list[int]:
    path = tmp / f'{tag}.pids'
    return [int(x) for x in path.read_text().split()] if path.is_file() else []


def test_a_leaked_process_errors_its_test_and_is_killed(tmp_path: Path) -> None:
    result = _run(tmp_path, """
        def test_leaks():
            start('leak')

        def test_leaks_one_deaf_to_sigint_in_our_group():
            start('deaf', 'deaf', session=False)

        def test_leaks_a_grandchild():
            start('grand', 'fork')

        def test_clean():
            proc = start('clean')
            proc.terminate()
            proc.wait(10)
    """)
    out = result.stdout + result.stderr
    assert result.returncode == 1, out
    assert '4 passed, 3 errors' in out, out
    for tag, test in (('leak', 'test_leaks'),
                      ('deaf', 'test_leaks_one_deaf_to_sigint_in_our_group'),
                      ('grand', 'test_leaks_a_grandchild')):
        (pid,) = _pids(tmp_path, tag)
        assert f'ERROR test_inner.py::{test} - ' in out, out
        assert f'plant (pid {pid}) started by test_inner.py::{test}' in out, out
        assert pid_gone(pid), f'{tag}: pid {pid} still runs after the guard'
    assert 'test_clean' not in out.split('short test summary')[1].split('PASSED')[0], out


def test_a_module_fixture_may_outlive_a_test_not_its_module(tmp_path: Path) -> None:
    result = _run(tmp_path, """
        import pytest

        @pytest.fixture(scope='module')
        def kept():
            proc = start('kept')
            yield proc
            proc.terminate()
            proc.wait(10)

        @pytest.fixture(scope='module')
        def forgotten():
            yield start('forgotten')

        def test_one(kept, forgotten):
            pass

        def test_two(kept, forgotten):
            pass
    """)
    out = result.stdout + result.stderr
    (pid,) = _pids(tmp_path, 'forgotten')
    assert '2 passed, 1 error' in out, out
    assert 'ERROR test_inner.py::test_two - ' in out, out
    assert f'plant (pid {pid}) started by test_inner.py' in out, out
    assert 'started by test_inner.py::' not in out, out   # owned by the module, not a test
    assert pid_gone(pid)


def test_the_reaper_kills_what_a_dead_pytest_left(tmp_path: Path) -> None:
    result = _run(tmp_path, """
        import os

        def test_leaks_then_pytest_dies():
            start('orphan')
            os._exit(3)   # as pytest-timeout's thread method or a hard time-out do
    """)
    (pid,) = _pids(tmp_path, 'orphan')
    assert result.returncode == 3, result.stdout + result.stderr
    assert pid_gone(pid), f'pid {pid} still runs after its pytest died'


def test_a_test_stuck_where_pytest_timeout_cannot_reach_is_ended(tmp_path: Path) -> None:
    # SIGALRM blocked: pytest-timeout's signal never arrives, as when the main thread
    # is stuck in C. The hard time-out (1 s + 2 s) dumps the stacks and ends the run;
    # the reaper kills the node the test had started.
    result = _run(tmp_path, """
        import signal, time
        import pytest

        @pytest.mark.timeout(1)
        def test_stuck():
            start('stuck')
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
            time.sleep(120)
    """)
    out = result.stdout + result.stderr
    (pid,) = _pids(tmp_path, 'stuck')
    assert result.returncode == 1, out
    assert 'Timeout (0:00:03)!' in out and 'in test_stuck' in out, out
    assert pid_gone(pid), f'pid {pid} still runs after its pytest was ended'
