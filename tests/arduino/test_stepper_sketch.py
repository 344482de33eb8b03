"""The stepper sketch on the hybrid stepper model: it follows every commanded step at
100 steps/s, both ways, and loses steps once the ramp passes its pull-out rate."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.analog.models.stepper_motor import StepperMotor
from cosim.sync.simulation import Simulation

WIRING = {"GPIOA.4": "in1", "GPIOA.7": "in2", "GPIOA.8": "in3", "GPIOA.12": "in4"}


def _signed(word: int) -> int:
    return word - 2**32 if word >= 2**31 else word


@pytest.fixture(scope="module")
def checkpoints(sketch: Callable[[str], Path]) -> list[tuple[float, int, int, float]]:
    """(time, step rate, commanded steps, rotor steps) every 10 ms to the ramp's end."""
    plant = StepperMotor()
    sim = Simulation("cosim-uno", sketch("stepper"), plant, wiring=WIRING, solver="dopri5")
    rotor = plant.index_of_output("rotor_steps")
    samples = []
    while sim.time_s < 8.0 and not sim.cpu.read_words("ramp_done", 1)[0]:
        sim.run(until_s=sim.time_s + 0.01)
        samples.append((sim.time_s, _signed(sim.cpu.read_words("step_rate_sps", 1)[0]),
                        _signed(sim.cpu.read_words("commanded_steps", 1)[0]),
                        sim.runner.output(rotor) if sim.runner else 0.0))
    return samples


def test_follows_every_step_at_a_safe_rate(
        checkpoints: list[tuple[float, int, int, float]]) -> None:
    safe = [(c, r) for _t, rate, c, r in checkpoints if rate == 100]
    assert max(c for c, _r in safe) == 200 and safe[-1][0] == 0   # there and back
    # Exactly in step: the rotor lags its count by less than half a step, always.
    assert all(abs(r - c) < 0.5 for c, r in safe)


def test_loses_steps_above_its_pull_out_rate(
        checkpoints: list[tuple[float, int, int, float]]) -> None:
    lost = [rate for _t, rate, c, r in checkpoints if abs(r - c) >= 2.0]
    assert lost, "the ramp never lost a step"
    pull_out = lost[0]
    assert 300 < pull_out < 2000
    # Below it the rotor keeps up at every level of the ramp.
    assert all(abs(r - c) < 2.0 for _t, rate, c, r in checkpoints if rate < pull_out - 50)
    # Past it the motor stalls: the count runs away from the rotor.
    assert checkpoints[-1][2] - checkpoints[-1][3] > 100


def test_dopri5_agrees_with_lsoda_over_the_first_revolution(
        sketch: Callable[[str], Path], checkpoints: list[tuple[float, int, int, float]]) -> None:
    # The testbench's solver (DOPRI5 on floats, restarted at the step size it had
    # reached) against scipy's LSODA, another method with its own restarts.
    plant = StepperMotor()
    sim = Simulation("cosim-uno", sketch("stepper"), plant, wiring=WIRING, solver="lsoda")
    rotor = plant.index_of_output("rotor_steps")
    for time_s, _rate, _commanded, dopri5_rotor in checkpoints[:50]:
        sim.run(until_s=time_s)
        assert sim.runner is not None
        assert sim.runner.output(rotor) == pytest.approx(dopri5_rotor, abs=1e-4)


def test_same_run_twice_is_bit_identical(sketch: Callable[[str], Path]) -> None:
    # The solver keeps one integration across calls that continue one another, and
    # restarts at every pin write and located event at the step size the last one
    # reached: all decided by the run itself, so two runs give the same rotor, bit for bit.
    def rotor_samples() -> list[tuple[float, ...]]:
        plant = StepperMotor()
        sim = Simulation("cosim-uno", sketch("stepper"), plant, wiring=WIRING,
                         solver="dopri5")
        rotor = plant.index_of_output("rotor_steps")
        samples = []
        while sim.time_s < 0.6:
            sim.run(until_s=sim.time_s + 0.005)
            assert sim.runner is not None
            samples.append((sim.time_s, sim.runner.output(rotor), *sim.runner.state.tolist()))
        return samples

    first, second = rotor_samples(), rotor_samples()
    assert first == second
    assert first[-1][1] > 40          # about 60 steps at 100 steps/s: it did step
