"""Peripheral models at the register level, driven without a CPU: exact instants."""

from __future__ import annotations

from cosim.iss.peripherals import adc as adc_bits
from cosim.iss.peripherals.adc import Adc
from cosim.iss.peripherals.dac import Dac
from cosim.iss.peripherals.device import IrqLine
from cosim.iss.peripherals.gpio import GpioPort
from cosim.iss.peripherals.timer import BasicTimer
from cosim.iss.scheduler import CycleScheduler

BASE = 0x40000000


class Recorder:
    """A port that records what it is driven and serves a ramp as an input."""

    def __init__(self) -> None:
        self.driven: list[tuple[int, object]] = []

    def sample_V(self, now_cycles: int) -> float:
        return now_cycles * 1e-3

    def drive_V(self, now_cycles: int, value_V: float) -> None:
        self.driven.append((now_cycles, value_V))

    def drive_level(self, now_cycles: int, level: bool) -> None:
        self.driven.append((now_cycles, level))


def _run_all(scheduler: CycleScheduler) -> None:
    while (cycle := scheduler.next_cycle()) is not None:
        scheduler.fire_due(cycle)


def test_timer_period_counter_and_update_interrupt() -> None:
    scheduler = CycleScheduler()
    pended: list[int] = []
    timer = BasicTimer("TIM0", BASE, scheduler=scheduler, irq=IrqLine(5, pended.append))
    timer.write(BASE + 0x04, 4, 9, 100)   # PSC: one count per 10 cycles
    timer.write(BASE + 0x08, 4, 49, 100)  # ARR: 50 counts
    timer.write(BASE + 0x14, 4, 1, 100)   # UIE
    timer.write(BASE + 0x00, 4, 1, 100)   # EN at cycle 100
    assert timer.period_cycles == 500
    assert timer.read(BASE + 0x0C, 4, 100 + 123) == 12
    for _ in range(3):
        cycle = scheduler.next_cycle()
        assert cycle is not None
        scheduler.fire_due(cycle)
    assert timer.updates == [600, 1100, 1600]
    assert pended == [16 + 5] * 3
    assert timer.read(BASE + 0x10, 4, 1600) == 1
    timer.write(BASE + 0x10, 4, 1, 1600)  # W1C
    assert timer.read(BASE + 0x10, 4, 1600) == 0


def test_clearing_the_flag_mid_tick_keeps_the_timer_period_exact() -> None:
    # PSC 79, ARR 999: 80,000 cycles. The handler clears UIF a few cycles into a
    # prescaler tick each time; that must not shift the counter's phase.
    scheduler = CycleScheduler()
    timer = BasicTimer("TIM0", BASE, scheduler=scheduler, irq=None)
    timer.write(BASE + 0x04, 4, 79, 0)
    timer.write(BASE + 0x08, 4, 999, 0)
    timer.write(BASE + 0x00, 4, 1, 0)
    for _ in range(4):
        cycle = scheduler.next_cycle()
        assert cycle is not None
        scheduler.fire_due(cycle)
        timer.write(BASE + 0x10, 4, 1, cycle + 37)  # W1C of UIF, 37 cycles in
        timer.write(BASE + 0x14, 4, 1, cycle + 41)  # and a DIER write
    assert timer.updates == [80_000, 160_000, 240_000, 320_000]


def test_changing_the_reload_keeps_the_prescaler_phase() -> None:
    scheduler = CycleScheduler()
    timer = BasicTimer("TIM0", BASE, scheduler=scheduler, irq=None)
    timer.write(BASE + 0x04, 4, 9, 0)     # a count every 10 cycles
    timer.write(BASE + 0x08, 4, 99, 0)
    timer.write(BASE + 0x00, 4, 1, 0)
    timer.write(BASE + 0x08, 4, 49, 125)  # count 12, 5 cycles into its tick
    assert timer.read(BASE + 0x0C, 4, 129) == 12
    assert timer.read(BASE + 0x0C, 4, 130) == 13
    cycle = scheduler.next_cycle()
    assert cycle == 500  # 50 counts of 10 cycles from 0, as if ARR had always been 49


def test_compare_match_is_a_one_write_alarm_with_cycle_resolution() -> None:
    # A free-running 32-bit cycle counter (PSC 0) started at cycle 100: CCR1 = a count
    # pends the IRQ at the cycle the counter changes to it, once per write.
    scheduler = CycleScheduler()
    pended: list[int] = []
    timer = BasicTimer("TIM1", BASE, scheduler=scheduler, irq=IrqLine(1, pended.append))
    timer.write(BASE + 0x08, 4, 0xFFFFFFFF, 0)      # ARR: all 32 bits
    timer.write(BASE + 0x14, 4, 0x2, 0)             # CC1IE
    timer.write(BASE + 0x00, 4, 1, 100)             # EN: count 0 at cycle 100
    assert scheduler.next_cycle() == 100 + 2**32    # the wrap (no CCR1 match before it)
    timer.write(BASE + 0x18, 4, 5_000_000, 1234)    # CCR1, written at cycle 1234
    assert scheduler.next_cycle() == 5_000_100
    scheduler.fire_due(5_000_100)
    assert pended == [17] and timer.matches == [5_000_100]
    assert timer.read(BASE + 0x10, 4, 5_000_100) == 0x2          # CC1IF
    timer.write(BASE + 0x10, 4, 0x2, 5_000_200)                  # W1C
    assert timer.read(BASE + 0x10, 4, 5_000_200) == 0
    # The next match of the same CCR1 is a whole 2^32-cycle period later: planned at the
    # wrap, so no event waits in the scheduler for it until then.
    assert scheduler.next_cycle() == 100 + 2**32
    assert timer.read(BASE + 0x0C, 4, 5_000_100 + 2**31) == 5_000_000 + 2**31
    scheduler.fire_due(100 + 2**32)
    assert timer.updates == [100 + 2**32]
    assert scheduler.next_cycle() == 5_000_100 + 2**32
    # A CCR1 of 0 matches at the wrap itself.
    timer.write(BASE + 0x18, 4, 0, 200 + 2**32)
    scheduler.fire_due(100 + 2**33)
    assert timer.matches == [5_000_100, 100 + 2**33] and pended == [17, 17]


def test_compare_is_off_without_its_interrupt_enable_and_above_the_reload() -> None:
    scheduler = CycleScheduler()
    timer = BasicTimer("TIM0", BASE, scheduler=scheduler, irq=None)
    timer.write(BASE + 0x08, 4, 999, 0)
    timer.write(BASE + 0x18, 4, 10, 0)
    timer.write(BASE + 0x00, 4, 1, 0)
    assert scheduler.next_cycle() == 1000                    # the update only
    timer.write(BASE + 0x14, 4, 0x2, 20)                     # CC1IE at count 20
    assert timer.next_match_cycle(20) == 1010                # 10 again after the wrap
    timer.write(BASE + 0x18, 4, 1000, 30)                    # above ARR: never
    assert timer.next_match_cycle(30) is None
    assert scheduler.next_cycle() == 1000


def test_adc_samples_at_start_and_completes_after_conversion_time() -> None:
    scheduler = CycleScheduler()
    pended: list[int] = []
    source = Recorder()
    adc = Adc("ADC0", BASE, scheduler=scheduler, irq=IrqLine(2, pended.append),
              sources=[source, source, source], conversion_cycles=100, reference_V=3.3)
    adc.write(BASE + 0x08, 4, 1, 0)  # CHSEL 1
    adc.write(BASE + 0x00, 4, adc_bits.CR_EN | adc_bits.CR_START | adc_bits.CR_EOCIE, 1000)
    assert adc.read(BASE + 0x04, 4, 1000) & adc_bits.SR_BUSY
    assert scheduler.next_cycle() == 1100
    _run_all(scheduler)
    assert adc.samples[0].cycle == 1000 and adc.samples[0].channel == 1
    assert adc.samples[0].input_V == 1.0
    assert adc.read(BASE + 0x10, 4, 1100) == round(1.0 / 3.3 * 4095)
    assert not adc.read(BASE + 0x04, 4, 1100) & adc_bits.SR_EOC  # reading DR cleared it
    assert pended == [18]


def test_adc_scan_converts_channels_back_to_back() -> None:
    scheduler = CycleScheduler()
    source = Recorder()
    adc = Adc("ADC0", BASE, scheduler=scheduler, irq=None, sources=[source] * 4,
              conversion_cycles=50)
    adc.write(BASE + 0x0C, 4, 0b1011, 0)
    adc.write(BASE + 0x00, 4, adc_bits.CR_EN | adc_bits.CR_SCAN | adc_bits.CR_START, 10)
    _run_all(scheduler)
    assert [(s.cycle, s.channel) for s in adc.samples] == [(10, 0), (60, 1), (110, 3)]
    assert adc.read(BASE + 0x04, 4, 160) & adc_bits.SR_EOS


def test_adc_noise_is_seeded() -> None:
    def codes(seed: int) -> list[int]:
        scheduler = CycleScheduler()
        adc = Adc("ADC0", BASE, scheduler=scheduler, irq=None, sources=[Recorder()],
                  conversion_cycles=10, noise_V_rms=0.01, seed=seed)
        adc.write(BASE + 0x00, 4, adc_bits.CR_EN | adc_bits.CR_CONT | adc_bits.CR_START, 0)
        for _ in range(20):
            cycle = scheduler.next_cycle()
            assert cycle is not None
            scheduler.fire_due(cycle)
        return [s.code for s in adc.samples]

    assert codes(7) == codes(7)
    assert codes(7) != codes(8)


def test_dac_drives_the_code_at_the_write_or_after_settling() -> None:
    scheduler = CycleScheduler()
    sink = Recorder()
    dac = Dac("DAC0", BASE, scheduler=scheduler, sink=sink, reference_V=3.3)
    dac.write(BASE + 0x04, 4, 4095, 5)  # disabled: ignored
    dac.write(BASE + 0x00, 4, 1, 5)
    dac.write(BASE + 0x04, 4, 4095, 7)
    assert sink.driven == [(7, 3.3)]
    settling = Dac("DAC1", BASE, scheduler=scheduler, sink=sink, settling_cycles=40)
    settling.write(BASE + 0x00, 4, 1, 0)
    settling.write(BASE + 0x04, 4, 0, 100)
    _run_all(scheduler)
    assert sink.driven[-1] == (140, 0.0)


def test_gpio_outputs_drive_only_changes_and_edges_interrupt() -> None:
    pended: list[int] = []
    sinks = [Recorder() for _ in range(16)]
    port = GpioPort("GPIOA", BASE, irq=IrqLine(3, pended.append), sinks=sinks)
    port.write(BASE + 0x00, 4, 0b01 << 4, 0)  # pin 2 output
    port.write(BASE + 0x08, 4, 1 << 2, 10)
    port.write(BASE + 0x08, 4, 1 << 2, 20)  # no change: not driven again
    port.write(BASE + 0x0C, 4, 1 << (16 + 2), 30)  # BSRR reset
    assert sinks[2].driven == [(10, True), (30, False)]
    port.write(BASE + 0x14, 4, 1 << 5, 0)  # rising edge on pin 5
    port.write(BASE + 0x10, 4, 1 << 5, 0)  # unmasked
    port.set_input(5, True, 100)
    port.set_input(5, False, 200)  # falling: not armed
    assert pended == [19]
    assert port.read(BASE + 0x1C, 4, 200) == 1 << 5
    port.write(BASE + 0x1C, 4, 1 << 5, 200)
    assert port.read(BASE + 0x1C, 4, 200) == 0
    assert port.read(BASE + 0x04, 4, 200) == 0  # pin 2 low, pin 5 low
