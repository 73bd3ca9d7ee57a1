"""The benchmark's CAN reader: a real process on a real python-can bus, and its arithmetic."""

from __future__ import annotations

import json
from pathlib import Path
import signal
import subprocess
import sys
import time

import can
import pytest
from wmds_bringup.can_sniffer import BusRecord, FRAME_OVERHEAD_BITS, missed_cycles
from wmds_common.canbus import open_bus
from wmds_common.testing import unique_can_channel

TORQUE_ID = 0x201


def test_a_gap_misses_the_cycles_it_spans() -> None:
    times = [0.000, 0.005, 0.010, 0.040, 0.045]  # 30 ms gap: 5 cycles missing at 5 ms
    missed, longest, gaps = missed_cycles(times, 0.005, 0.0, 1.0)
    assert missed == 5
    assert longest == pytest.approx(0.030)
    assert gaps == [(0.010, 0.040, 5)]
    assert missed_cycles(times, 0.005, 0.041, 1.0)[0] == 0  # the gap is outside the window
    assert missed_cycles([0.0, 0.007], 0.005, 0.0, 1.0)[0] == 0  # 1.4 periods: jitter


def test_only_the_torque_setpoints_of_one_inverter_are_timed() -> None:
    record = BusRecord()
    record.add(1.00, TORQUE_ID, bytes([0x90, 0, 0]), 3, TORQUE_ID)
    record.add(1.01, TORQUE_ID, bytes([0x31, 0, 0]), 3, TORQUE_ID)  # another register
    record.add(1.02, 0x202, bytes([0x90, 0, 0]), 3, TORQUE_ID)      # another inverter
    assert record.torque_times == [1.00]
    frames, bits, span = record.totals(0.9, 1.2)
    assert (frames, bits) == (3, 3 * (FRAME_OVERHEAD_BITS + 24))
    assert span == pytest.approx(0.2)  # the whole 0.1 s bins from 0.9 to 1.1
    assert BusRecord.from_json(json.loads(json.dumps(record.to_json()))) == record


def test_the_sniffer_process_times_the_frames_another_process_sends(tmp_path: Path) -> None:
    channel = unique_can_channel()
    out = tmp_path / 'sniff.json'
    sniffer = subprocess.Popen(
        [sys.executable, '-m', 'wmds_bringup.can_sniffer', '--interface', 'wmds_multicast',
         '--channel', channel, '--torque-id', hex(TORQUE_ID), '--out', str(out)])
    bus = open_bus({'can_interface': 'wmds_multicast', 'can_channel': channel,
                    'can_bitrate': 500_000})
    try:
        time.sleep(1.5)  # the sniffer joins the group
        sent: list[float] = []
        for i in range(40):
            if i == 20:
                time.sleep(0.1)  # the sender misses about 20 cycles of 5 ms
            bus.send(can.Message(arbitration_id=TORQUE_ID, data=[0x90, i, 0],
                                 is_extended_id=False))
            bus.send(can.Message(arbitration_id=0x181, data=[0x30, 0, 0, 0],
                                 is_extended_id=False))
            sent.append(time.time())
            time.sleep(0.005)
        time.sleep(0.3)
    finally:
        bus.shutdown()
        sniffer.send_signal(signal.SIGINT)
        sniffer.wait(20)
    record = BusRecord.from_json(json.loads(out.read_text()))
    assert len(record.torque_times) == 40
    frames, bits, _ = record.totals(sent[0] - 1.0, sent[-1] + 1.0)
    assert frames == 80 and bits == 40 * (FRAME_OVERHEAD_BITS + 24) + 40 * (
        FRAME_OVERHEAD_BITS + 32)
    missed, longest, gaps = missed_cycles(record.torque_times, 0.005, sent[0] - 1.0,
                                          sent[-1] + 1.0)
    # the 100 ms pause is one gap of at least 19 missed cycles (the sleeps add jitter)
    assert longest >= 0.1
    assert any(n >= 19 for _, _, n in gaps), gaps


def _catches(pid: int, signum: int) -> bool:
    """Whether process ``pid`` has a handler for ``signum`` (SigCgt of /proc/PID/status)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('SigCgt:'):
            return bool(int(line.split()[1], 16) >> (signum - 1) & 1)
    return False


def test_the_sniffer_writes_its_record_even_when_started_with_sigint_ignored(
        tmp_path: Path) -> None:
    # A shell without job control starts background processes so; the bench stops the
    # sniffer with SIGINT, and its whole record was lost. The signal goes as soon as the
    # handler is in place, which may be before the bus is open: a stop then must still
    # write the (empty) record and exit 0 (a KeyboardInterrupt there failed a CI run).
    out = tmp_path / 'sniff.json'
    sniffer = subprocess.Popen(
        [sys.executable, '-m', 'wmds_bringup.can_sniffer', '--interface', 'wmds_multicast',
         '--channel', unique_can_channel(), '--torque-id', hex(TORQUE_ID), '--out', str(out)],
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        deadline = time.monotonic() + 30.0
        while not _catches(sniffer.pid, signal.SIGINT) and time.monotonic() < deadline:
            assert sniffer.poll() is None, 'the sniffer ended on its own'
            time.sleep(0.05)
        sniffer.send_signal(signal.SIGINT)
        assert sniffer.wait(20) == 0
    finally:
        if sniffer.poll() is None:
            sniffer.kill()
    assert BusRecord.from_json(json.loads(out.read_text())).torque_times == []
