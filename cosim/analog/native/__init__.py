"""Native DOPRI5 for plants with a C kernel (``_dopri.c``, loaded with ctypes).

The adaptive solver's DOPRI5 (:mod:`cosim.analog.solvers.dopri` and the event location of
:mod:`cosim.analog.solvers.events`) is the reference. For a plant that offers a native
kernel (:class:`NativeModel`: the hybrid stepper) one C call integrates from a start to
its end or to the first event, with the same arithmetic in the same order, so the native
and Python paths give the same trajectories; tests/analog/test_native_dopri.py checks
it. The Python path is taken when the library was not built, when ``COSIM_NATIVE_PLANT=0``,
or when ``AdaptiveSolver(native=False)`` asks for it.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
from scipy.integrate import RK45

from cosim.switches import switch_on

MAX_STATES = 8
MAX_EVENTS = 4
MAX_PARAMS = 32
STAGES = 7

KERNEL_STEPPER = 1
"""The hybrid stepper on an L298N (cosim.analog.models.stepper_motor)."""

RUN_REACHED, RUN_EVENT, RUN_FAILED, RUN_BAD_MODEL = 0, 1, -1, -2

# The step-size rule of cosim.analog.solvers.dopri (scipy's RK45).
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_ERROR_EXPONENT = -1.0 / 5.0


class _Tableau(ctypes.Structure):
    _fields_ = [("c", ctypes.c_double * 6), ("a", (ctypes.c_double * 6) * 6),
                ("b", ctypes.c_double * 6), ("e", ctypes.c_double * STAGES),
                ("p", (ctypes.c_double * 4) * STAGES), ("safety", ctypes.c_double),
                ("min_factor", ctypes.c_double), ("max_factor", ctypes.c_double),
                ("error_exponent", ctypes.c_double)]


class _Model(ctypes.Structure):
    _fields_ = [("kernel", ctypes.c_int), ("n_states", ctypes.c_int),
                ("n_events", ctypes.c_int), ("directions", ctypes.c_int * MAX_EVENTS),
                ("params", ctypes.c_double * MAX_PARAMS)]


class _State(ctypes.Structure):
    _fields_ = [("t", ctypes.c_double), ("t_bound", ctypes.c_double),
                ("h_abs", ctypes.c_double), ("max_step", ctypes.c_double),
                ("rtol", ctypes.c_double), ("event_tolerance_s", ctypes.c_double),
                ("y", ctypes.c_double * MAX_STATES), ("f", ctypes.c_double * MAX_STATES),
                ("g", ctypes.c_double * MAX_EVENTS), ("atol", ctypes.c_double * MAX_STATES),
                ("step_start_t", ctypes.c_double), ("event_t", ctypes.c_double),
                ("event_y", ctypes.c_double * MAX_STATES), ("event_index", ctypes.c_int),
                ("fresh", ctypes.c_int), ("steps", ctypes.c_long), ("rejected", ctypes.c_long)]


class NativeKernel(NamedTuple):
    """A plant's C kernel for one held input and mode: its number and parameters."""

    kernel: int
    parameters: tuple[float, ...]


@runtime_checkable
class NativeModel(Protocol):
    """A plant whose right-hand side and event functions exist in ``_dopri.c``."""

    def native_kernel(self, u: np.ndarray) -> NativeKernel | None:
        """The kernel for input ``u`` and the plant's present modes, or None when these
        parameters or modes have none (the Python path is taken then)."""
        ...


@functools.cache
def _library() -> ctypes.CDLL | None:
    for candidate in sorted(Path(__file__).parent.glob("_dopri*.so")):
        try:
            library = ctypes.CDLL(str(candidate))
        except OSError:
            continue
        library.cosim_dopri_run.argtypes = [ctypes.POINTER(_Tableau), ctypes.POINTER(_Model),
                                            ctypes.POINTER(_State)]
        library.cosim_dopri_run.restype = ctypes.c_int
        return library
    return None


def available() -> bool:
    """Whether the native library was built and ``COSIM_NATIVE_PLANT`` is not off."""
    return switch_on("COSIM_NATIVE_PLANT") and _library() is not None


@functools.cache
def _tableau() -> _Tableau:
    """scipy's RK45 tableau, the one the Python DOPRI5 reads."""
    tableau = _Tableau()
    for i, value in enumerate(RK45.C.tolist()):
        tableau.c[i] = value
    for i, row in enumerate(RK45.A.tolist()):
        for j, value in enumerate(row):
            tableau.a[i][j] = value if j < i else 0.0
    for i, value in enumerate(RK45.B.tolist()):
        tableau.b[i] = value
    for i, value in enumerate(RK45.E.tolist()):
        tableau.e[i] = value
    for i, row in enumerate(RK45.P.tolist()):
        for j, value in enumerate(row):
            tableau.p[i][j] = value
    tableau.safety, tableau.min_factor = _SAFETY, _MIN_FACTOR
    tableau.max_factor, tableau.error_exponent = _MAX_FACTOR, _ERROR_EXPONENT
    return tableau


class NativeDopri5:
    """Native integrations of one plant, one at a time: :meth:`restart` begins one from
    ``t0_s`` towards ``t_bound`` (s).

    :meth:`run` integrates to ``t_bound`` (returns None; ``t``, ``y`` there) or to the
    first event (returns its index; ``event_t``, ``event_y``, and ``step_start_t``, the
    start of the step it was found in). ``h_abs`` is the step size (s) the next step
    will try; ``t_bound`` and ``status`` may be set to continue, as for the Python
    solver. The tolerances and event directions are the plant's for the object's life.
    """

    def __init__(self, n_states: int, event_directions: Sequence[int], *, rtol: float,
                 atol: float | np.ndarray | tuple[float, ...] | list[float], max_step_s: float,
                 event_tolerance_s: float) -> None:
        library = _library()
        assert library is not None, "check available() first"
        self._run = library.cosim_dopri_run   # bound once: the look-up costs as much as a call
        n = n_states
        if n > MAX_STATES or len(event_directions) > MAX_EVENTS:
            raise ValueError("plant too large for the native DOPRI5")
        model = self._model = _Model()
        model.n_states, model.n_events = n, len(event_directions)
        for i, direction in enumerate(event_directions):
            model.directions[i] = direction
        state = self._state = _State()
        self._max_step_s = state.max_step = max_step_s
        state.rtol, state.event_tolerance_s = rtol, event_tolerance_s
        tolerances = [float(atol)] * n if isinstance(atol, float | int) \
            else [float(a) for a in atol]
        if len(tolerances) != n:
            raise ValueError(f"atol has {len(tolerances)} values for {n} states")
        state.atol[:n] = tolerances
        self._n = n
        self._tableau_ref = ctypes.byref(_tableau())
        self._model_ref, self._state_ref = ctypes.byref(model), ctypes.byref(state)
        self._kernel: NativeKernel | None = None
        self.status = "finished"

    def restart(self, kernel: NativeKernel, t0_s: float, y0: list[float], t_bound: float,
                first_step_s: float) -> None:
        """A new integration of ``kernel`` from (t0_s, y0) towards t_bound (s), trying a
        first step of ``first_step_s`` (s)."""
        state = self._state
        if kernel is not self._kernel:
            model, parameters = self._model, kernel.parameters
            if len(parameters) > MAX_PARAMS:
                raise ValueError("too many kernel parameters for the native DOPRI5")
            model.kernel = kernel.kernel
            model.params[:len(parameters)] = parameters
            self._kernel = kernel
        state.t, state.t_bound = t0_s, t_bound
        state.h_abs = min(first_step_s, self._max_step_s)
        state.y[:self._n] = y0
        state.fresh = 1
        self.status = "running" if t_bound > t0_s else "finished"

    @property
    def t_bound(self) -> float:
        """End of the integration (s)."""
        return float(self._state.t_bound)

    @t_bound.setter
    def t_bound(self, t_s: float) -> None:
        self._state.t_bound = t_s

    @property
    def t(self) -> float:
        """Time (s) reached: the end of the last accepted step without an event."""
        return float(self._state.t)

    @property
    def y(self) -> np.ndarray:
        """The state at :attr:`t`."""
        return np.array(self._state.y[:self._n])

    @property
    def h_abs(self) -> float:
        """Step size (s) the next step will try."""
        return float(self._state.h_abs)

    @property
    def step_start_t(self) -> float:
        """Start (s) of the step the last event was found in."""
        return float(self._state.step_start_t)

    @property
    def event_t(self) -> float:
        """Time (s) of the last located event, on its post-crossing side."""
        return float(self._state.event_t)

    @property
    def event_y(self) -> np.ndarray:
        """The state at :attr:`event_t`."""
        return np.array(self._state.event_y[:self._n])

    @property
    def steps(self) -> int:
        """Accepted steps of every integration this object ran."""
        return int(self._state.steps)

    def run(self) -> int | None:
        """Integrates to ``t_bound`` (None) or to the first event (its index)."""
        outcome = self._run(self._tableau_ref, self._model_ref, self._state_ref)
        if outcome == RUN_REACHED:
            self.status = "finished"
            return None
        if outcome == RUN_EVENT:
            return int(self._state.event_index)
        self.status = "failed"
        if outcome == RUN_FAILED:
            raise FloatingPointError("Required step size is less than spacing between numbers.")
        raise ValueError(f"the native library has no kernel {self._model.kernel} for "
                         f"{self._n} states and {self._model.n_events} events")

