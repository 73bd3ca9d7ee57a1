"""Session.stop (wmds_bringup.graph_testing): the runner and every node it started go.

A stand-in runner that ignores SIGINT starts a stand-in node in a session of its own
(as the runner does) that ignores SIGINT too: SIGKILL of the runner's group alone
would leave the node running (that left seven nodes at SCHED_FIFO behind a failed
whole-graph test).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

from wmds_bringup.graph_testing import RUN_ID_ENV, Session
from wmds_common.testing import pid_gone

RUNNER = r"""
import os, signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
node = subprocess.Popen([sys.executable, '-c',
                         'import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); '
                         'time.sleep(300)'], start_new_session=True)
print(f'node {node.pid}', flush=True)
time.sleep(300)
"""


def test_stop_ends_a_deaf_runner_and_the_node_in_its_own_session() -> None:
    proc = subprocess.Popen([sys.executable, '-c', RUNNER], text=True,
                            env={**os.environ, RUN_ID_ENV: 'stop-test'},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    session = Session(proc, run_id='stop-test')
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith('node '), line
        node = int(line.split()[1])
        code = session.stop(grace=1.0)
        assert code == -signal.SIGKILL
        assert pid_gone(node), f'the node (pid {node}) outlived Session.stop'
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
