"""The native fast path (cosim/sync/_fastio.c): DAC writes and ADC starts served in C
against a plant held in C give exactly what the Python path gives.

``COSIM_FASTIO=1`` (native peripherals and plant) and ``plant`` (native plant, every
access in Python) share the plant's arithmetic, so their runs must agree bit for bit:
cycles, instructions, every ADC sample and DAC write, the plant state. ``0`` (the ZOH
solver in numpy) rounds differently in the last bits, so it must agree on everything
the firmware sees and on the state to 1e-12.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from cosim.analog.models.rc_lowpass import RcLowPass
from cosim.analog.models.rlc_lowpass import RlcLowPass
from cosim.analog.models.threshold_rc import ThresholdRc
from cosim.analog.solvers import choose_solver
from cosim.iss.board import load_board
from cosim.iss.peripherals.adc import Adc
from cosim.iss.peripherals.dac import Dac
from cosim.iss.peripherals.timer import BasicTimer
from cosim.sync.native_plant import FASTIO_ENV_VAR, fastio_library, native_plant_eligible
from cosim.sync.simulation import Simulation

Firmware = Callable[[str, str], Path]
CONTROL_LOOP = Path(__file__).resolve().parents[2] / "build" / "firmware" / "generic-m3" / \
    "examples" / "control_loop.elf"
LOOP_WIRING = {"DAC0.out": "v_in", "ADC0.ch0": "v_out"}

pytestmark = pytest.mark.skipif(fastio_library() is None, reason="_fastio is not built")


@pytest.fixture(scope="module")
def control_loop(firmware: Firmware) -> Path:
    firmware("generic-m3", "tests/lockstep")  # builds the firmware tree, examples too
    assert CONTROL_LOOP.exists()
    return CONTROL_LOOP


def _loop(monkeypatch: pytest.MonkeyPatch, mode: str, elf: Path, *, until_s: float = 0.02,
          **options: Any) -> Simulation:
    monkeypatch.setenv(FASTIO_ENV_VAR, mode)
    sim = Simulation("generic-m3", elf, RlcLowPass(), wiring=LOOP_WIRING,
                     console=lambda _text: None, **options)
    sim.run(until_s=until_s)
    return sim


def _observed(sim: Simulation) -> tuple[Any, ...]:
    adc, dac = sim.devices["ADC0"], sim.devices["DAC0"]
    assert isinstance(adc, Adc) and isinstance(dac, Dac)
    runner = sim.runner
    assert runner is not None
    return (sim.cpu.cycles, sim.cpu.instructions, list(adc.samples), list(dac.writes),
            runner.state.tolist(), runner.inputs.tolist(), runner.cycles, runner.syncs)


def test_native_and_python_accesses_give_identical_runs(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    native = _loop(monkeypatch, "1", control_loop)
    python = _loop(monkeypatch, "plant", control_loop)
    assert native.fastio is not None and python.fastio is None
    served, passed = native.fastio.counts()
    # Every access of a step natively: TIM0 SR, ADC DR, DAC DR (timed), ADC CR (timed).
    assert served >= 4 * 199 and passed < 10
    assert _observed(native) == _observed(python)


def test_native_plant_agrees_with_the_numpy_solver(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    native = _observed(_loop(monkeypatch, "1", control_loop))
    numpy_path = _observed(_loop(monkeypatch, "0", control_loop))
    assert native[:2] == numpy_path[:2]
    assert [(s.cycle, s.channel, s.code) for s in native[2]] == \
        [(s.cycle, s.channel, s.code) for s in numpy_path[2]]
    assert [cycle for cycle, _v in native[3]] == [cycle for cycle, _v in numpy_path[3]]
    for a, b in zip(native[2], numpy_path[2], strict=True):
        assert a.input_V == pytest.approx(b.input_V, rel=1e-12, abs=1e-15)
    assert native[4] == pytest.approx(numpy_path[4], rel=1e-12, abs=1e-15)


def test_native_runs_are_deterministic(monkeypatch: pytest.MonkeyPatch,
                                       control_loop: Path) -> None:
    first = _loop(monkeypatch, "1", control_loop)
    second = _loop(monkeypatch, "1", control_loop)
    assert _observed(first) == _observed(second)
    first.reset()
    first.run(until_s=0.02)
    assert _observed(first) == _observed(second)


def test_a_run_in_pieces_matches_one_run(monkeypatch: pytest.MonkeyPatch,
                                         control_loop: Path) -> None:
    whole = _loop(monkeypatch, "1", control_loop)
    monkeypatch.setenv(FASTIO_ENV_VAR, "1")
    pieces = Simulation("generic-m3", control_loop, RlcLowPass(), wiring=LOOP_WIRING,
                        console=lambda _text: None)
    for k in range(1, 8):  # odd boundaries, some inside a conversion
        pieces.run(until_cycles=k * 142_857, sync_plant=False)
    pieces.run(until_s=0.02)
    assert _observed(pieces) == _observed(whole)


def test_a_traced_plant_leaves_the_accesses_to_python(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    traced = _loop(monkeypatch, "1", control_loop, trace=["plant.v_out"])
    plain = _loop(monkeypatch, "plant", control_loop, trace=["plant.v_out"])
    # The timed accesses advance the plant, which the trace records: those go to Python.
    assert traced.fastio is not None and traced.fastio.counts()[1] >= 2 * 199
    assert _observed(traced) == _observed(plain)
    assert traced.trace.get("plant.v_out").values().tolist() == \
        plain.trace.get("plant.v_out").values().tolist()


def test_registers_read_the_same_after_native_accesses(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    # What waits in the native records (SR clears, CR, DR) is what a debugger then sees.
    native = _loop(monkeypatch, "1", control_loop, until_s=0.0123)
    python = _loop(monkeypatch, "plant", control_loop, until_s=0.0123)
    for name in ("TIM0", "ADC0", "DAC0"):
        assert native.devices[name].dump(native.cycles) == \
            python.devices[name].dump(python.cycles)
    timer = native.devices["TIM0"]
    assert isinstance(timer, BasicTimer) and timer.native is not None


def test_native_rc_samples_match_the_closed_form(monkeypatch: pytest.MonkeyPatch,
                                                 firmware: Firmware) -> None:
    # tests/lockstep with a plain RC (no threshold event): every access can be native.
    resistance_ohm, capacitance_F = 1e3, 1e-6
    monkeypatch.setenv(FASTIO_ENV_VAR, "1")
    sim = Simulation("generic-m3", firmware("generic-m3", "tests/lockstep"),
                     RcLowPass(resistance_ohm=resistance_ohm, capacitance_F=capacitance_F),
                     wiring={"DAC0.out": "v_in", "ADC0.ch0": "v_out"},
                     console=lambda _text: None)
    sim.run(until_s=0.1)
    assert sim.fastio is not None and sim.fastio.counts()[0] > 0
    adc, dac = sim.devices["ADC0"], sim.devices["DAC0"]
    assert isinstance(adc, Adc) and isinstance(dac, Dac)
    assert len(adc.samples) == 64 and len(dac.writes) == 8
    tau_s, clock_hz = resistance_ohm * capacitance_F, sim.board.clock_hz
    for sample in adc.samples:
        t_s = sample.cycle / clock_hz
        v, t_prev, u = 0.0, 0.0, 0.0
        for cycle, volts in dac.writes:
            if cycle / clock_hz > t_s:
                break
            v = u + (v - u) * math.exp(-(cycle / clock_hz - t_prev) / tau_s)
            t_prev, u = cycle / clock_hz, volts
        expected = u + (v - u) * math.exp(-(t_s - t_prev) / tau_s)
        assert sample.input_V == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_only_plain_linear_plants_are_held_natively() -> None:
    rlc = RlcLowPass()
    assert native_plant_eligible(rlc, choose_solver(rlc, None))
    rc = RcLowPass()
    assert native_plant_eligible(rc, choose_solver(rc, None))
    with_event = ThresholdRc()
    assert not native_plant_eligible(with_event, choose_solver(with_event, None))
    assert not native_plant_eligible(rlc, choose_solver(rlc, "rk4"))


def test_a_dac_with_link_faults_is_not_served_natively() -> None:
    from cosim.iss.peripherals.ports import UNCONNECTED
    from cosim.iss.scheduler import CycleScheduler

    def dac(**faults: Any) -> Dac:
        return Dac("DAC0", 0x40002000, scheduler=CycleScheduler(), sink=UNCONNECTED, **faults)

    assert not dac().has_faults
    assert dac(drop_every=3).has_faults and dac(update_delay_cycles=5).has_faults
    assert dac(drop_probability=0.1).has_faults and dac(settling_cycles=1).has_faults


def _board_with_adc_options(**options: Any) -> Any:
    board = load_board("generic-m3")
    peripherals = [replace(spec, options={**spec.options, **options})
                   if spec.name == "ADC0" else spec for spec in board.peripherals]
    return replace(board, peripherals=type(board.peripherals)(peripherals))


@pytest.mark.parametrize(("options", "ends_in_c"), [
    ({"offset_V": 0.0123}, True),                       # quantised in C, as in Python
    ({"noise_V_rms": 0.002, "seed": 5}, False),         # the noise generator is Python's
    # Longer than a step: the next CR write comes while it converts, and hands it to the
    # scheduler (the write might ask for an interrupt at its end).
    ({"conversion_cycles": 7_000}, True),
])
def test_conversions_end_in_c_only_without_noise(monkeypatch: pytest.MonkeyPatch,
                                                 control_loop: Path, options: dict[str, Any],
                                                 ends_in_c: bool) -> None:
    runs = []
    for mode in ("1", "plant"):
        monkeypatch.setenv(FASTIO_ENV_VAR, mode)
        sim = Simulation(_board_with_adc_options(**options), control_loop, RlcLowPass(),
                         wiring=LOOP_WIRING, console=lambda _text: None)
        sim.run(until_s=0.01)
        runs.append(sim)
    adc = runs[0].devices["ADC0"]
    assert isinstance(adc, Adc) and adc.native is not None
    assert bool(adc.native.quiet_ok) is ends_in_c
    assert _observed(runs[0]) == _observed(runs[1])


class _NativeEvent:
    """A stand-in for the fast path's record: one event the scheduler does not hold."""

    pending = 0

    def __init__(self, cycle: int, sequence: int) -> None:
        self.due_cycle, self.due_sequence = cycle, sequence


def test_an_event_ending_in_c_takes_its_turn_among_the_scheduled_ones() -> None:
    from cosim.iss.scheduler import CycleScheduler

    scheduler = CycleScheduler()
    fired: list[str] = []
    scheduler.schedule(100, lambda _c: fired.append("before"))        # sequence 0
    native = _NativeEvent(100, scheduler.sequence_counter.value)      # sequence 1
    scheduler.sequence_counter.value += 1
    scheduler.schedule(100, lambda _c: fired.append("after"))         # sequence 2
    scheduler.schedule(100, lambda _c: fired.append("lookahead"), priority=-1)
    scheduler.schedule(200, lambda _c: fired.append("later"))
    scheduler.native_pending = native

    def complete() -> None:
        fired.append("native")
        native.due_cycle = 2**64 - 1

    scheduler.complete_native = complete
    assert scheduler.next_cycle() == 100
    scheduler.fire_due(150)
    assert fired == ["lookahead", "before", "native", "after"]
    native.due_cycle = 150
    # A sleeping core wakes for the event at 200, not for the one ending in C ...
    assert scheduler.next_cycle(waking=True) == 200
    assert scheduler.next_cycle() == 150
    scheduler.fire_due(200)
    assert fired[-2:] == ["native", "later"]
    # ... unless nothing else is left.
    native.due_cycle = 300
    assert scheduler.next_cycle(waking=True) == 300


def test_a_run_stopped_while_a_conversion_ends_in_c(monkeypatch: pytest.MonkeyPatch,
                                                    control_loop: Path) -> None:
    # Stop 50 cycles into a conversion (it ends in C, 100 cycles after its start): the
    # registers show it busy, as in Python; going on, or resetting, changes nothing.
    reference = _loop(monkeypatch, "plant", control_loop)
    adc = reference.devices["ADC0"]
    assert isinstance(adc, Adc)
    inside = adc.samples[3].cycle + 50
    stopped = {}
    for mode in ("1", "plant"):
        monkeypatch.setenv(FASTIO_ENV_VAR, mode)
        sim = Simulation("generic-m3", control_loop, RlcLowPass(), wiring=LOOP_WIRING,
                         console=lambda _text: None)
        sim.run(until_cycles=inside, sync_plant=False)  # (a sync would split the ZOH step)
        stopped[mode] = (sim.devices["ADC0"].dump(sim.cycles), len(sim.devices["ADC0"].samples))
        sim.run(until_s=0.02)
        assert _observed(sim) == _observed(reference)
        if mode == "1":
            sim.reset()
            sim.run(until_cycles=inside, sync_plant=False)
            assert (sim.devices["ADC0"].dump(sim.cycles), len(sim.devices["ADC0"].samples)) \
                == stopped["1"]
    assert stopped["1"] == stopped["plant"]
    assert stopped["1"][1] == 3  # the fourth conversion has not ended yet


def test_a_changed_block_cost_drops_the_access_plans(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    # A plan holds each access's cycle inside its block, from the block's cost; a cost
    # seeded in another context (a block resumed mid-way) must not meet a stale plan.
    monkeypatch.setenv(FASTIO_ENV_VAR, "1")
    sim = Simulation("generic-m3", control_loop, RlcLowPass(), wiring=LOOP_WIRING,
                     console=lambda _text: None)
    sim.run(until_s=0.002, sync_plant=False)
    fastio, costs = sim.fastio, sim.cpu.clock.costs
    assert fastio is not None and fastio.plan_count() > 0
    planned = next(cost for cost in costs._costs.values() if cost.instructions > 1)
    costs.seed(planned)  # the same cost: the plans stand
    assert fastio.plan_count() > 0
    costs.seed(replace(planned, cycles=planned.cycles + 1))
    assert fastio.plan_count() == 0
    sim.cpu.clock.forget_costs()  # back to the model's costs: the run continues exactly
    sim.run(until_s=0.02)
    assert fastio.plan_count() > 0
    assert _observed(sim) == _observed(_loop(monkeypatch, "1", control_loop))
