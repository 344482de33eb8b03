"""DOPRI5 on floats against scipy's RK45, the same method with numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import RK45

from cosim.analog.solvers.dopri import Dopri5


def _oscillator(t_s: float, x: list[float]) -> list[float]:
    """A lightly damped 50 Hz oscillator driven by a cosine (all in SI)."""
    w = 2.0 * math.pi * 50.0
    return [x[1], -w * w * x[0] - 2.0 * x[1] + math.cos(30.0 * t_s)]


def test_takes_scipy_rk45_steps_and_states() -> None:
    theirs = RK45(lambda t, x: np.array(_oscillator(t, x.tolist())), 0.0, np.array([1.0, 0.0]),
                  0.2, rtol=1e-7, atol=1e-9)
    # The same first step as scipy's estimate (ours is the same formula, rounded apart).
    estimate = Dopri5(_oscillator, 0.0, np.array([1.0, 0.0]), 0.2, rtol=1e-7, atol=1e-9)
    assert estimate.h_abs == pytest.approx(theirs.h_abs, rel=1e-6)
    ours = Dopri5(_oscillator, 0.0, np.array([1.0, 0.0]), 0.2, rtol=1e-7, atol=1e-9,
                  first_step_s=theirs.h_abs)
    times: dict[str, list[float]] = {"ours": [], "theirs": []}
    for name, solver in (("ours", ours), ("theirs", theirs)):
        while solver.status == "running":
            solver.step()
            times[name].append(float(solver.t))
    # The error estimate is a difference of nearly equal sums, so the two roundings pick
    # step sizes a few parts in 1e10 apart; the steps and the states stay together.
    assert len(times["ours"]) == len(times["theirs"]) > 50
    np.testing.assert_allclose(times["ours"], times["theirs"], rtol=1e-6)
    np.testing.assert_allclose(ours.y, theirs.y, rtol=1e-8, atol=1e-12)
    # The last step's interpolant agrees with scipy's too, inside the step.
    t_mid = 0.5 * (theirs.t_old + theirs.t)
    np.testing.assert_allclose(ours.dense_output()(t_mid), theirs.dense_output()(t_mid),
                               rtol=1e-6, atol=1e-12)


def test_a_step_cut_short_by_the_bound_keeps_the_proposal() -> None:
    solver = Dopri5(_oscillator, 0.0, np.array([1.0, 0.0]), 1.0, rtol=1e-7, atol=1e-9)
    for _ in range(20):
        solver.step()
    proposal_s = solver.h_abs
    solver.t_bound = solver.t + 0.01 * proposal_s   # the next call ends just ahead
    solver.step()
    assert solver.status == "finished"
    assert solver.h_abs >= proposal_s


def test_starts_at_the_step_it_is_given() -> None:
    solver = Dopri5(_oscillator, 0.0, np.array([1.0, 0.0]), 1.0, rtol=1e-7, atol=1e-9,
                    first_step_s=1e-4)
    assert solver.h_abs == 1e-4
    solver.step()
    assert solver.t == 1e-4             # small enough: accepted as given


def test_a_restart_from_an_earlier_time_integrates_as_a_fresh_solver() -> None:
    # The step-size hint carries over only forwards in time: after a reset to t = 0 the
    # same solver gives the bits a new one gives.
    from cosim.analog.models.stepper_motor import StepperMotor
    from cosim.analog.solvers import AdaptiveSolver

    plant = StepperMotor()

    def drive(solver: AdaptiveSolver) -> list[float]:
        x, t_s, u = plant.initial_state(), 0.0, np.zeros(4)
        for k, row in enumerate([(1, 0, 1, 0), (0, 1, 1, 0), (0, 1, 0, 1), (1, 0, 0, 1)] * 2):
            u = np.array(row, dtype=float)
            x = plant.on_inputs(t_s, x, u)
            end_s = 0.005 * (k + 1)
            while t_s < end_s:
                t_s, x, _events = solver.advance(plant, t_s, x, u, end_s)
        return x.tolist()

    reused = AdaptiveSolver("DOPRI5")
    first = drive(reused)
    assert drive(reused) == first == drive(AdaptiveSolver("DOPRI5"))
