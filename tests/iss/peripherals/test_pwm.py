"""The PWM timer at the register level, without a CPU: periods, duties, edges at exact
cycles in both alignments, the update interrupt, CCR preload, averaged values, flags."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.iss.board import BoardError, load_board
from cosim.iss.peripherals import pwm as bits
from cosim.iss.peripherals.device import IrqLine
from cosim.iss.peripherals.factory import build_peripherals, port_names
from cosim.iss.peripherals.pwm import Pwm
from cosim.iss.scheduler import CycleScheduler

BASE = 0x40004000
CR, PSC, ARR, CNT, SR, DIER, CCER = (BASE + o for o in (0x00, 0x04, 0x08, 0x0C, 0x10, 0x14,
                                                         0x18))
CCR1, CCR2 = BASE + 0x20, BASE + 0x24
SUPPLY_V = 3.3


class Sink:
    """A ValueSink that records what it is driven."""

    def __init__(self) -> None:
        self.driven: list[tuple[int, float]] = []

    def drive_value(self, now_cycles: int, value: float) -> None:
        self.driven.append((now_cycles, value))


def _pwm(drive: str | list[str] = "edges") -> tuple[Pwm, CycleScheduler, list[Sink], list[int]]:
    scheduler = CycleScheduler()
    pended: list[int] = []
    sinks = [Sink() for _ in range(4)]
    pwm = Pwm("PWM0", BASE, scheduler=scheduler, irq=IrqLine(5, pended.append), sinks=sinks,
              drive=drive, supply_V=SUPPLY_V)
    return pwm, scheduler, sinks, pended


def _run_to(scheduler: CycleScheduler, limit: int) -> None:
    """Fire every event due up to ``limit``, in order, like the CPU's run loop."""
    while (cycle := scheduler.next_cycle()) is not None and cycle <= limit:
        scheduler.fire_due(cycle)


def _live_events(scheduler: CycleScheduler) -> int:
    return scheduler.live_events()


def _configure(pwm: Pwm, *, psc: int, arr: int, ccr: int, at: int, centre: bool = False,
               ccer: int = bits.ccer_enable(1)) -> None:
    pwm.write(PSC, 4, psc, at)
    pwm.write(ARR, 4, arr, at)
    pwm.write(CCR1, 4, ccr, at)
    pwm.write(CCER, 4, ccer, at)
    pwm.write(DIER, 4, bits.DIER_UIE, at)
    pwm.write(CR, 4, bits.CR_EN | (bits.CR_CMS if centre else 0), at)


def test_edge_aligned_period_edges_counter_and_update_interrupt() -> None:
    pwm, scheduler, sinks, pended = _pwm()
    _configure(pwm, psc=1, arr=9, ccr=3, at=100)  # 2 cycles a tick, 10 ticks, high for 3
    assert pwm.period_cycles == (1 + 1) * (9 + 1) == 20
    assert pwm.duty(1) == pytest.approx(0.3)
    assert pwm.read(CNT, 4, 100 + 7) == 3
    assert pwm.read(CNT, 4, 100 + 19) == 9
    _run_to(scheduler, 160)
    assert sinks[0].driven == [(100, SUPPLY_V), (106, 0.0), (120, SUPPLY_V), (126, 0.0),
                               (140, SUPPLY_V), (146, 0.0), (160, SUPPLY_V)]
    assert pwm.updates == [120, 140, 160]
    assert pended == [16 + 5] * 3
    assert all(not s.driven for s in sinks[1:])  # disabled channels stay at 0 V: not driven
    assert pwm.read(SR, 4, 160) & bits.SR_UIF
    pwm.write(SR, 4, bits.SR_UIF, 160)
    assert not pwm.read(SR, 4, 160) & bits.SR_UIF
    # Only the next edge of each channel and the next update are ever scheduled.
    assert _live_events(scheduler) == 2


def test_centre_aligned_period_symmetric_pulse_and_underflow_update() -> None:
    pwm, scheduler, sinks, pended = _pwm()
    _configure(pwm, psc=0, arr=10, ccr=3, at=0, centre=True)
    assert pwm.period_cycles == 2 * (0 + 1) * 10 == 20
    assert pwm.duty(1) == pytest.approx(0.3)
    assert [pwm.read(CNT, 4, c) for c in (0, 3, 9, 10, 11, 17, 19)] == [0, 3, 9, 10, 9, 3, 1]
    _run_to(scheduler, 60)
    # High for 3 ticks either side of each underflow (0, 20, 40): 6 of 20 cycles.
    assert sinks[0].driven == [(0, SUPPLY_V), (3, 0.0), (17, SUPPLY_V), (23, 0.0),
                               (37, SUPPLY_V), (43, 0.0), (57, SUPPLY_V)]
    assert pwm.updates == [20, 40, 60]  # underflows only, not the overflows at 10, 30, 50
    assert len(pended) == 3


def test_prescaled_centre_aligned_edges_fall_on_tick_boundaries() -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    _configure(pwm, psc=4, arr=8, ccr=2, at=1000, centre=True)
    assert pwm.period_cycles == 2 * 5 * 8 == 80
    _run_to(scheduler, 1080)
    assert sinks[0].driven == [(1000, SUPPLY_V), (1010, 0.0), (1070, SUPPLY_V)]
    assert pwm.updates == [1080]


def test_ccr_is_preloaded_until_the_update_event() -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    _configure(pwm, psc=0, arr=99, ccr=30, at=0)
    _run_to(scheduler, 10)
    pwm.write(CCR1, 4, 70, 10)  # mid-period, before this period's fall at 30
    assert pwm.read(CCR1, 4, 10) == 70  # reads back the preload
    assert pwm.active_ccr(1) == 30
    _run_to(scheduler, 200)
    assert sinks[0].driven == [(0, SUPPLY_V), (30, 0.0), (100, SUPPLY_V), (170, 0.0),
                               (200, SUPPLY_V)]
    assert pwm.active_ccr(1) == 70
    # ARR and PSC are preloaded too: the period changes at the update.
    pwm.write(ARR, 4, 49, 210)
    _run_to(scheduler, 300)
    assert pwm.updates == [100, 200, 300]
    _run_to(scheduler, 350)
    assert pwm.updates[-1] == 350


def test_writes_while_stopped_take_effect_at_the_start() -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    pwm.write(CCR1, 4, 5, 0)
    pwm.write(ARR, 4, 9, 0)
    pwm.write(CCER, 4, bits.ccer_enable(1), 0)
    assert not sinks[0].driven
    pwm.write(CR, 4, bits.CR_EN, 50)
    _run_to(scheduler, 60)
    assert sinks[0].driven == [(50, SUPPLY_V), (55, 0.0), (60, SUPPLY_V)]
    assert pwm.starts == [50]


def test_averaged_mode_drives_duty_times_supply_at_each_update() -> None:
    pwm, scheduler, sinks, _pended = _pwm("averaged")
    _configure(pwm, psc=0, arr=99, ccr=30, at=0)
    _run_to(scheduler, 250)
    pwm.write(CCR1, 4, 70, 250)
    _run_to(scheduler, 400)
    pwm.write(CR, 4, 0, 420)
    low, high = 30 / 100 * SUPPLY_V, 70 / 100 * SUPPLY_V
    assert sinks[0].driven == [(0, low), (100, low), (200, low), (300, high), (400, high),
                               (420, 0.0)]
    assert pwm.stops == [420]
    assert _live_events(scheduler) == 0  # no edges are scheduled in averaged mode


def test_averaged_centre_duty_polarity_and_per_channel_modes() -> None:
    pwm, scheduler, sinks, _pended = _pwm(["averaged", "edges", "averaged", "averaged"])
    pwm.write(CCR2, 4, 5, 0)
    ccer = bits.ccer_enable(1) | bits.ccer_enable(2) | bits.ccer_polarity(1)
    _configure(pwm, psc=0, arr=20, ccr=5, at=0, centre=True, ccer=ccer)
    _run_to(scheduler, 40)
    assert pwm.duty(1) == pytest.approx(5 / 20)
    assert sinks[0].driven == [(0, (1 - 5 / 20) * SUPPLY_V), (40, (1 - 5 / 20) * SUPPLY_V)]
    assert sinks[1].driven == [(0, SUPPLY_V), (5, 0.0), (35, SUPPLY_V)]
    pwm.write(CCER, 4, bits.ccer_enable(1), 41)  # ch1 active high again, ch2 off
    assert sinks[0].driven[-1] == (41, 5 / 20 * SUPPLY_V)
    assert sinks[1].driven[-1] == (41, 0.0)


def test_polarity_and_output_enable_change_edges_at_once() -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    _configure(pwm, psc=0, arr=9, ccr=4, at=0)
    pwm.write(CCER, 4, bits.ccer_enable(1) | bits.ccer_polarity(1), 2)  # invert while high
    _run_to(scheduler, 10)
    pwm.write(CCER, 4, 0, 12)
    _run_to(scheduler, 30)
    assert sinks[0].driven == [(0, SUPPLY_V), (2, 0.0), (4, SUPPLY_V), (10, 0.0)]


def test_duty_limits_are_constant_outputs() -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    pwm.write(CCR2, 4, 10, 0)  # edge-aligned: CCR >= ARR + 1 is always high
    _configure(pwm, psc=0, arr=9, ccr=0, at=0,
               ccer=bits.ccer_enable(1) | bits.ccer_enable(2))
    _run_to(scheduler, 50)
    assert sinks[0].driven == []  # always low: never driven away from 0 V
    assert sinks[1].driven == [(0, SUPPLY_V)]
    assert (pwm.duty(1), pwm.duty(2)) == (0.0, 1.0)


def test_compare_flags_and_interrupts() -> None:
    pwm, scheduler, _sinks, pended = _pwm("averaged")
    _configure(pwm, psc=0, arr=99, ccr=30, at=0)
    pwm.write(DIER, 4, bits.sr_ccif(1), 0)  # compare interrupt only
    assert not pwm.read(SR, 4, 29) & bits.sr_ccif(1)
    _run_to(scheduler, 29)
    assert pended == []
    _run_to(scheduler, 30)
    assert pended == [21]
    assert pwm.read(SR, 4, 30) & bits.sr_ccif(1)
    pwm.write(SR, 4, bits.sr_ccif(1), 31)
    assert pwm.read(SR, 4, 99) == 0
    # Flags of channels nobody listens to are derived, not scheduled: CC2 matches at 40.
    pwm.write(CCR2, 4, 40, 99)
    _run_to(scheduler, 140)
    assert pwm.read(SR, 4, 140) == bits.SR_UIF | bits.sr_ccif(1) | bits.sr_ccif(2)
    assert pended == [21, 21]  # no update interrupt: UIE is off


def test_counter_write_stop_and_restart() -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    _configure(pwm, psc=0, arr=9, ccr=5, at=0)
    pwm.write(CNT, 4, 8, 3)  # jump ahead: low now, update 2 cycles later
    _run_to(scheduler, 5)
    assert pwm.updates == [5]
    pwm.write(CR, 4, 0, 7)
    assert pwm.read(CNT, 4, 20) == 2
    pwm.write(CR, 4, bits.CR_EN, 30)  # resumes from CNT 2
    _run_to(scheduler, 38)
    assert sinks[0].driven == [(0, SUPPLY_V), (3, 0.0), (5, SUPPLY_V), (7, 0.0), (30, SUPPLY_V),
                               (33, 0.0), (38, SUPPLY_V)]


def test_zero_arr_blocks_the_counter() -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    _configure(pwm, psc=0, arr=0, ccr=1, at=0)
    assert not pwm.running and _live_events(scheduler) == 0
    pwm.write(ARR, 4, 9, 10)  # enabled but blocked: the preload transfers at once
    assert pwm.running and pwm.starts == [10]
    _run_to(scheduler, 20)
    assert sinks[0].driven == [(10, SUPPLY_V), (11, 0.0), (20, SUPPLY_V)]


def test_reset_stops_and_clears() -> None:
    pwm, scheduler, _sinks, _pended = _pwm()
    _configure(pwm, psc=0, arr=9, ccr=5, at=0)
    _run_to(scheduler, 30)
    pwm.reset()
    assert not pwm.running and pwm.updates == [] and _live_events(scheduler) == 0
    assert pwm.read(ARR, 4, 0) == 0xFFFF and pwm.read(CNT, 4, 0) == 0


# --- against a tick-by-tick counter -----------------------------------------------------

def _naive_levels(psc: int, arr: int, centre: bool, start: int, end: int,
                  ccr_writes: list[tuple[int, int]]) -> tuple[list[tuple[int, bool]], list[int]]:
    """Level changes and update cycles of a counter stepped one tick at a time.

    The counter starts at 0 counting up at ``start``. Edge-aligned it counts 0..ARR and
    wraps (update at the wrap); centre-aligned it counts 0..ARR-1 up and ARR..1 down
    (update when it reaches 0). The output is CNT < CCR up and CNT <= CCR down (the peak
    tick is on the down slope). A CCR write applies at the first update after it.
    """
    pending = dict(ccr_writes)
    ccr = pending.pop(start)
    prescale = psc + 1
    count, down = 0, False
    changes: list[tuple[int, bool]] = []
    updates: list[int] = []
    level = None
    written = ccr
    for cycle in range(start, end + 1):
        written = pending.get(cycle, written)
        if (cycle - start) % prescale == 0 and cycle > start:
            if centre:
                count += -1 if down else 1
                if count == arr:
                    down = True
                if count == 0:
                    down = False
            else:
                count = 0 if count == arr else count + 1
            if count == 0:
                updates.append(cycle)
                ccr = written
        high = count <= ccr if down else count < ccr
        if high != level:
            changes.append((cycle, high))
            level = high
    return changes, updates


@settings(max_examples=60, deadline=None)
@given(psc=st.integers(0, 3), arr=st.integers(1, 9), centre=st.booleans(),
       ccr=st.integers(0, 11), new_ccr=st.integers(0, 11), write_at=st.integers(1, 150))
def test_edges_match_a_tick_by_tick_counter(psc: int, arr: int, centre: bool, ccr: int,
                                            new_ccr: int, write_at: int) -> None:
    pwm, scheduler, sinks, _pended = _pwm()
    start, end = 7, 7 + 4 * 2 * (psc + 1) * (arr + 1)
    write_at = min(write_at, end - start)
    _configure(pwm, psc=psc, arr=arr, ccr=ccr, at=start, centre=centre)
    _run_to(scheduler, start + write_at - 1)
    pwm.write(CCR1, 4, new_ccr, start + write_at)
    _run_to(scheduler, end)
    changes, updates = _naive_levels(psc, arr, centre, start, end,
                                     [(start, ccr), (start + write_at, new_ccr)])
    driven = [(cycle, value == SUPPLY_V) for cycle, value in sinks[0].driven]
    # The sink starts at 0 V, so an initial low level is not driven.
    expected = changes[1:] if changes and not changes[0][1] else changes
    assert driven == expected
    assert pwm.updates == updates


# --- built from a board -----------------------------------------------------------------

def test_board_builds_pwm_with_ports_and_drive_options(tmp_path: Path) -> None:
    board = load_board("generic-m3")
    spec = next(s for s in board.peripherals if s.kind == "pwm")
    assert (spec.name, spec.base, spec.irq) == ("PWM0", 0x40004000, 5)
    assert port_names(spec) == ["PWM0.ch1", "PWM0.ch2", "PWM0.ch3", "PWM0.ch4"]
    sink = Sink()
    devices = build_peripherals(board, CycleScheduler(), lambda _n: None, {"PWM0.ch2": sink})
    pwm = devices["PWM0"]
    assert isinstance(pwm, Pwm) and pwm.sinks[1] is sink and pwm.drive == ["edges"] * 4

    text = (board.source.read_text()
            .replace('drive = "edges"', 'drive = ["averaged", "edges", "edges", "averaged"]'))
    (tmp_path / "mixed.toml").write_text(text)
    mixed = build_peripherals(load_board(tmp_path / "mixed.toml"), CycleScheduler(),
                              lambda _n: None, {})["PWM0"]
    assert isinstance(mixed, Pwm) and mixed.drive == ["averaged", "edges", "edges", "averaged"]

    (tmp_path / "bad.toml").write_text(text.replace('"averaged", "edges"', '"avg", "edges"'))
    with pytest.raises(BoardError, match=r"bad\.toml: peripheral PWM0: drive must be one of"):
        build_peripherals(load_board(tmp_path / "bad.toml"), CycleScheduler(),
                          lambda _n: None, {})
