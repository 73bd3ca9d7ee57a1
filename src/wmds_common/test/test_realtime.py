"""apply_sched_priority in a child process: every thread under SCHED_FIFO, or a reason."""

from __future__ import annotations

import json
import subprocess
import sys

from wmds_common.realtime import apply_sched_priority

CHILD = r"""
import json, os, threading, time
from wmds_common.realtime import apply_sched_priority
started = threading.Event()
def idle():
    started.set()
    time.sleep(5)
threading.Thread(target=idle, daemon=True).start()
started.wait()
reason = apply_sched_priority(7)
after = threading.Thread(target=lambda: time.sleep(5), daemon=True)
after.start()
tids = [int(t) for t in os.listdir('/proc/self/task')]
print(json.dumps({'reason': reason, 'policies': [os.sched_getscheduler(t) for t in tids],
                  'priorities': [os.sched_getparam(t).sched_priority for t in tids],
                  'fifo': os.SCHED_FIFO}))
"""


def test_every_thread_gets_the_priority_or_the_reason_is_named() -> None:
    out = subprocess.run([sys.executable, '-c', CHILD], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    result = json.loads(out)
    if result['reason']:
        assert 'sched_priority = 7' in result['reason'] and 'refused' in result['reason']
        assert all(p != result['fifo'] for p in result['policies'])
    else:
        # three threads at least: main, the one before and the one started after
        assert len(result['policies']) >= 3
        assert set(result['policies']) == {result['fifo']}
        assert set(result['priorities']) == {7}


def test_zero_leaves_the_scheduling_alone() -> None:
    assert apply_sched_priority(0) == ''
