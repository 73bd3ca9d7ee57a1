"""Test support: a stand-in for the six inverters, answering as bamocar.md says.

Used by the bridge's tests where the plant (wmds_sim) is not started: it opens
its own python-can bus, records every frame the bridge sends (with its receive
time) and answers read requests once or cyclically, with the DLCs and the stuff
byte of bamocar.md. Test hooks: make an inverter silent, set error bits, send
raw frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import threading
import time
from typing import Any

import can
from wmds_common.canbus import open_bus

from wmds_drive_can.core import bamocar
from wmds_drive_can.core.bamocar import Reg
from wmds_drive_can.core.drive import BridgeConfig, DriveController, Feedback, Phase


@dataclass
class Device:
    """State of one emulated inverter."""

    rx_id: int
    tx_id: int
    enabled: bool = False
    errors: int = 0
    silent: bool = False
    values: dict[int, int] = field(default_factory=dict)
    cyclic: dict[int, list[float]] = field(default_factory=dict)   # reg -> [period, next]
    frames: list[tuple[float, bytes]] = field(default_factory=list)

    def value(self, reg: int) -> int:
        """The value this device answers for ``reg``."""
        if reg == Reg.STATUS:
            return (1 if self.enabled else 0) | (0 if self.errors else 1 << 4) | 1 << 14
        if reg == Reg.ERRORS:
            return self.errors
        if reg in (Reg.BTB_READY, Reg.RUN_INPUT):
            return 1
        if reg == Reg.BUS_VOLTAGE:
            return 18900
        return self.values.get(reg, 0)


class Responder:
    """Six emulated inverters on a bus of their own (a thread)."""

    def __init__(self, params: dict[str, Any], rx_ids: list[int], tx_ids: list[int]) -> None:
        self.bus = open_bus(params)
        self.devices = [Device(rx, tx) for rx, tx in zip(rx_ids, tx_ids, strict=True)]
        self._by_rx = {d.rx_id: d for d in self.devices}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='test-responder', daemon=True)
        self._thread.start()

    def _reply(self, dev: Device, reg: int) -> None:
        info = bamocar.REGISTERS.get(reg)
        if info is None or dev.silent:
            return
        data = bamocar.encode_reply(reg, dev.value(reg))
        try:
            self.bus.send(can.Message(arbitration_id=dev.tx_id, data=data,
                                      is_extended_id=False))
        except can.CanError:
            pass   # the link is down (a test's doing): an inverter cut off says nothing

    def _handle(self, msg: can.Message, t: float) -> None:
        dev = self._by_rx.get(msg.arbitration_id)
        if dev is None or dev.silent or msg.is_remote_frame:
            return
        data = bytes(msg.data)
        with self._lock:
            dev.frames.append((t, data))
        cmd = bamocar.decode_command(data)
        reg = int(cmd.reg)
        if reg == Reg.READ_REQUEST:
            request = bamocar.decode_read_request(data)
            if request.stop:
                dev.cyclic.pop(int(request.reg), None)
            elif request.once:
                self._reply(dev, int(request.reg))
            else:
                dev.cyclic[int(request.reg)] = [request.period_ms * 1e-3, t]
        elif reg == Reg.MODE:
            dev.enabled = cmd.value == bamocar.MODE_ENABLE and not dev.errors
        elif reg == Reg.CLEAR_ERRORS and not dev.enabled:
            dev.errors = 0
        elif reg == Reg.TORQUE_SETPOINT:
            dev.values[Reg.TORQUE_ACTUAL] = cmd.value if dev.enabled else 0
            dev.values[reg] = cmd.value
        elif reg == Reg.POSITION_SETPOINT:
            dev.values[Reg.ACTUAL_POSITION] = cmd.value
            dev.values[reg] = cmd.value
        else:
            dev.values[reg] = cmd.value

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.002)
            except can.CanError:      # the link taken down by a test: wait for it
                time.sleep(0.01)
                continue
            # Everything queued first, then one pass over the cyclic replies (not one
            # per frame: the bus brings ~3500 frames/s, its own replies included).
            for n in range(500):
                if msg is None:
                    break
                try:
                    # The kernel's receive time: this thread may be late on a loaded
                    # machine, and a test compares the times with the sender's.
                    self._handle(msg, msg.timestamp or time.time())
                except (bamocar.CodecError, can.CanError):
                    pass
                try:
                    msg = self.bus.recv(timeout=0.0) if n < 499 else None
                except can.CanError:
                    msg = None
            t = time.time()
            for dev in self.devices:
                for reg, slot in list(dev.cyclic.items()):
                    if t >= slot[1]:
                        slot[1] = max(slot[1] + slot[0], t)
                        if dev.errors and reg == Reg.STATUS:
                            dev.enabled = False
                        self._reply(dev, reg)

    def send_raw(self, can_id: int, data: bytes, **kwargs: Any) -> None:
        """Put any frame on the bus (malformed-frame tests)."""
        self.bus.send(can.Message(arbitration_id=can_id, data=data,
                                  is_extended_id=kwargs.pop('is_extended_id', False),
                                  **kwargs))

    def frames(self, index: int) -> list[tuple[float, bytes]]:
        """What inverter ``index`` received so far: (receive time [s, time.time() base], data)."""
        with self._lock:
            return list(self.devices[index].frames)

    def close(self) -> None:
        """Stop the thread and the bus."""
        self._stop.set()
        self._thread.join(2.0)
        self.bus.shutdown()


def locked_controller(profile: str = 'prototype') -> tuple[DriveController, float]:
    """A DriveController of ``profile`` run through its start-up writes, and the time then.

    For tests of the pure core: time is passed in, no bus.
    """
    from wmds_common.core.profiles import load_profile
    cfg = BridgeConfig.from_params(load_profile(profile).for_node('can_bridge'))
    ctl = DriveController(cfg, 0.0)
    t = 0.0
    while ctl.phase == Phase.CONFIGURING and t < 5.0:
        ctl.tick(t, True, [Feedback() for _ in range(6)])
        t += 0.005
    if ctl.phase != Phase.LOCKED:
        raise AssertionError(f'start-up writes not done after {t:.2f} s: {ctl.phase}')
    return ctl, t
