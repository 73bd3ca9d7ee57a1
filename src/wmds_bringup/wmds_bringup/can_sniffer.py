"""The benchmark's CAN observer, in a process of its own at the chain's priority.

``wmds bench`` counts frames and bits on the session's bus and the gaps between
the torque setpoints of one inverter. In a thread of the bench process it was
starved by the SCHED_FIFO graph and lost frames (the socket's buffer overflowed),
which then counted as missed cycles. Here it is one process under SCHED_FIFO
(``--sched-priority``) that does nothing but read, keeping:

- per 0.1 s bin of receive time, the frames and their bits (47 + 8·DLC);
- the receive time of every torque setpoint (``0x90``) of ``--torque-id``.

Receive times are the interface's own (kernel stamps for socketcan,
wmds_multicast and udp_multicast). It opens the bus without filters: on
wmds_multicast that is every block's socket, all frames. On SIGINT/SIGTERM it
writes them as JSON to ``--out``::

    python -m wmds_bringup.can_sniffer --interface wmds_multicast --channel 239.74.1.2
        --torque-id 0x201 --out sniff.json     (one line)
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
import signal
import sys
import time

#: Bits of a standard (11-bit) data frame without stuffing: SOF 1, id 11, RTR 1,
#: IDE 1, r0 1, DLC 4, CRC 15, CRC delimiter 1, ACK 2, EOF 7, interframe space 3.
FRAME_OVERHEAD_BITS = 47
TORQUE_REGID = 0x90
BIN = 0.1  # [s]

__all__ = ['BusRecord', 'FRAME_OVERHEAD_BITS', 'TORQUE_REGID', 'missed_cycles']


@dataclass
class BusRecord:
    """What the sniffer saw: frames and bits per bin, the torque setpoints' times."""

    bins: dict[int, list[int]] = field(default_factory=dict)  # bin → [frames, bits]
    torque_times: list[float] = field(default_factory=list)    # receive times [s]

    def add(self, t: float, can_id: int, data: bytes, dlc: int, torque_id: int) -> None:
        """Count one frame received at ``t`` [s]."""
        counts = self.bins.setdefault(math.floor(t / BIN), [0, 0])
        counts[0] += 1
        counts[1] += FRAME_OVERHEAD_BITS + 8 * dlc
        if can_id == torque_id and dlc >= 1 and data[0] == TORQUE_REGID:
            self.torque_times.append(t)

    def totals(self, t0: float, t1: float) -> tuple[int, int, float]:
        """Frames, bits and the time they span [s]: the whole bins inside [t0, t1] [s]."""
        lo, hi = math.ceil(t0 / BIN), math.floor(t1 / BIN) - 1
        frames = bits = 0
        for b, (n, nbits) in self.bins.items():
            if lo <= b <= hi:
                frames += n
                bits += nbits
        return frames, bits, max(hi - lo + 1, 0) * BIN

    def to_json(self) -> dict[str, object]:
        """A JSON-able dict (see :meth:`from_json`)."""
        return {'bin_s': BIN, 'bins': {str(k): v for k, v in self.bins.items()},
                'torque_times': self.torque_times}

    @classmethod
    def from_json(cls, data: dict[str, object]) -> BusRecord:
        """The record :meth:`to_json` wrote."""
        bins = {int(k): list(v) for k, v in dict(data['bins']).items()}  # type: ignore[arg-type]
        return cls(bins, [float(t) for t in data['torque_times']])  # type: ignore[union-attr]


def missed_cycles(times: list[float], period: float, t0: float, t1: float
                  ) -> tuple[int, float, list[tuple[float, float, int]]]:
    """Missed cycles of a stream due every ``period`` [s], within [t0, t1].

    A gap longer than 1.5 periods between two receive times misses
    ``round(gap / period) − 1`` cycles (at least one). Returns the missed
    cycles, the longest gap [s] and each too-long gap as (start, end, missed).
    """
    inside = [t for t in times if t0 <= t <= t1]
    missed, longest, gaps = 0, 0.0, []
    for a, b in zip(inside, inside[1:], strict=False):
        gap = b - a
        longest = max(longest, gap)
        if gap > 1.5 * period:
            n = max(1, round(gap / period) - 1)
            missed += n
            gaps.append((a, b, n))
    return missed, longest, gaps


def main(argv: list[str] | None = None) -> int:
    """Read the bus until SIGINT/SIGTERM, then write the record."""
    from wmds_common.canbus import open_bus
    from wmds_common.realtime import apply_sched_priority
    parser = argparse.ArgumentParser(prog='python -m wmds_bringup.can_sniffer',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('--interface', required=True)
    parser.add_argument('--channel', required=True)
    parser.add_argument('--bitrate', type=int, default=500_000)
    parser.add_argument('--torque-id', type=lambda s: int(s, 0), required=True,
                        help='CAN id of the inverter whose torque setpoints are timed')
    parser.add_argument('--sched-priority', type=int, default=0)
    parser.add_argument('--out', required=True, help='JSON file written at the end')
    args = parser.parse_args(argv)
    # Both, explicitly: a process started in the background of a shell without job
    # control inherits SIGINT ignored, and Python then keeps it so (the record was lost).
    # The handler only notes the stop: a KeyboardInterrupt raised while the bus was
    # still being opened once lost the record too (exit by SIGINT, no file).
    stopping: list[int] = []
    for stop in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop, lambda signum, _frame: stopping.append(signum))
    bus = open_bus({'can_interface': args.interface, 'can_channel': args.channel,
                    'can_bitrate': args.bitrate})
    refusal = apply_sched_priority(args.sched_priority)
    if refusal:
        print(f'can_sniffer: {refusal}', file=sys.stderr, flush=True)
    record = BusRecord()
    try:
        while not stopping:
            msg = bus.recv(0.1)
            if msg is not None:
                record.add(msg.timestamp or time.time(), msg.arbitration_id, bytes(msg.data),
                           msg.dlc, args.torque_id)
    finally:
        bus.shutdown()
        with open(args.out, 'w') as f:
            json.dump(record.to_json(), f)
    return 0


if __name__ == '__main__':
    sys.exit(main())
