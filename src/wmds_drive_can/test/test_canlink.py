"""The bridge's CanLink on a real python-can bus: error frames, a full transmit queue."""

import errno
import time

import can
from wmds_common.core.can_errors import encode_error_frame
from wmds_drive_can.canlink import CanLink
from wmds_drive_can.core.feedback import Frame


def _link(channel: str, got: list) -> CanLink:
    params = {'can_interface': 'wmds_multicast', 'can_channel': channel, 'can_bitrate': 500000}
    return CanLink(params, [0x181], lambda *frame: got.append(frame), time.time).start()


def _receive_until(link: CanLink, condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        link.receive()
        if condition():
            return True
        time.sleep(0.005)
    return False


def test_error_frames_are_counted_not_handed_on(can_channel: str) -> None:
    got: list = []
    link = _link(can_channel, got)
    other = can.Bus(interface='wmds_multicast', channel=can_channel)
    try:
        for kind in ('bus_error', 'bus_off'):
            can_id, data = encode_error_frame(kind)
            other.send(can.Message(arbitration_id=can_id, data=data, is_error_frame=True,
                                   is_extended_id=False))
        other.send(can.Message(arbitration_id=0x181, data=b'\x30\x00\x00\x00',
                               is_extended_id=False))
        assert _receive_until(link, lambda: link.health.error_frames == 2 and got)
        assert [frame[:2] for frame in got] == [(0x181, b'\x30\x00\x00\x00')]
        assert link.health.state.value == 'bus-off' and link.health.bus_offs == 1
        assert link.connected   # an error frame is the controller's report, not a send failure
    finally:
        other.shutdown()
        link.close()


def test_full_transmit_queue_is_counted_and_not_a_broken_link(can_channel: str) -> None:
    # ENOBUFS as socketcan raises it when the queue (txqueuelen) is full: a fake at the
    # wire, since neither vcan nor the simulated bus fills up.
    link = _link(can_channel, [])
    bus = link._bus
    real_send = bus.send_data   # the link's path on wmds_multicast
    calls = []

    def full(can_id: int, data: bytes, timeout: float | None = None) -> None:
        calls.append(can_id)
        if len(calls) >= 2:
            raise can.CanOperationError('Failed to transmit: No buffer space available',
                                        errno.ENOBUFS)
        real_send(can_id, data, timeout)

    try:
        bus.send_data = full
        frames = [Frame(0x201, b'\x90\x00\x00'), Frame(0x202, b'\x90\x00\x00'),
                  Frame(0x203, b'\x90\x00\x00')]
        link.send(frames)
        h = link.health
        assert h.tx_full == 1 and h.frames_given_up == 2
        assert link.connected and link.stats().send_failures == 0
        assert 'No buffer space' in link.stats().last_error
        (queue,) = [f for f in h.findings(time.monotonic(), 10.0) if f.key == 'can_tx_queue']
        assert queue.level == 1 and '2 frames given up' in queue.message
        assert [f.level for f in h.findings(time.monotonic() + 11.0, 10.0)
                if f.key == 'can_tx_queue'] == [2]   # still full past the limit: ERROR
        bus.send_data = real_send
        time.sleep(0.1)   # the back-off (10 ms after the first failure) is over
        link.send(frames)
        assert h.tx_full_since != h.tx_full_since   # room again (nan)
    finally:
        bus.send_data = real_send
        link.close()
