"""What every solver returns and accepts, and the checks they share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from cosim.analog.plant import Plant


class SolverError(RuntimeError):
    """Integration failed, or the plant does not suit the chosen solver."""


@dataclass(frozen=True, eq=False)
class LocatedEvent:
    """An event the solver located: its name, time (s) and the state just after on_event."""

    name: str
    time_s: float
    state: np.ndarray


AdvanceResult = tuple[float, np.ndarray, list[LocatedEvent]]


@runtime_checkable
class Solver(Protocol):
    """Integrates a plant over one interval with its input held constant."""

    def advance(self, plant: Plant, t0_s: float, x0: np.ndarray, u: np.ndarray, t1_s: float,
                *, stop_at_event: bool = True) -> AdvanceResult:
        """Integrates from ``t0_s`` to ``t1_s`` (s) with ``u`` held (zero-order hold).

        With ``stop_at_event`` it stops at the first located event and returns that
        event's time, the post-event state and ``[event]``.  Otherwise it handles every
        event in (t0_s, t1_s] in order and returns ``t1_s``.
        """
        ...


_FLOAT64 = np.dtype(float)


def as_float_array(values: Any) -> np.ndarray:
    """``values`` as a float array; a float ndarray is returned as it is.

    The lockstep passes float arrays at every synchronisation, where asarray's argument
    parsing would cost more than the arithmetic.
    """
    if type(values) is np.ndarray and values.dtype is _FLOAT64:
        return values
    return np.asarray(values, dtype=float)


def checked_arguments(plant: Plant, t0_s: float, x0: np.ndarray, u: np.ndarray,
                      t1_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``x0`` and ``u`` as float vectors of the plant's sizes; rejects t1_s < t0_s (s)."""
    x0 = as_float_array(x0)
    u = as_float_array(u)
    if x0.shape != (len(plant.states),):
        raise ValueError(f"{type(plant).__name__}: state has shape {x0.shape}, "
                         f"expected ({len(plant.states)},)")
    if u.shape != (len(plant.inputs),):
        raise ValueError(f"{type(plant).__name__}: input has shape {u.shape}, "
                         f"expected ({len(plant.inputs)},)")
    # `not >=` also rejects NaN times.
    if not t1_s >= t0_s:
        raise ValueError(f"cannot integrate backwards or to NaN: t0_s={t0_s!r}, t1_s={t1_s!r}")
    return x0, u
