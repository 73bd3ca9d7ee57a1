"""The state machine and its table (pure)."""

import doctest

import pytest
from wmds_safety.core import state_machine as sm

GREEN = sm.Readiness(problems=(), standstill=True)
MOVING = sm.Readiness(problems=(), standstill=False, motion='speed 0.4 m/s')
RED = sm.Readiness(problems=('heartbeat lost: mca: missing',), standstill=True)
TRIP = sm.Trip(sm.TripCause.HEARTBEAT_LOST, 'no heartbeat for 0.08 s', 'mca', 1.0)


def test_doctests() -> None:
    result = doctest.testmod(sm)
    assert result.failed == 0 and result.attempted > 0


def test_the_table_is_sound() -> None:
    assert sm.check_table(sm.TRANSITIONS, sm.INITIAL_STATE) == []


def test_one_initial_state_and_every_state_reachable() -> None:
    assert sm.SafetyMachine().state is sm.INITIAL_STATE is sm.SafetyState.DISARMED
    targets = {row.target for row in sm.TRANSITIONS} | {sm.INITIAL_STATE}
    assert targets == set(sm.SafetyState)


def test_tripped_is_left_only_by_reset_at_standstill_with_every_check_green() -> None:
    leaving = [row for row in sm.TRANSITIONS
               if row.source is sm.SafetyState.TRIPPED and row.target is not row.source]
    assert len(leaving) == 1
    assert leaving[0].event is sm.SafetyEvent.RESET
    assert leaving[0].guard is sm.Guard.STANDSTILL_AND_CHECKS_GREEN
    assert leaving[0].target is sm.SafetyState.DISARMED


def test_armed_is_entered_only_by_arm_with_every_check_green() -> None:
    entering = [row for row in sm.TRANSITIONS
                if row.target is sm.SafetyState.ARMED and row.source is not row.target]
    assert [(r.source, r.event, r.guard) for r in entering] == [
        (sm.SafetyState.DISARMED, sm.SafetyEvent.ARM, sm.Guard.CHECKS_GREEN)]


@pytest.mark.parametrize('table, rule', [
    (sm.TRANSITIONS + (sm.Transition(sm.SafetyState.TRIPPED, sm.SafetyEvent.ARM,
                                     sm.SafetyState.ARMED),), 'only reset may leave'),
    (tuple(r for r in sm.TRANSITIONS if r.event is not sm.SafetyEvent.ARM), 'unreachable'),
    (sm.TRANSITIONS + (sm.TRANSITIONS[0],), 'appears twice'),
    (tuple(sm.Transition(r.source, r.event, r.target) if r.event is sm.SafetyEvent.RESET
           else r for r in sm.TRANSITIONS), 'without the standstill'),
])
def test_broken_tables_are_refused(table: tuple, rule: str) -> None:
    assert any(rule in p for p in sm.check_table(table, sm.INITIAL_STATE))
    with pytest.raises(sm.TableError, match=rule):
        sm.SafetyMachine(transitions=table)


def test_arm_trip_reset_cycle() -> None:
    m = sm.SafetyMachine()
    [rec] = m.send(sm.SafetyEvent.ARM, GREEN, t=0.0)
    assert rec.changed and m.state is sm.SafetyState.ARMED
    m.send(sm.SafetyEvent.FAULT, trip=TRIP, t=1.0)
    assert m.state is sm.SafetyState.TRIPPED and m.trip == TRIP
    m.send(sm.SafetyEvent.RESET, GREEN, t=2.0)
    assert m.state is sm.SafetyState.DISARMED and m.trip is None


def test_arm_refused_while_a_check_fails_names_event_state_and_reason() -> None:
    m = sm.SafetyMachine()
    with pytest.raises(sm.EventRefusedError) as info:
        m.send(sm.SafetyEvent.ARM, RED)
    assert info.value.event is sm.SafetyEvent.ARM
    assert info.value.state is sm.SafetyState.DISARMED
    assert 'arm' in str(info.value) and 'DISARMED' in str(info.value)
    assert 'heartbeat lost: mca: missing' in str(info.value)
    assert m.state is sm.SafetyState.DISARMED


def test_arm_without_readiness_information_is_refused() -> None:
    with pytest.raises(sm.EventRefusedError, match='no readiness information'):
        sm.SafetyMachine().send(sm.SafetyEvent.ARM)


def test_reset_refused_while_moving_or_red() -> None:
    m = sm.SafetyMachine()
    m.send(sm.SafetyEvent.TRIP, trip=TRIP)
    with pytest.raises(sm.EventRefusedError, match='not at standstill: speed 0.4 m/s'):
        m.send(sm.SafetyEvent.RESET, MOVING)
    with pytest.raises(sm.EventRefusedError, match='heartbeat lost'):
        m.send(sm.SafetyEvent.RESET, RED)
    assert m.state is sm.SafetyState.TRIPPED and m.trip == TRIP


@pytest.mark.parametrize('state_events, event, hint', [
    ([(sm.SafetyEvent.ARM, GREEN)], sm.SafetyEvent.ARM, 'already armed'),
    ([(sm.SafetyEvent.TRIP, None)], sm.SafetyEvent.ARM, 'reset first'),
    ([], sm.SafetyEvent.RESET, 'not tripped'),
    ([(sm.SafetyEvent.ARM, GREEN)], sm.SafetyEvent.RESET, 'trip first'),
])
def test_events_not_in_the_table_are_refused(state_events: list, event: sm.SafetyEvent,
                                             hint: str) -> None:
    m = sm.SafetyMachine()
    for ev, readiness in state_events:
        m.send(ev, readiness, trip=TRIP if ev is sm.SafetyEvent.TRIP else None)
    before = m.state
    with pytest.raises(sm.EventRefusedError, match=hint) as info:
        m.send(event, GREEN)
    assert f'event {event.value} refused in state {before.value}' in str(info.value)
    assert m.state is before


def test_trip_and_fault_need_a_cause() -> None:
    with pytest.raises(ValueError, match='needs a Trip'):
        sm.SafetyMachine().send(sm.SafetyEvent.TRIP)


def test_the_first_cause_stays_latched() -> None:
    m = sm.SafetyMachine()
    m.send(sm.SafetyEvent.ARM, GREEN)
    m.send(sm.SafetyEvent.FAULT, trip=TRIP)
    later = sm.Trip(sm.TripCause.GEOFENCE, 'predicted stop outside', '/wmds/odom')
    m.send(sm.SafetyEvent.FAULT, trip=later)
    m.send(sm.SafetyEvent.TRIP, trip=sm.Trip(sm.TripCause.MANUAL, 'requested'))
    assert m.trip == TRIP
    assert [t.cause for t in m.later_trips] == [sm.TripCause.GEOFENCE, sm.TripCause.MANUAL]


def test_fault_while_disarmed_changes_nothing() -> None:
    m = sm.SafetyMachine()
    [rec] = m.send(sm.SafetyEvent.FAULT, trip=TRIP)
    assert not rec.changed and m.state is sm.SafetyState.DISARMED and m.trip is None


def test_manual_trip_while_disarmed_latches() -> None:
    m = sm.SafetyMachine()
    m.send(sm.SafetyEvent.TRIP, trip=sm.Trip(sm.TripCause.MANUAL, 'requested'))
    assert m.state is sm.SafetyState.TRIPPED


def test_events_sent_by_a_listener_run_after_the_current_one() -> None:
    m = sm.SafetyMachine()
    order: list[tuple[str, str]] = []

    def listener(rec: sm.TransitionRecord) -> None:
        order.append((rec.event.value, rec.target.value))
        if rec.target is sm.SafetyState.ARMED:
            queued = m.send(sm.SafetyEvent.FAULT, trip=TRIP)
            assert queued == []  # queued, not handled inside the arm
            assert m.state is sm.SafetyState.ARMED

    m.add_listener(listener)
    records = m.send(sm.SafetyEvent.ARM, GREEN)
    assert [r.event for r in records] == [sm.SafetyEvent.ARM, sm.SafetyEvent.FAULT]
    assert order == [('arm', 'ARMED'), ('fault', 'TRIPPED')]


def test_the_queue_is_dropped_when_an_event_raises() -> None:
    m = sm.SafetyMachine()

    def listener(rec: sm.TransitionRecord) -> None:
        if rec.event is sm.SafetyEvent.TRIP:
            m.send(sm.SafetyEvent.ARM, GREEN)  # refused in TRIPPED
            m.send(sm.SafetyEvent.RESET, GREEN)  # dropped with the queue

    m.add_listener(listener)
    with pytest.raises(sm.EventRefusedError, match='arm'):
        m.send(sm.SafetyEvent.TRIP, trip=TRIP)
    assert m.state is sm.SafetyState.TRIPPED
    m.send(sm.SafetyEvent.RESET, GREEN)  # the machine still works
    assert m.state is sm.SafetyState.DISARMED


def test_every_cause_has_a_label_and_a_distinct_key() -> None:
    assert len({c.value for c in sm.TripCause}) == len(sm.TripCause)
    for cause in sm.TripCause:
        assert cause.label
    assert TRIP.describe() == 'heartbeat lost: mca: no heartbeat for 0.08 s'
