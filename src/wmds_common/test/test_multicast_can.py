"""The wmds_multicast interface on real sockets: buses in this process and in others.

Each test has multicast groups of its own (239.74.0.0/16 is routed to the loopback,
``make net``), so tests may run in parallel with each other and with graphs.
"""

from __future__ import annotations

import logging
import random
import select
import socket
import subprocess
import sys
import threading
import time

import can
import pytest

from wmds_common import multicast_can as mc
from wmds_common.canbus import open_bus
from wmds_common.testing import unique_can_channel


def new_group() -> str:
    """A group of this test's own (random in 239.74.0.0/16, as the other bus tests)."""
    return unique_can_channel()


def exact(*ids: int, extended: bool = False) -> list[dict[str, object]]:
    mask = 0x1FFFFFFF if extended else 0x7FF
    return [{'can_id': i, 'can_mask': mask, 'extended': extended} for i in ids]


def drain(bus: can.BusABC, settle: float = 0.3) -> list[can.Message]:
    """Every frame that arrives until ``settle`` [s] passes without one."""
    out = []
    while (msg := bus.recv(settle)) is not None:
        out.append(msg)
    return out


@pytest.fixture
def buses():
    """Open buses with ``open(...)``; all are shut down at the end."""
    opened: list[can.BusABC] = []

    def open_(channel: str, **kwargs: object) -> can.BusABC:
        bus = can.Bus(interface='wmds_multicast', channel=channel, **kwargs)
        opened.append(bus)
        return bus

    yield open_
    for bus in opened:
        bus.shutdown()


def frame(can_id: int, data: bytes = b'', **kwargs: object) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data,
                       is_extended_id=bool(kwargs.pop('is_extended_id', False)), **kwargs)


# -- blocks ------------------------------------------------------------------------------

def test_blocks_follow_the_ids_and_the_filters_choose_them() -> None:
    assert mc.block_of(0x000, False) == 0 and mc.block_of(0x7FF, False) == 127
    assert mc.block_of(0x181, False) == mc.block_of(0x18F, False) == 0x18
    assert mc.block_of(0x12345678, True) == 128 + 0x7
    assert mc.blocks_for_filters(None) == list(range(144))
    assert mc.blocks_for_filters(exact(0x201, 0x211, 0xF0)) == [0x0F, 0x20, 0x21]
    # A mask that leaves bit 4 open spans two blocks; no 'extended' key: both kinds.
    assert mc.blocks_for_filters([{'can_id': 0x200, 'can_mask': 0x7EF, 'extended': False}]) \
        == [0x20, 0x21]
    both = mc.blocks_for_filters([{'can_id': 0x201, 'can_mask': 0x7FF}])
    assert both == [0x20, 128 + 0x0]   # and extended ids whose low 11 bits are 0x201
    assert mc.blocks_for_filters(exact(0x12345678, extended=True)) == [128 + 7]
    # A standard filter on an id above 0x7FF with the bit in the mask matches nothing.
    assert mc.blocks_for_filters([{'can_id': 0x800, 'can_mask': 0xFFF, 'extended': False}]) == []


def test_the_software_filter_is_python_cans_rule(buses) -> None:
    """Random filters: wmds_multicast accepts exactly what BusABC._matches_filters does."""
    rng = random.Random(7)
    group = new_group()
    for _ in range(20):
        filters = []
        for _ in range(rng.randint(1, 3)):
            f = {'can_id': rng.getrandbits(29), 'can_mask': rng.choice(
                [0x7FF, 0x1FFFFFFF, 0x700, 0x7F0, rng.getrandbits(29), 0])}
            if rng.random() < 0.7:
                f['extended'] = rng.random() < 0.5
            filters.append(f)
        bus = buses(group, can_filters=filters)
        blocks = set(bus.blocks)
        for _ in range(400):
            ext = rng.random() < 0.5
            can_id = rng.getrandbits(29 if ext else 11)
            msg = frame(can_id, is_extended_id=ext)
            want = bus._matches_filters(msg)
            got = (any((can_id ^ c) & m == 0 for c, m in bus._ext) if ext
                   else can_id in bus._std_ids)
            assert got == want, (filters, hex(can_id), ext)
            if want:
                assert mc.block_of(can_id, ext) in blocks
        bus.shutdown()


# -- delivery ----------------------------------------------------------------------------

def test_a_filtered_bus_gets_exactly_its_ids(buses) -> None:
    group = new_group()
    sender = buses(group)
    plant = buses(group, can_filters=exact(0x201, 0x202, 0x211, 0xF0))
    bridge = buses(group, can_filters=exact(0x181, 0x191))
    relay = buses(group, can_filters=exact(0xF1))
    assert plant.blocks == [0x0F, 0x20, 0x21] and bridge.blocks == [0x18, 0x19]
    ids = [0x201, 0x202, 0x203, 0x211, 0x212, 0xF0, 0xF1, 0x181, 0x182, 0x191, 0x100, 0x7FF]
    for rep in range(5):
        for i in ids:
            sender.send(frame(i, bytes([rep])))
    sender.send(frame(0x201, is_extended_id=True))   # same number, extended: not asked for
    got = {name: [m.arbitration_id for m in drain(bus)]
           for name, bus in (('plant', plant), ('bridge', bridge), ('relay', relay))}
    assert sorted(got['plant']) == sorted([0x201, 0x202, 0x211, 0xF0] * 5)
    assert sorted(got['bridge']) == sorted([0x181, 0x191] * 5)
    assert got['relay'] == [0xF1] * 5
    # The rest of a block was read and dropped by the filter, counted.
    assert plant.stats['filtered'] == 5 * 3 and plant.stats['delivered'] == 20
    assert plant.stats['malformed'] == 0


def test_order_per_id_under_a_burst(buses) -> None:
    """12000 frames of four ids (two share a block) in bursts of 800: none lost, in order."""
    group = new_group()
    sender = buses(group)
    receiver = open_bus({'can_interface': 'wmds_multicast', 'can_channel': group,
                         'can_bitrate': 500000}, can_filters=exact(0x181, 0x182, 0x201, 0xF1))
    n, burst = 3000, 200
    ids = (0x181, 0x182, 0x201, 0xF1)
    got: dict[int, list[int]] = {i: [] for i in ids}
    try:
        for k0 in range(0, n, burst):
            for k in range(k0, k0 + burst):
                for i in ids:
                    sender.send(frame(i, k.to_bytes(2, 'little')))
            # The socket buffers (1 MiB each, open_bus) hold a burst; read it off.
            for msg in drain(receiver, 0.2):
                got[msg.arbitration_id].append(int.from_bytes(msg.data, 'little'))
    finally:
        receiver.shutdown()
    for i in ids:
        assert got[i] == list(range(n)), f'0x{i:X}: {len(got[i])} of {n}, or out of order'


def test_a_bus_never_receives_its_own_frames(buses) -> None:
    group = new_group()
    a = buses(group)
    b = buses(group)
    for i in range(50):
        a.send(frame(0x181, bytes([i])))
    b.send(frame(0x182, b'\x01'))
    got_a = drain(a)
    got_b = drain(b)
    assert [m.arbitration_id for m in got_a] == [0x182]
    assert [m.data[0] for m in got_b] == list(range(50))
    assert a.stats['own'] == 50 and a.stats['delivered'] == 1


def test_two_channels_do_not_see_each_other(buses) -> None:
    g1, g2 = new_group(), new_group()
    a1, b1 = buses(g1), buses(g1, can_filters=exact(0x181))
    a2, b2 = buses(g2), buses(g2, can_filters=exact(0x181))
    for _ in range(20):
        a1.send(frame(0x181, b'\x01'))
        a2.send(frame(0x181, b'\x02'))
    assert [bytes(m.data) for m in drain(b1)] == [b'\x01'] * 20
    assert [bytes(m.data) for m in drain(b2)] == [b'\x02'] * 20
    assert drain(a1, 0.1) == [] and drain(a2, 0.1) == []


def test_flags_dlc_and_data_round_trip(buses) -> None:
    group = new_group()
    tx = buses(group)
    rx = buses(group)
    sent = [
        frame(0x123, b''),
        frame(0x7FF, bytes(range(8))),
        frame(0x000, b'\xAA'),
        frame(0x1ABCDEF0, b'\x01\x02\x03', is_extended_id=True),
        frame(0x1FFFFFFF, bytes(8), is_extended_id=True),
        can.Message(arbitration_id=0x321, is_remote_frame=True, dlc=4, is_extended_id=False),
        can.Message(arbitration_id=0x1234567, is_remote_frame=True, dlc=0, is_extended_id=True),
        can.Message(arbitration_id=0x004, is_error_frame=True, data=bytes(8),
                    is_extended_id=False),
    ]
    for msg in sent:
        tx.send(msg)
    before = time.time()
    got = drain(rx)
    assert len(got) == len(sent)
    by_key = {(m.arbitration_id, m.is_extended_id): m for m in got}
    for msg in sent:
        r = by_key[(msg.arbitration_id, msg.is_extended_id)]
        assert (r.is_remote_frame, r.is_error_frame, r.dlc) == \
            (msg.is_remote_frame, msg.is_error_frame, msg.dlc)
        assert bytes(r.data) == (b'' if msg.is_remote_frame else bytes(msg.data))
        assert not r.is_fd and r.channel == group
        # The kernel's receive time, wall clock: after the send began, before draining.
        assert msg.timestamp <= r.timestamp <= before + 1.0
        assert r.timestamp > before - 5.0


def test_error_frames_reach_every_bus_whatever_its_filters(buses) -> None:
    # As socketcan: the kernel hands a controller's error frames to every socket, its id
    # filters do not apply; here they travel on a port of their own (ERROR_BLOCK).
    group = new_group()
    sender = buses(group)
    filtered = buses(group, can_filters=exact(0x181))
    unfiltered = buses(group)
    deaf = buses(group, can_filters=exact(0x181), receive_error_frames=False)
    assert filtered.blocks == [0x18] and len(filtered.receive_sockets) == 2
    assert len(deaf.receive_sockets) == 1
    bus_off = can.Message(arbitration_id=0x040, is_error_frame=True, data=bytes(8),
                          is_extended_id=False)
    sender.send(bus_off)
    sender.send(frame(0x040, b'\x01'))   # a data frame of the same id: its own block
    sender.send(frame(0x181, b'\x02'))
    got = {name: [(m.arbitration_id, m.is_error_frame) for m in drain(bus)]
           for name, bus in (('filtered', filtered), ('unfiltered', unfiltered),
                             ('deaf', deaf))}
    assert sorted(got['filtered']) == [(0x040, True), (0x181, False)]
    assert sorted(got['unfiltered']) == [(0x040, False), (0x040, True), (0x181, False)]
    assert got['deaf'] == [(0x181, False)]


def test_a_data_frame_on_the_error_port_is_malformed(buses) -> None:
    group = new_group()
    rx = buses(group, can_filters=exact(0x181))
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        raw.sendto(mc.FRAME.pack(mc.VERSION, 0, 1, 0, 0x181, bytes(8)),
                   (group, mc.DEFAULT_PORT + mc.ERROR_BLOCK))
    finally:
        raw.close()
    assert drain(rx) == []
    assert rx.stats['malformed'] == 1


def test_frames_classic_can_cannot_carry_are_refused(buses) -> None:
    tx = buses(new_group())
    with pytest.raises(ValueError, match='out of range'):
        tx.send(frame(0x800))
    with pytest.raises(ValueError, match='out of range'):
        tx.send(frame(0x20000000, is_extended_id=True))
    with pytest.raises(can.CanOperationError, match='FD'):
        tx.send(can.Message(arbitration_id=1, is_fd=True, data=bytes(12), is_extended_id=False))


def test_malformed_datagrams_are_counted_logged_and_skipped(buses, caplog) -> None:
    group = new_group()
    rx = buses(group, can_filters=exact(0x181))
    tx = buses(group)
    port = mc.DEFAULT_PORT + 0x18
    good = mc.FRAME.pack(1, 0, 1, 0, 0x181, b'\x07')
    bad = [
        b'',                                          # empty
        good[:15],                                    # short
        good + b'\x00',                               # long
        mc.FRAME.pack(2, 0, 1, 0, 0x181, b'\x07'),    # version
        mc.FRAME.pack(1, 0, 9, 0, 0x181, b'\x07'),    # dlc 9
        mc.FRAME.pack(1, 8, 1, 0, 0x181, b'\x07'),    # unknown flag
        mc.FRAME.pack(1, 0, 1, 1, 0x181, b'\x07'),    # reserved byte
        mc.FRAME.pack(1, 0, 1, 0, 0x801, b'\x07'),    # standard id out of range
        mc.FRAME.pack(1, 0, 1, 0, 0x201, b'\x07'),    # id of another block
        b'\x85\xa9msgpack..',                         # udp_multicast's format
    ]
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        with caplog.at_level(logging.WARNING, logger='wmds_common.multicast_can'):
            for datagram in bad:
                raw.sendto(datagram, (group, port))
            tx.send(frame(0x181, b'\x08'))
            got = drain(rx)
    finally:
        raw.close()
    assert [bytes(m.data) for m in got] == [b'\x08']
    assert rx.stats['malformed'] == len(bad)
    warnings = [r for r in caplog.records if 'malformed' in r.getMessage()]
    assert len(warnings) == 1   # throttled: once per 10 s


def test_shutdown_twice_and_use_after(buses) -> None:
    bus = buses(new_group(), can_filters=exact(0x181))
    bus.shutdown()
    bus.shutdown()
    with pytest.raises(can.CanOperationError, match='shut down'):
        bus.recv(0)
    with pytest.raises(can.CanOperationError, match='shut down'):
        bus.send(frame(0x181))


def test_recv_timeout_zero_reaches_a_match_behind_others(buses) -> None:
    """already_filtered: recv(0) skips the block's other ids, not None at the first."""
    group = new_group()
    tx = buses(group)
    rx = buses(group, can_filters=exact(0xF1))
    for _ in range(30):
        tx.send(frame(0xF0, b'\x00'))
    tx.send(frame(0xF1, b'\x01'))
    deadline = time.monotonic() + 5.0
    while not select.select([rx.fileno()], [], [], 0.5)[0] and time.monotonic() < deadline:
        pass
    time.sleep(0.05)   # all 31 queued
    msg = rx.recv(0)
    assert msg is not None and msg.arbitration_id == 0xF1
    assert rx.stats['filtered'] == 30


def test_a_notifier_works_on_it(buses) -> None:
    group = new_group()
    tx = buses(group)
    rx = buses(group, can_filters=exact(0x181))
    reader = can.BufferedReader()
    notifier = can.Notifier(rx, [reader], timeout=0.1)
    try:
        for i in range(100):
            tx.send(frame(0x181, bytes([i])))
            tx.send(frame(0x182, bytes([i])))
        got = []
        deadline = time.monotonic() + 10.0
        while len(got) < 100 and time.monotonic() < deadline:
            msg = reader.get_message(0.5)
            if msg is not None:
                got.append(msg)
    finally:
        notifier.stop()
    assert [m.data[0] for m in got] == list(range(100))
    assert {m.arbitration_id for m in got} == {0x181}


def test_the_interface_gives_each_block_socket_the_large_buffer() -> None:
    # Through open_bus, which uses python-can's public can.Bus only: the buffer is
    # the interface's own option (receive_buffer), not set from outside.
    bus = open_bus({'can_interface': 'wmds_multicast', 'can_channel': new_group(),
                    'can_bitrate': 500000}, can_filters=exact(0x181, 0x201))
    try:
        sizes = [s.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) for s in bus.receive_sockets]
        assert len(sizes) == 3   # blocks 0x18 and 0x20, and the error frames
        default = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            base = default.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        finally:
            default.close()
        with open('/proc/sys/net/core/rmem_max') as f:
            rmem_max = int(f.read())
        if rmem_max > base // 2:
            assert all(s > base for s in sizes), (sizes, base)
    finally:
        bus.shutdown()


def test_bad_channels_are_refused() -> None:
    with pytest.raises(ValueError, match='not an IPv4 multicast group'):
        can.Bus(interface='wmds_multicast', channel='vcan0')
    with pytest.raises(ValueError, match='not an IPv4 multicast group'):
        can.Bus(interface='wmds_multicast', channel='10.0.0.1')
    with pytest.raises(can.CanInterfaceNotImplementedError):
        can.Bus(interface='wmds_multicast', channel='239.74.1.1', receive_own_messages=True)
    with pytest.raises(ValueError, match='receive_buffer -1 bytes'):
        can.Bus(interface='wmds_multicast', channel='239.74.1.1', receive_buffer=-1)


def test_open_bus_uses_only_public_python_can_api() -> None:
    """canbus.py touches no private attribute of a bus (``bus._multicast._socket`` was)."""
    import ast
    import inspect

    import wmds_common.canbus as canbus
    tree = ast.parse(inspect.getsource(canbus))
    private = [f'{ast.unparse(node)} (line {node.lineno})' for node in ast.walk(tree)
               if isinstance(node, ast.Attribute) and node.attr.startswith('_')
               and not node.attr.startswith('__')
               and not (isinstance(node.value, ast.Name) and node.value.id in ('self', 'cls'))]
    private += [f'getattr(..., {node.args[1].value!r}) (line {node.lineno})'
                for node in ast.walk(tree)
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == 'getattr' and len(node.args) > 1
                and isinstance(node.args[1], ast.Constant)
                and str(node.args[1].value).startswith('_')]
    assert not private, private


_CHILD = r"""
import sys, can
group, n = sys.argv[1], int(sys.argv[2])
bus = can.Bus(interface='wmds_multicast', channel=group,
              can_filters=[{'can_id': 0x201, 'can_mask': 0x7FF, 'extended': False}])
print('ready', flush=True)
count = 0
while count < n:
    msg = bus.recv(10.0)
    if msg is None:
        break
    assert msg.arbitration_id == 0x201, hex(msg.arbitration_id)
    bus.send(can.Message(arbitration_id=0x181, data=msg.data, is_extended_id=False))
    count += 1
bus.shutdown()
print('done', count, flush=True)
"""


def test_buses_in_two_processes_answer_each_other(buses) -> None:
    """A child echoes 0x201 as 0x181: each process gets only what it asked for."""
    group = new_group()
    host = buses(group, can_filters=exact(0x181))
    child = subprocess.Popen([sys.executable, '-c', _CHILD, group, '200'],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == 'ready'
        got = []
        for i in range(200):
            host.send(frame(0x201, i.to_bytes(2, 'little')))
            host.send(frame(0x202, b'\xFF'))   # the child's filter drops it
            msg = host.recv(10.0)
            assert msg is not None, f'no echo of frame {i}'
            got.append(int.from_bytes(msg.data, 'little'))
        assert got == list(range(200))
        out, _ = child.communicate(timeout=30)
        assert out.strip() == 'done 200'
        assert child.returncode == 0
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def test_a_thread_blocked_in_recv_ends_at_shutdown(buses) -> None:
    bus = buses(new_group(), can_filters=exact(0x181))
    errors: list[BaseException] = []

    def read() -> None:
        try:
            while bus.recv(0.05) is None:
                pass
        except can.CanOperationError as exc:
            errors.append(exc)

    t = threading.Thread(target=read)
    t.start()
    time.sleep(0.2)
    bus.shutdown()
    t.join(5.0)
    assert not t.is_alive()
    assert errors and 'shut down' in str(errors[0])
