"""Error-controlled integration for nonlinear plants, on scipy's ODE solver classes.

This drives the same solver classes that ``scipy.integrate.solve_ivp`` dispatches to
(RK45, LSODA, Radau, BDF), one step at a time, rather than calling solve_ivp itself, or
DOPRI5 (:mod:`cosim.analog.solvers.dopri`: RK45's method on plain floats, several times
cheaper per step for a small plant).
That keeps event semantics identical to the ZOH and RK4 solvers: solve_ivp counts a
crossing from g = 0, so restarting exactly on a root it just reported can report the
same root again; here every located time is on the post-crossing side.  Each step's
dense output is the interpolant a crossing is refined on, as in solve_ivp.

The scipy solver is restarted only where the trajectory has a reason to change: at an
input change, at a located event, or when the caller starts from a state, time or plant
mode other than where the previous call ended.  Between consecutive calls that continue
one another (a trace sample, a register read, a debugger step with the inputs held) the
same scipy solver goes on: its ``t_bound`` is moved to the new end and it keeps its step
size and (LSODA, BDF) its order and history, instead of starting again from a tiny first
step at order one.  Each call still ends on a step end at exactly its requested instant,
as before (never on an interpolated state, which error control does not bound where the
right-hand side has a kink, such as a rate limit).

DOPRI5 also restarts cheaply: a new integration for the same plant starts at the step
size the previous one had reached, rather than at an estimated first step, so an input
change or an event costs about one step more, not a ramp of small steps. For a plant with
a native kernel (:mod:`cosim.analog.native`: the stepper) DOPRI5 runs each integration in
one C call, with the same arithmetic and event location as the Python steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from scipy.integrate import BDF, LSODA, RK45, OdeSolver, Radau

from cosim.analog import native as native_library
from cosim.analog.native import NativeDopri5, NativeModel
from cosim.analog.plant import EventSpec, Plant
from cosim.analog.solvers.base import AdvanceResult, SolverError, checked_arguments
from cosim.analog.solvers.dopri import Dopri5, ListDerivatives, ListRhs
from cosim.analog.solvers.events import EventScanner, advance_with_events, crossed

_SCIPY_METHODS: dict[str, type[OdeSolver]] = {"RK45": RK45, "LSODA": LSODA, "Radau": Radau,
                                              "BDF": BDF}
_METHODS = (*_SCIPY_METHODS, "DOPRI5")
_USES_JACOBIAN = frozenset({"LSODA", "Radau", "BDF"})
_STIFF = frozenset({"LSODA", "Radau", "BDF"})

DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-10

# An interval of at most this many units in the last place of its end time is no time at
# all: the state is returned unchanged.
_NEGLIGIBLE_ULPS = 8

Tolerance = float | np.ndarray | tuple[float, ...] | list[float]


@dataclass
class _Chain:
    """One live scipy integration with the input ``u`` held and the plant's ``modes``.

    ``t_s``/``x``/``g`` are the time (s), state and event values at the solver's last
    step end: where the previous call ended, and where the next step starts.
    """

    plant: Plant
    u: np.ndarray
    modes: object
    solver: OdeSolver | Dopri5 | NativeDopri5
    scanner: EventScanner | None
    t_s: float
    x: np.ndarray
    g: list[float]

    def continues(self, plant: Plant, t_s: float, x: np.ndarray, u: np.ndarray) -> bool:
        """Whether a call from (t_s, x, u) picks up exactly where this chain was left."""
        return (plant is self.plant and t_s == self.t_s
                and x.tobytes() == self.x.tobytes() and u.tobytes() == self.u.tobytes()
                and _same(plant.snapshot(), self.modes))


def _same(a: object, b: object) -> bool:
    """Equality of two plant mode snapshots; anything not comparable counts as changed."""
    try:
        return bool(a == b)
    except (TypeError, ValueError):   # e.g. numpy arrays among the modes
        return False


def _lsoda_work(solver: OdeSolver | Dopri5 | NativeDopri5) -> np.ndarray | None:
    """LSODA's real work array, whose first entry is its critical time (t_bound), when
    this scipy keeps LSODA's state per instance; else None.

    scipy's LSODA before its C port kept its state in Fortran COMMON blocks shared by every
    instance (and refuses to step an instance after another one ran); the port keeps it
    per instance, in ``state_doubles``.
    """
    integrator = getattr(getattr(solver, "_lsoda_solver", None), "_integrator", None)
    if not hasattr(integrator, "state_doubles"):
        return None
    work = getattr(integrator, "rwork", None)
    return work if isinstance(work, np.ndarray) else None


def _extendable(solver: OdeSolver | Dopri5 | NativeDopri5) -> bool:
    """Whether a finished solver may be sent on to a later t_bound (and stay alive while
    other solvers run): always for the Python solvers, for LSODA on per-instance state."""
    return not isinstance(solver, LSODA) or _lsoda_work(solver) is not None


def _extend(solver: OdeSolver | Dopri5 | NativeDopri5, t1_s: float) -> None:
    """Sends a solver that finished at its t_bound on to ``t1_s`` (s).

    The Python solvers read ``t_bound`` at every step; LSODA also holds it as its critical
    time, which ODEPACK lets a caller change between continuation calls.
    """
    solver.t_bound = t1_s
    solver.status = "running"
    work = _lsoda_work(solver) if isinstance(solver, LSODA) else None
    if work is not None:
        work[0] = t1_s


class AdaptiveSolver:
    """Adaptive-step integration with relative/absolute tolerances on the state.

    ``method`` is one of RK45, LSODA, Radau, BDF, DOPRI5 (case-insensitive); when omitted,
    ``stiff=True`` picks Radau and otherwise RK45.  ``atol`` is in state units (a float
    or one value per state).  When ``rtol``/``atol`` are not given, the plant's own
    ``solver_tolerances`` mapping (keys "rtol", "atol") supplies them if it has one,
    else 1e-8 and 1e-10.  ``max_step_s`` bounds the internal step (s).
    ``continue_between_calls=False`` restarts the scipy solver at every call, as a
    reference for the continuing integration. ``native`` (DOPRI5 only): None runs a plant
    with a native kernel in C when the library is built and ``COSIM_NATIVE_PLANT`` is not
    0, False always in Python (the reference), True in C or raises SolverError.
    """

    def __init__(self, method: str | None = None, *, rtol: float | None = None,
                 atol: Tolerance | None = None, stiff: bool = False,
                 max_step_s: float = np.inf, event_time_tolerance_s: float = 1e-15,
                 max_events: int = 10_000, continue_between_calls: bool = True,
                 native: bool | None = None) -> None:
        if method is None:
            method = "Radau" if stiff else "RK45"
        canonical = {name.lower(): name for name in _METHODS}.get(method.lower())
        if canonical is None:
            raise ValueError(f"unknown method {method!r}; choose one of {', '.join(_METHODS)}")
        if stiff and canonical not in _STIFF:
            raise ValueError(f"stiff=True needs LSODA, Radau or BDF, not {canonical}")
        if native and canonical != "DOPRI5":
            raise ValueError(f"native=True needs DOPRI5, not {canonical}")
        self.method = canonical
        self.rtol = rtol
        self.atol = atol
        self.max_step_s = max_step_s
        self.event_time_tolerance_s = event_time_tolerance_s
        self.max_events = max_events
        self.continue_between_calls = continue_between_calls
        self.native = native
        # Read once: COSIM_NATIVE_PLANT applies to solvers made after it is set.
        self._native_usable = native is not False and native_library.available()
        self._native_solver: tuple[Plant, NativeDopri5] | None = None
        self._chain: _Chain | None = None
        # DOPRI5: (plant, step size in s, time in s) where the last integration ended. A
        # start earlier than that time (a reset, a look-ahead undone) takes no hint, so a
        # run after a reset integrates as a fresh one does.
        self._step_hint: tuple[Plant, float, float] | None = None

    def tolerances(self, plant: Plant) -> tuple[float, Tolerance]:
        """(rtol, atol) used for ``plant``: the solver's own, else the plant's, else the
        defaults."""
        recommended = plant.solver_tolerances or {}
        # rtol is one number by scipy's contract; a tuple there fails in float() as before.
        rtol = self.rtol if self.rtol is not None else float(
            cast(float, recommended.get("rtol", DEFAULT_RTOL)))
        atol = self.atol if self.atol is not None else recommended.get("atol", DEFAULT_ATOL)
        return rtol, atol

    def advance(self, plant: Plant, t0_s: float, x0: np.ndarray, u: np.ndarray, t1_s: float,
                *, stop_at_event: bool = True) -> AdvanceResult:
        """State at ``t1_s`` (s) within tolerance, or at the first event if ``stop_at_event``."""
        x0, u = checked_arguments(plant, t0_s, x0, u, t1_s)
        return advance_with_events(plant, t0_s, x0, u, t1_s, stop_at_event, self._segment,
                                   self.max_events)

    def _start(self, plant: Plant, t_a_s: float, x_a: np.ndarray, u: np.ndarray,
               t1_s: float) -> _Chain:
        u = u.copy()   # the right-hand side holds this input for the chain's whole life

        def rhs(t_s: float, x: np.ndarray) -> np.ndarray:
            return plant.derivatives(t_s, x, u)

        first_step_s = None
        if self.method == "DOPRI5":
            hint = self._step_hint
            first_step_s = hint[1] if hint is not None and hint[0] is plant \
                and t_a_s >= hint[2] else None
            native_chain = self._start_native(plant, t_a_s, x_a, u, t1_s, first_step_s)
            if native_chain is not None:
                return native_chain
        rtol, atol = self.tolerances(plant)
        scanner = EventScanner(plant, u, self.event_time_tolerance_s) if plant.events() else None
        g = scanner.values(t_a_s, x_a) if scanner is not None else []
        if self.method == "DOPRI5":
            dopri = Dopri5(_list_rhs(plant, u), t_a_s, x_a, t1_s, rtol=rtol, atol=atol,
                           max_step=self.max_step_s, first_step_s=first_step_s)
            return _Chain(plant, u, plant.snapshot(), dopri, scanner, t_a_s, x_a.copy(), g)
        options: dict[str, object] = {"rtol": rtol, "atol": atol, "max_step": self.max_step_s}
        if self.method in _USES_JACOBIAN and plant.jacobian(t_a_s, x_a, u) is not None:
            def jacobian(t_s: float, x: np.ndarray) -> np.ndarray:
                matrix = plant.jacobian(t_s, x, u)
                assert matrix is not None  # the plant said it provides one
                return matrix

            options["jac"] = jacobian
        solver = _SCIPY_METHODS[self.method](rhs, t_a_s, x_a, t1_s, **options)
        return _Chain(plant, u, plant.snapshot(), solver, scanner, t_a_s, x_a.copy(), g)

    def _start_native(self, plant: Plant, t_a_s: float, x_a: np.ndarray, u: np.ndarray,
                      t1_s: float, first_step_s: float | None) -> _Chain | None:
        """A DOPRI5 chain run in C, or None for the Python one (see ``native``)."""
        kernel = None
        if self._native_usable and _offers_native(plant):
            kernel = cast(NativeModel, plant).native_kernel(u)
        if kernel is None:
            if self.native:
                raise SolverError(f"no native DOPRI5 for {type(plant).__name__} here (library "
                                  f"built and enabled: {native_library.available()})")
            return None
        kept = self._native_solver
        if kept is not None and kept[0] is plant:
            solver = kept[1]
        else:
            rtol, atol = self.tolerances(plant)
            solver = NativeDopri5(len(x_a), [spec.direction for spec in plant.events()],
                                  rtol=rtol, atol=atol, max_step_s=float(self.max_step_s),
                                  event_tolerance_s=self.event_time_tolerance_s)
            self._native_solver = (plant, solver)
        if first_step_s is None or not first_step_s > 0.0:
            # The Python solver's first-step estimate, so both paths start alike.
            rtol, atol = self.tolerances(plant)
            first_step_s = Dopri5(_list_rhs(plant, u), t_a_s, x_a, t1_s, rtol=rtol,
                                  atol=atol, max_step=self.max_step_s).h_abs
        # One integration at a time per solver: a new chain takes over the native state.
        solver.restart(kernel, t_a_s, x_a.tolist(), t1_s, first_step_s)
        return _Chain(plant, u, plant.snapshot(), solver, None, t_a_s, x_a.copy(), [])

    def _native_segment(self, chain: _Chain, t1_s: float
                        ) -> tuple[float, np.ndarray, EventSpec | None]:
        """_segment's loop in one C call; the same hint and continuation afterwards."""
        solver = chain.solver
        assert isinstance(solver, NativeDopri5)
        try:
            index = solver.run()
        except FloatingPointError as error:
            raise SolverError(f"{self.method} failed on {type(chain.plant).__name__} at "
                              f"t={solver.t!r} s: {error}") from None
        if index is not None:
            self._step_hint = (chain.plant, solver.h_abs, solver.step_start_t)
            return solver.event_t, solver.event_y, chain.plant.events()[index]
        chain.t_s, chain.x = t1_s, solver.y
        self._step_hint = (chain.plant, solver.h_abs, t1_s)
        if self.continue_between_calls:
            self._chain = chain
        return t1_s, chain.x.copy(), None

    def _segment(self, plant: Plant, t_a_s: float, x_a: np.ndarray, u: np.ndarray,
                 t1_s: float) -> tuple[float, np.ndarray, EventSpec | None]:
        if t1_s - t_a_s <= _NEGLIGIBLE_ULPS * math.ulp(t1_s):
            # Too short for LSODA to start on (it rejects t_bound within two roundings of
            # t), and for any state to change by more than a rounding error.
            return t1_s, x_a, None
        chain, self._chain = self._chain, None   # put back only if it may go on
        if chain is not None and chain.continues(plant, t_a_s, x_a, u):
            _extend(chain.solver, t1_s)
        else:
            chain = self._start(plant, t_a_s, x_a, u, t1_s)
        solver = chain.solver
        if isinstance(solver, NativeDopri5):
            return self._native_segment(chain, t1_s)
        while solver.status == "running":
            message = solver.step()
            if solver.status == "failed":
                raise SolverError(f"{self.method} failed on {type(plant).__name__} at "
                                  f"t={solver.t!r} s: {message}")
            # The final step lands on t1_s exactly (t_bound); make it the exact float.
            t_b_s = t1_s if solver.status == "finished" else float(solver.t)
            # scipy's solvers put a new array in y at every step, never write into it.
            hit = self._first_event(chain, t_b_s, solver.y)
            if hit is not None:
                self._remember_step(chain)
                return hit
        self._remember_step(chain)
        if self.continue_between_calls and _extendable(solver):
            self._chain = chain
        return t1_s, chain.x.copy(), None

    def _remember_step(self, chain: _Chain) -> None:
        if isinstance(chain.solver, Dopri5):
            self._step_hint = (chain.plant, chain.solver.h_abs, chain.t_s)

    def _first_event(self, chain: _Chain, t_b_s: float, x_b: np.ndarray
                     ) -> tuple[float, np.ndarray, EventSpec] | None:
        """The first event in the step (chain.t_s, t_b_s], or None after moving the
        chain's step end to t_b_s."""
        scanner = chain.scanner
        g_b: list[float] = []
        if scanner is not None:
            g_b = scanner.values(t_b_s, x_b)
            for spec, g_a, g in zip(scanner.specs, chain.g, g_b, strict=True):
                if crossed(spec.direction, g_a, g):
                    return self._locate(chain, t_b_s, x_b, g_b)
        chain.t_s, chain.x, chain.g = t_b_s, x_b, g_b
        return None

    @staticmethod
    def _locate(chain: _Chain, t_b_s: float, x_b: np.ndarray, g_b: list[float]
                ) -> tuple[float, np.ndarray, EventSpec] | None:
        """The earliest crossing in the step, refined on the step's dense output."""
        assert chain.scanner is not None and not isinstance(chain.solver, NativeDopri5)
        t_a_s, dense = chain.t_s, chain.solver.dense_output()

        def state_at(s: float) -> np.ndarray:
            return np.asarray(dense(t_a_s + s), dtype=float)

        hit = chain.scanner.first_crossing(t_a_s, chain.g, t_b_s, x_b, g_b, state_at)
        if hit is None:
            chain.t_s, chain.x, chain.g = t_b_s, x_b, g_b
            return None
        spec, t_event_s, x_event = hit
        return t_event_s, x_event, spec


_GIVES_LIST_RHS: dict[type, bool] = {}   # a Protocol check costs microseconds: once a class
_OFFERS_NATIVE: dict[type, bool] = {}


def _offers_native(plant: Plant) -> bool:
    """Whether the plant's class has a native kernel (NativeModel), checked once a class."""
    kind = type(plant)
    offers = _OFFERS_NATIVE.get(kind)
    if offers is None:
        offers = _OFFERS_NATIVE[kind] = isinstance(plant, NativeModel)
    return offers


def _list_rhs(plant: Plant, u: np.ndarray) -> ListRhs:
    """The plant's right-hand side on lists of floats, with ``u`` and the modes held."""
    kind = type(plant)
    gives = _GIVES_LIST_RHS.get(kind)
    if gives is None:
        gives = _GIVES_LIST_RHS[kind] = isinstance(plant, ListDerivatives)
    if gives:
        return cast(ListDerivatives, plant).derivatives_held(u)
    return lambda t_s, x: plant.derivatives(t_s, np.array(x), u).tolist()
