"""SysTick in closed form, and the event queue's fixed order for simultaneous events."""

from __future__ import annotations

from cosim.iss.scheduler import CycleScheduler
from cosim.iss.system.exception_state import Exc, ExceptionState
from cosim.iss.system.systick import CSR_CLKSOURCE, CSR_ENABLE, CSR_TICKINT, SysTick


def _systick() -> tuple[SysTick, CycleScheduler, ExceptionState]:
    scheduler = CycleScheduler()
    state = ExceptionState(32, 3)
    return SysTick(scheduler, state, divider=8), scheduler, state


def test_period_is_reload_plus_one_cycles() -> None:
    systick, scheduler, state = _systick()
    bank = systick.bank(50_000_000)
    bank.write(0x4, 4, 999, 0)  # RVR
    bank.write(0x8, 4, 0, 0)  # CVR
    bank.write(0x0, 4, CSR_ENABLE | CSR_TICKINT | CSR_CLKSOURCE, 100)
    assert bank.read(0x8, 4, 600) == 500  # reloaded to 999 at 101, then one count a cycle
    wraps = []
    while len(wraps) < 3:
        cycle = scheduler.next_cycle()
        assert cycle is not None
        scheduler.fire_due(cycle)
        wraps.append(cycle)
    assert wraps == [100 + 1000, 100 + 2000, 100 + 3000]
    assert Exc.SYSTICK in state.pending
    assert bank.read(0x8, 4, 3100) == 0
    assert bank.read(0x8, 4, 3101) == 999
    assert bank.read(0x8, 4, 3600) == 500
    assert bank.read(0x0, 4, 3600) & (1 << 16)  # COUNTFLAG, cleared by that read
    assert not bank.read(0x0, 4, 3600) & (1 << 16)


def test_reference_clock_divides() -> None:
    systick, scheduler, _ = _systick()
    bank = systick.bank(50_000_000)
    bank.write(0x4, 4, 9, 0)
    bank.write(0x0, 4, CSR_ENABLE, 0)
    assert scheduler.next_cycle() == 10 * 8


def test_simultaneous_events_fire_by_priority_then_schedule_order() -> None:
    scheduler = CycleScheduler()
    fired: list[str] = []
    scheduler.schedule(10, lambda _c: fired.append("b"), priority=1)
    scheduler.schedule(10, lambda _c: fired.append("a1"))
    scheduler.schedule(10, lambda _c: fired.append("a2"))
    cancelled = scheduler.schedule(5, lambda _c: fired.append("x"))
    cancelled.cancel()
    assert scheduler.next_cycle() == 10
    scheduler.fire_due(10)
    assert fired == ["a1", "a2", "b"]


def test_a_rescheduled_event_takes_its_place_as_a_new_one_would() -> None:
    # A periodic source reschedules its own fired handle (the timer's overflow): it draws
    # a new sequence, so it fires after what was scheduled earlier for the same cycle.
    scheduler = CycleScheduler()
    fired: list[tuple[str, int]] = []

    def periodic(cycle: int) -> None:
        fired.append(("tick", cycle))
        if cycle < 30:
            scheduler.reschedule(handle, cycle + 10)

    handle = scheduler.schedule(10, periodic)
    scheduler.schedule(20, lambda c: fired.append(("early", c)))
    scheduler.schedule(20, lambda c: fired.append(("late", c)), priority=1)
    scheduler.schedule(30, lambda c: fired.append(("before", c)))
    while (cycle := scheduler.next_cycle()) is not None:
        scheduler.fire_due(cycle)
        if cycle == 20:
            scheduler.schedule(30, lambda c: fired.append(("after", c)))
    assert fired == [("tick", 10), ("early", 20), ("tick", 20), ("late", 20),
                     ("before", 30), ("tick", 30), ("after", 30)]
    assert scheduler.live_events() == 0
    handle.cancel()  # the handle still cancels whichever turn it stands for


def test_a_quiet_event_fires_in_its_place_but_wakes_no_core() -> None:
    scheduler = CycleScheduler()
    fired: list[tuple[str, int]] = []
    scheduler.schedule_quiet(10, lambda cycle: fired.append(("sample", cycle)))
    scheduler.schedule(25, lambda cycle: fired.append(("wake", cycle)))
    scheduler.schedule_quiet(25, lambda cycle: fired.append(("late sample", cycle)))
    assert scheduler.next_cycle() == 10               # a running core stops for it
    assert scheduler.next_cycle(waking=True) == 25    # a sleeping one sleeps past it
    assert scheduler.fire_due(25) == 3
    assert fired == [("sample", 10), ("wake", 25), ("late sample", 25)]
    scheduler.schedule_quiet(40, lambda cycle: fired.append(("alone", cycle)))
    # With nothing else left, a sleeping core sleeps to it, as to any event.
    assert scheduler.next_cycle(waking=True) == 40
    event = scheduler.schedule(30, lambda cycle: fired.append(("cancelled", cycle)))
    event.cancel()
    assert scheduler.next_cycle(waking=True) == 40
