"""Clamp relay module emulation: keep-alive rules, open command, status, emergency stop."""

import pytest
from sim_helpers import keepalive
from wmds_sim.core.relay import RelayModuleEmulator
from wmds_sim.core.types import CanFrame


def module() -> RelayModuleEmulator:
    return RelayModuleEmulator(0x0F0, 0x0F1, timeout=0.05, rearm_frames=10)


def feed(m: RelayModuleEmulator, counters: list[int], t0: float = 0.0,
         period: float = 0.02) -> float:
    """Send keep-alives every ``period``; return the time of the last one."""
    t = t0
    for k, c in enumerate(counters):
        t = t0 + k * period
        m.update(t)
        m.receive(keepalive(c), t)
    return t


def test_starts_open_and_closes_after_exactly_ten_valid_frames() -> None:
    m = module()
    assert not m.update(0.0)
    t = feed(m, list(range(1, 10)))
    assert not m.update(t)                     # nine are not enough
    m.receive(keepalive(10), t + 0.02)
    assert m.update(t + 0.02)


def test_counter_wraps_from_255_to_0() -> None:
    m = module()
    feed(m, [250, 251, 252, 253, 254, 255, 0, 1, 2, 3])
    assert m.closed


def test_missing_keepalive_opens_after_the_timeout() -> None:
    m = module()
    t = feed(m, list(range(10)))
    assert m.update(t + 0.050)                 # exactly 50 ms: still closed
    assert not m.update(t + 0.051)
    assert m.open_reason.startswith('no valid keep-alive for 51.0 ms')
    assert m.opened_at == pytest.approx(t + 0.051)


@pytest.mark.parametrize('bad', [
    CanFrame(0x0F0, bytes([11, 11 ^ 0xA5 ^ 0x01])),   # wrong check byte
    CanFrame(0x0F0, bytes([12, 12 ^ 0xA5])),          # counter skips one
    CanFrame(0x0F0, bytes([10, 10 ^ 0xA5])),          # counter repeats
    CanFrame(0x0F0, b'\x00'),                          # open command
    CanFrame(0x0F0, b'\x01'),                          # DLC 1 that is not the open command
    CanFrame(0x0F0, bytes([11, 11 ^ 0xA5, 0])),       # wrong DLC
], ids=['check_byte', 'counter_skip', 'counter_repeat', 'open_command', 'bad_dlc1', 'dlc3'])
def test_opens_at_once_and_rearms_only_after_ten_valid_frames(bad: CanFrame) -> None:
    m = module()
    t = feed(m, list(range(1, 11)))
    assert m.closed
    m.receive(bad, t + 0.01)
    assert not m.update(t + 0.01)
    # the sequence goes on from the bad frame's counter when it had a right check byte
    start = bad.data[0] + 1 if len(bad.data) == 2 and bad.data[1] == bad.data[0] ^ 0xA5 else 40
    t2 = feed(m, [(start + k) % 256 for k in range(9)], t0=t + 0.03)
    assert not m.update(t2)
    m.receive(keepalive((start + 9) % 256), t2 + 0.02)
    assert m.update(t2 + 0.02)


def test_gaps_during_rearm_restart_the_count() -> None:
    m = module()
    t = feed(m, list(range(1, 6)))
    t = feed(m, list(range(6, 11)), t0=t + 0.08)  # 80 ms gap: the first five are lost
    assert not m.closed
    feed(m, list(range(11, 16)), t0=t + 0.02)
    assert m.closed


def test_emergency_stop_opens_and_blocks_rearming_while_pressed() -> None:
    m = module()
    t = feed(m, list(range(1, 11)))
    m.press_estop(True, t + 0.005)
    assert not m.closed and m.status_data() == b'\x00\x01'
    t = feed(m, list(range(11, 31)), t0=t + 0.02)
    assert not m.closed
    m.press_estop(False, t + 0.001)
    feed(m, list(range(31, 41)), t0=t + 0.02)
    assert m.closed and m.status_data() == b'\x01\x00'


def test_status_frame_every_20_ms() -> None:
    m = module()
    frames = [(k, f) for k in range(0, 101) for f in m.poll(k * 1e-3)]
    assert [k for k, _ in frames] == [0, 20, 40, 60, 80, 100]
    assert all(f.arbitration_id == 0x0F1 and f.data == b'\x00\x00' for _, f in frames)


def test_rtr_and_other_ids_are_ignored() -> None:
    m = module()
    feed(m, list(range(1, 11)))
    m.receive(CanFrame(0x0F0, b'', is_remote=True), 0.19)
    m.receive(CanFrame(0x0F2, b'\x00'), 0.19)
    assert m.closed


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match='relay_timeout_ms'):
        RelayModuleEmulator(timeout=0.0)
    with pytest.raises(ValueError, match='relay_rearm_frames'):
        RelayModuleEmulator(rearm_frames=0)
