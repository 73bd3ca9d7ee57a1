"""The plant's bus reader: frames for its devices with their arrival times, read in the tick."""

import time

import can
from wmds_sim.plant_node import _FrameReader

IDS = {0x201, 0x0F0}


class _StubBus:
    """Hands out queued messages (or raises a queued exception); no file descriptor."""

    def __init__(self, items: list) -> None:
        self.items = list(items)

    def recv(self, timeout: float) -> can.Message | None:
        assert timeout == 0.0  # the reader never blocks
        if not self.items:
            return None
        item = self.items.pop(0)
        if isinstance(item, Exception):
            raise item
        return item

    def fileno(self) -> int:
        raise NotImplementedError


def _msg(can_id: int, stamp: float, **kw) -> can.Message:
    return can.Message(arbitration_id=can_id, data=b'\x90\x00\x10', is_extended_id=False,
                       timestamp=stamp, **kw)


def test_frames_for_the_devices_keep_their_arrival_time_on_the_monotonic_clock() -> None:
    bus = can.Bus(interface='virtual', channel='plant_reader_test', receive_own_messages=False)
    sender = can.Bus(interface='virtual', channel='plant_reader_test')
    try:
        before = time.monotonic()
        for can_id in (0x201, 0x181, 0x0F0):
            sender.send(can.Message(arbitration_id=can_id, data=b'\x01\xa4',
                                    is_extended_id=False))
        sender.send(can.Message(arbitration_id=0x201, data=b'', is_extended_id=True))
        time.sleep(0.02)
        reader = _FrameReader(bus, IDS)
        got: list = []
        reader.take(got)
        after = time.monotonic()
    finally:
        bus.shutdown()
        sender.shutdown()
    assert [f.arbitration_id for _, f in got] == [0x201, 0x0F0]
    assert all(before - 1e-3 <= t <= before + 0.015 for t, _ in got), (before, got, after)
    assert got[0][1].data == b'\x01\xa4'


def test_a_stamp_after_the_reading_or_far_off_is_the_time_of_reading() -> None:
    now_wall = time.time()
    bus = _StubBus([_msg(0x201, now_wall + 0.5), _msg(0x201, now_wall - 5.0),
                    _msg(0x201, now_wall - 0.1)])
    got: list = []
    before = time.monotonic()
    _FrameReader(bus, IDS).take(got)  # type: ignore[arg-type]
    after = time.monotonic()
    assert len(got) == 3
    assert before <= got[0][0] <= after and before <= got[1][0] <= after
    assert got[2][0] < before - 0.05  # a plausible stamp is kept: 0.1 s before the reading


def test_a_receive_error_is_counted_and_the_rest_is_read_at_the_next_tick() -> None:
    bus = _StubBus([_msg(0x201, time.time()), can.CanOperationError('could not unpack'),
                    _msg(0x0F0, time.time())])
    reader = _FrameReader(bus, IDS)  # type: ignore[arg-type]
    got: list = []
    reader.take(got)
    assert [f.arbitration_id for _, f in got] == [0x201]
    assert reader.errors == 1 and 'could not unpack' in reader.last_error
    reader.take(got)
    assert [f.arbitration_id for _, f in got] == [0x201, 0x0F0] and reader.errors == 1
