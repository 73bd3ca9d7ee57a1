"""Real-time scheduling of a node's process (SCHED_FIFO), as ros2_control does it.

Each WMDS node is its own process. On a two-core PC seven Python processes at
200 Hz use about two thirds of the CPU, and with the normal time-sharing
scheduler a burst of any other process (a compiler, a test runner, the desktop)
delays a heartbeat past the watchdog's 50 ms. With ``sched_priority`` > 0 every
thread of the process (the executor, the DDS threads, the CAN threads started
later inherit it) runs under ``SCHED_FIFO`` at that priority, ahead of every
time-shared process. The kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) still leaves the rest
of the machine some time should a node spin.

Needs root, ``CAP_SYS_NICE`` or an ``rtprio`` limit (``/etc/security/limits.conf``:
``@realtime - rtprio 98``, the user in group ``realtime``). Where it is refused the
node runs with normal scheduling and says so (a WARN on /diagnostics), as
ros2_control's controller manager does.
"""

from __future__ import annotations

import os

__all__ = ['apply_sched_priority']


def apply_sched_priority(priority: int) -> str:
    """Put every thread of this process under SCHED_FIFO at ``priority``.

    Parameters
    ----------
    priority
        1 … 98; 0 leaves the scheduling as it is.

    Returns
    -------
    str
        ``''`` when applied (or nothing asked), else why not, naming the cause.
    """
    if priority <= 0:
        return ''
    setter = getattr(os, 'sched_setscheduler', None)
    if setter is None:
        return f'sched_priority = {priority}: SCHED_FIFO is not available on this OS'
    param = os.sched_param(priority)
    try:
        tids = [int(tid) for tid in os.listdir('/proc/self/task')]
    except OSError:
        tids = [0]
    try:
        for tid in tids:
            try:
                setter(tid, os.SCHED_FIFO, param)
            except ProcessLookupError:
                pass  # the thread ended meanwhile
    except OSError as exc:
        return (f'sched_priority = {priority} refused by the OS ({exc.strerror}): normal '
                'scheduling; needs root, CAP_SYS_NICE or an rtprio limit in '
                '/etc/security/limits.conf')
    return ''
