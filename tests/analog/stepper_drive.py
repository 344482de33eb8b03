"""The tests' stepper harness: a plant driven through a solver as a co-simulation drives
it, input changes at given instants and observations between (times in seconds)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cosim.analog.models.stepper_motor import StepperMotor
from cosim.analog.solvers import LocatedEvent, Solver

# (instant, [(input index, new value), ...]) in time order
PinWrites = Sequence[tuple[float, Sequence[tuple[int, float]]]]


def drive(plant: StepperMotor, solver: Solver, writes: PinWrites, end_s: float,
          observe_s: float) -> tuple[np.ndarray, list[LocatedEvent]]:
    """(t, state) rows at every write and every ``observe_s``, and the located events."""
    pending = dict(writes)
    instants = sorted({round(k * observe_s, 9) for k in range(1, int(end_s / observe_s))}
                      | set(pending))
    t_s, u = 0.0, np.zeros(4)
    x = plant.on_inputs(0.0, plant.initial_state(), u)
    rows, events = [], []
    for target_s in instants:
        while t_s < target_s:
            t_s, x, located = solver.advance(plant, t_s, x, u, target_s)
            events += located
        rows.append((t_s, *x))
        if target_s in pending:
            u = u.copy()
            for pin, level in pending[target_s]:
                u[pin] = level
            x = plant.on_inputs(t_s, x, u)
    return np.array(rows), events
