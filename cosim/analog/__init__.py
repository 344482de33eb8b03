"""Analog plants and the solvers that advance them between firmware events."""

from cosim.analog.plant import (
    AffineEvent,
    EventSpec,
    LinearForm,
    Parameter,
    Plant,
    PlantParameterError,
    Signal,
    UnknownNameError,
    parameter_table,
)
from cosim.analog.solvers import (
    SOLVER_NAMES,
    AdaptiveSolver,
    LocatedEvent,
    Rk4Solver,
    Solver,
    SolverError,
    ZohSolver,
    choose_solver,
)

__all__ = [
    "SOLVER_NAMES",
    "AdaptiveSolver",
    "AffineEvent",
    "EventSpec",
    "LinearForm",
    "LocatedEvent",
    "Parameter",
    "Plant",
    "PlantParameterError",
    "Rk4Solver",
    "Signal",
    "Solver",
    "SolverError",
    "UnknownNameError",
    "ZohSolver",
    "choose_solver",
    "parameter_table",
]
