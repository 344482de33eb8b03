"""Picking a solver for a plant by name, or by whether the plant is linear."""

from __future__ import annotations

import math

import numpy as np

from cosim.analog.plant import Plant
from cosim.analog.solvers.adaptive import AdaptiveSolver
from cosim.analog.solvers.base import Solver
from cosim.analog.solvers.rk4 import Rk4Solver
from cosim.analog.solvers.zoh import ZohSolver

SOLVER_NAMES = ("zoh", "rk45", "dopri5", "lsoda", "radau", "bdf", "rk4")

# RK4's local error per step is about (h·|λ|)^5 / 120; at h·|λ| = 0.1 that is ~1e-7 of
# the state's change, a sensible default when the caller gives no step.
_RK4_STEP_TIMES_FASTEST_RATE = 0.1


def fastest_rate_per_s(plant: Plant) -> float:
    """Spectral radius (1/s) of the plant's Jacobian at its initial state with zero input.

    Uses ``plant.jacobian`` when given, otherwise central differences of ``derivatives``.
    """
    x = plant.initial_state().astype(float)
    u = np.zeros(len(plant.inputs))
    matrix = plant.jacobian(0.0, x, u)
    if matrix is None:
        columns = []
        for i in range(len(x)):
            # Relative step for large states, absolute for states near zero.
            step = 1e-6 * max(1.0, abs(x[i]))
            dx = np.zeros_like(x)
            dx[i] = step
            columns.append((plant.derivatives(0.0, x + dx, u)
                            - plant.derivatives(0.0, x - dx, u)) / (2.0 * step))
        matrix = np.column_stack(columns)
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def choose_solver(plant: Plant, preference: str | None = None, **options: object) -> Solver:
    """A solver for ``plant``: ``preference`` is one of SOLVER_NAMES, or None.

    None picks ZOH for linear plants (exact, and the cheapest) and RK45 otherwise (error
    controlled; pass "rk4" for a fixed, lower cost per short interval).  ``options`` go to
    the solver's constructor; "rk4" without ``max_step_s`` derives one from the plant's
    fastest rate at its initial state.
    """
    if preference is None:
        preference = "zoh" if plant.linear() is not None else "rk45"
    name = preference.lower()
    if name == "zoh":
        if plant.linear() is None:
            raise ValueError(f"the ZOH solver needs a linear plant; {type(plant).__name__} "
                             f"is nonlinear (try one of rk45, dopri5, lsoda, radau, bdf, rk4)")
        return ZohSolver(**options)  # type: ignore[arg-type]
    if name == "rk4":
        if "max_step_s" not in options:
            rate_per_s = fastest_rate_per_s(plant)
            if not (rate_per_s > 0.0 and math.isfinite(rate_per_s)):
                raise ValueError(f"cannot derive an RK4 step for {type(plant).__name__} "
                                 f"(fastest rate {rate_per_s!r} 1/s): pass max_step_s")
            options["max_step_s"] = _RK4_STEP_TIMES_FASTEST_RATE / rate_per_s
        return Rk4Solver(**options)  # type: ignore[arg-type]
    if name in ("rk45", "dopri5", "lsoda", "radau", "bdf"):
        return AdaptiveSolver(name, **options)  # type: ignore[arg-type]
    raise ValueError(f"unknown solver {preference!r}; choose one of {', '.join(SOLVER_NAMES)}")
