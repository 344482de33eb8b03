"""What every solver returns and accepts, and the checks they share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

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


def checked_arguments(plant: Plant, t0_s: float, x0: np.ndarray, u: np.ndarray,
                      t1_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``x0`` and ``u`` as float vectors of the plant's sizes; rejects t1_s < t0_s (s)."""
    # The lockstep passes float arrays at every sync: skip asarray's argument parsing then.
    if type(x0) is not np.ndarray or x0.dtype is not _FLOAT64:
        x0 = np.asarray(x0, dtype=float)
    if type(u) is not np.ndarray or u.dtype is not _FLOAT64:
        u = np.asarray(u, dtype=float)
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
