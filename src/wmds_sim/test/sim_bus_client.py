"""A test-side CAN node: sends frames and collects what the plant answers (tests only)."""

from __future__ import annotations

import threading
import time
from typing import Any

import can
from wmds_common.canbus import open_bus


class BusClient:
    """A python-can bus with a reader thread that keeps every frame with its arrival time."""

    def __init__(self, params: dict[str, Any]) -> None:
        self.bus = open_bus(params)
        self._lock = threading.Lock()
        self.frames: list[tuple[float, int, bytes, bool]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name='test-bus-reader', daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is not None:
                with self._lock:
                    self.frames.append((time.monotonic(), msg.arbitration_id, bytes(msg.data),
                                        msg.is_remote_frame))

    def send(self, can_id: int, data: bytes | str, remote: bool = False) -> float:
        """Send one frame (data as bytes or hex); return the send time."""
        payload = bytes.fromhex(data) if isinstance(data, str) else data
        self.bus.send(can.Message(arbitration_id=can_id, data=payload, is_extended_id=False,
                                  is_remote_frame=remote, dlc=len(payload) if not remote else 0))
        return time.monotonic()

    def since(self, t: float, can_id: int | None = None) -> list[tuple[float, bytes]]:
        """Frames (time, data) received after ``t``, of one id or all."""
        with self._lock:
            return [(ts, d) for ts, i, d, _ in self.frames
                    if ts >= t and (can_id is None or i == can_id)]

    def wait(self, can_id: int, t: float, predicate: Any = None, timeout: float = 10.0
             ) -> bytes | None:
        """The first frame of ``can_id`` after ``t`` that satisfies ``predicate``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for _, data in self.since(t, can_id):
                if predicate is None or predicate(data):
                    return data
            time.sleep(0.005)
        return None

    def read(self, rx: int, tx: int, reg: int, timeout: float = 10.0) -> bytes | None:
        """Ask ``3D reg 00`` and return the reply's data (None when none came)."""
        for _ in range(3):  # a datagram may be lost under load: ask again
            t = self.send(rx, bytes([0x3D, reg, 0x00]))
            reply = self.wait(tx, t, lambda d: len(d) > 0 and d[0] == reg, timeout / 3)
            if reply is not None:
                return reply
        return None

    def close(self) -> None:
        """Stop the reader and close the bus."""
        self._stop.set()
        self._thread.join(2.0)
        self.bus.shutdown()

    def __enter__(self) -> BusClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
