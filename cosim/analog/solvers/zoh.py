"""The exact solver for linear plants: zero-order-hold discretisation.

Events on a linear plant are found by sampling the closed-form solution across the
interval and refining sign changes on that same closed form.  The sample
spacing follows the plant's fastest mode; the common case, an interval short against
every time constant, costs only the two end points.  Every sample state of an interval
comes out of one matrix product (``ZohDiscretisation.states_along``).  When every event of
the plant declares its affine form (``EventSpec.affine``), the samples are evaluated by
one compiled function instead of a call to ``event_value`` per event and sample; the
values are the same bits, so where a crossing is found does not change.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cosim.analog.plant import AffineEvent, EventSpec, LinearForm, Plant
from cosim.analog.solvers.base import AdvanceResult, SolverError, checked_arguments
from cosim.analog.solvers.events import (
    AffineScan,
    EventScanner,
    advance_with_events,
    compile_affine_scan,
)
from cosim.analog.solvers.zoh_discretisation import ZohDiscretisation, shared_discretisation
from cosim.analog.solvers.zoh_native import (
    NO_OUTPUTS,
    NativeAdvance,
    event_table,
    native_advance,
    native_advance_list,
    output_matrix,
)
from cosim.switches import switch_on

# Half a time constant of the fastest mode (about 1/12 of the period of an oscillatory
# one) between event samples: an event function cannot cross zero and come back inside
# one spacing unless it is much faster than the plant itself.
_SAMPLES_PER_FASTEST_TIME_CONSTANT = 2.0
# Linear forms whose discretisation is kept: a plant with two bridges, friction and stop
# modes switches among about 50 (each costs ~130 µs to rebuild, a few kB to keep).
_FORMS_KEPT = 64
# Compiled affine event sets kept (one per plant mode, typically).
_EVENT_SETS_KEPT = 64


class ZohSolver:
    """Exact integration of linear plants with the input held over each interval.

    ``fast_path`` enables the eigendecomposition route for arbitrary interval lengths
    when the eigenvector matrix's (scale-free) condition number is at most
    ``max_condition``; otherwise scipy's expm is used.  Either way the propagation
    matrices are cached per interval length.

    ``native`` (default: when built and not switched off, see
    :mod:`cosim.analog.solvers.zoh_native`) takes a quiet synchronisation of a plant with
    affine events in one C call; None lets the environment decide.

    ``shared`` takes each form's discretisation from the process-wide cache
    (:func:`~cosim.analog.solvers.zoh_discretisation.shared_discretisation`, by content);
    False builds private ones; None (default) shares unless ``COSIM_SHARED_ZOH=0``. The
    results are the same bits either way.
    """

    def __init__(self, *, cache_size: int = 256, fast_path: bool = True,
                 max_condition: float = 1e3, max_event_samples: int = 64,
                 event_time_tolerance_s: float = 1e-15, max_events: int = 10_000,
                 native: bool | None = None, shared: bool | None = None) -> None:
        self.cache_size = cache_size
        self.shared = shared if shared is not None else switch_on("COSIM_SHARED_ZOH")
        self.fast_path = fast_path
        self.max_condition = max_condition
        self.max_event_samples = max_event_samples
        self.event_time_tolerance_s = event_time_tolerance_s
        self.max_events = max_events
        self._last_form: LinearForm | None = None
        self._last: ZohDiscretisation | None = None
        # A plant whose mode switches between a few linear forms keeps each one's cache.
        self._forms: dict[int, tuple[LinearForm, ZohDiscretisation]] = {}
        # The last event set seen and its compiled scan (None: not every event is affine).
        self._last_specs: tuple[EventSpec, ...] | None = None
        self._last_scan: AffineScan | None = None
        self._scans: dict[tuple[int, ...], tuple[tuple[AffineEvent, ...], AffineScan,
                                                 np.ndarray | None]] = {}
        # The C step-and-scan and the last event set's table for it (None: numpy's path).
        self._native: NativeAdvance | None = native_advance() if native is not False else None
        if native and self._native is None:
            raise SolverError("ZohSolver(native=True): the _zohscan extension is not built "
                              "or COSIM_NATIVE_PLANT/COSIM_FASTIO switch it off")
        self._last_table: np.ndarray | None = None
        # The same step returning the outputs as a list (the quick path's call).
        self._native_list = native_advance_list() if self._native is not None else None
        # h -> (samples, stacked matrices) of the native step, for discretisation _steps_of.
        self._steps: dict[float, tuple[int, np.ndarray]] = {}
        self._steps_of: ZohDiscretisation | None = None
        # [C D] of each form whose outputs the native step computes (NO_OUTPUTS: it does not).
        self._output_matrices: dict[int, tuple[LinearForm, np.ndarray]] = {}
        self._last_outputs_matrix: np.ndarray | None = None
        # (form, events, steps, table, [C D], n, p, native, native list or None) of the
        # last native quiet step.
        self._quick: tuple[Any, ...] | None = None
        self.quiet_outputs: list[float] | None = None
        """The plant's outputs at the state the last ``advance_quiet`` returned, when the
        native step computed them (units of ``plant.outputs``), else None."""

    def discretisation(self, plant: Plant) -> ZohDiscretisation:
        """The discretisation of the plant's current linear form (built once per form)."""
        form = plant.linear()
        if form is self._last_form and self._last is not None:
            return self._last
        if form is None:
            raise SolverError(f"ZohSolver needs a linear plant, but {type(plant).__name__}"
                              ".linear() returned None; use an adaptive or RK4 solver")
        entry = self._forms.get(id(form))
        if entry is None or entry[0] is not form:
            n, m = len(plant.states), len(plant.inputs)
            if form.A.shape != (n, n) or form.B.shape != (n, m):
                raise SolverError(f"{type(plant).__name__}.linear(): A{form.A.shape} and "
                                  f"B{form.B.shape} do not match {n} states, {m} inputs")
            build = shared_discretisation if self.shared else ZohDiscretisation
            entry = (form, build(form, cache_size=self.cache_size, fast_path=self.fast_path,
                                 max_condition=self.max_condition))
            if len(self._forms) >= _FORMS_KEPT:
                self._forms.pop(next(iter(self._forms)))
            self._forms[id(form)] = entry
        self._last_form, self._last = entry
        self._last_outputs_matrix = None  # found on the native step's first use
        return entry[1]

    def _outputs_of(self, plant: Plant, form: LinearForm) -> np.ndarray:
        entry = self._output_matrices.get(id(form))
        if entry is None or entry[0] is not form:
            matrix = output_matrix(plant, form)
            entry = (form, NO_OUTPUTS if matrix is None else matrix)
            if len(self._output_matrices) >= _FORMS_KEPT:
                self._output_matrices.pop(next(iter(self._output_matrices)))
            self._output_matrices[id(form)] = entry
        return entry[1]

    def advance(self, plant: Plant, t0_s: float, x0: np.ndarray, u: np.ndarray, t1_s: float,
                *, stop_at_event: bool = True) -> AdvanceResult:
        """Exact state at ``t1_s`` (s), or at the first event if ``stop_at_event``."""
        x0, u = checked_arguments(plant, t0_s, x0, u, t1_s)
        if not plant.events():
            return t1_s, self.discretisation(plant).propagate(x0, u, t1_s - t0_s), []
        return advance_with_events(plant, t0_s, x0, u, t1_s, stop_at_event, self._segment,
                                   self.max_events)

    def advance_quiet(self, plant: Plant, t0_s: float, x0: np.ndarray, u: np.ndarray,
                      t1_s: float) -> np.ndarray | None:
        """The exact state at ``t1_s`` (s) when no event crosses on the way, else None
        (``advance`` then locates the event). The common case of a synchronisation in one
        call, without ``advance``'s argument checks: on the numpy path the same arithmetic
        as ``advance``, so the same bits; on the native path (affine events) one C call,
        equal to rounding, which also sets ``quiet_outputs``. For a caller that passes
        C-contiguous float vectors of the plant's sizes and ``t1_s > t0_s`` (the
        PlantRunner)."""
        h_s = t1_s - t0_s
        quick = self._quick
        if quick is not None and plant.linear() is quick[0] and plant.events() is quick[1]:
            # The form and events of the last native step: its lookups, kept together.
            step = quick[2].get(h_s)
            if step is not None:
                x_end = np.empty(quick[5])
                listed = quick[8]
                if listed is not None:
                    try:
                        outputs = listed(step[1], step[0], x0, u, quick[3], x_end, quick[4])
                    except (BufferError, ValueError):
                        outputs = -1  # not C-contiguous vectors of the plant's sizes
                    if outputs.__class__ is list:
                        self.quiet_outputs = outputs if quick[6] else None
                        return x_end
                    crossing = outputs
                else:
                    y = np.empty(quick[6])
                    try:
                        crossing = quick[7](step[1], step[0], x0, u, quick[3], x_end,
                                            quick[4], y)
                    except (BufferError, ValueError):
                        crossing = -1  # not C-contiguous vectors of the plant's sizes
                    if crossing == 0:
                        self.quiet_outputs = y.tolist() if quick[6] else None
                        return x_end
                if crossing == 1:
                    self.quiet_outputs = None
                    return None
        self.quiet_outputs = None
        disc = self._last
        if disc is None or plant.linear() is not self._last_form:
            disc = self.discretisation(plant)
        specs = plant.events()
        if not specs:
            return disc.propagate(x0, u, h_s)
        scan = self._last_scan if specs is self._last_specs else self._affine_scan(plant, specs)
        if scan is None:
            return None
        native, table = self._native, self._last_table
        if native is not None and table is not None:
            # The sample count and matrices of this interval length, kept beside the
            # discretisation's LRU (they are a function of h alone: the same arrays).
            step = self._steps.get(h_s)
            if step is None or self._steps_of is not disc:
                step = self._native_step(disc, h_s)
            samples, stacked = step
            x_end = np.empty(x0.shape[0])
            matrix = self._last_outputs_matrix
            if matrix is None:
                form = self._last_form
                assert form is not None  # set with disc
                matrix = self._last_outputs_matrix = self._outputs_of(plant, form)
            y = np.empty(matrix.shape[0])
            try:
                crossing = native(stacked, samples, x0, u, table, x_end, matrix, y)
            except (BufferError, ValueError):
                crossing = -1  # not C-contiguous vectors of the plant's sizes: numpy's path
            if crossing == 1:
                return None
            if crossing == 0:
                if matrix.shape[0]:
                    self.quiet_outputs = y.tolist()
                self._quick = (self._last_form, specs, self._steps, table, matrix,
                               x0.shape[0], matrix.shape[0], native, self._native_list)
                return x_end
        samples = self._sample_count(disc, h_s)
        if samples == 1:  # as in _segment: the one sample is propagate's end state
            x_end = disc.propagate(x0, u, h_s)
            rows = [x_end.tolist()]
        else:
            states = disc.states_along(x0, u, h_s, samples)
            x_end = states[-1]
            rows = states.tolist()
        return None if scan(x0.tolist(), rows, u.tolist()) else x_end

    @property
    def native_step_available(self) -> bool:
        """Whether quiet steps of plants with affine events go through the C step."""
        return self._native is not None

    def native_tables(self, plant: Plant) -> tuple[ZohDiscretisation, np.ndarray,
                                                   np.ndarray] | None:
        """(discretisation, event table, [C D]) of the plant's current form, the arrays
        :meth:`advance_quiet`'s native step takes; None when that step does not serve the
        form (no native step, no events, an event without its affine form). For a native
        runner doing the same step itself (cosim.sync.native_zoh)."""
        if self._native is None:
            return None
        disc = self.discretisation(plant)
        specs = plant.events()
        if not specs or self._affine_scan(plant, specs) is None or self._last_table is None:
            return None
        form = plant.linear()
        assert form is not None  # (discretisation checked it)
        return disc, self._last_table, self._outputs_of(plant, form)

    def native_step_for(self, disc: ZohDiscretisation, h_s: float) -> tuple[int, np.ndarray]:
        """(samples, stacked matrices) of the native step over ``h_s`` (s) in the form of
        ``disc``: the ones :meth:`advance_quiet` uses for that interval."""
        step = self._steps.get(h_s) if self._steps_of is disc else None
        return step if step is not None else self._native_step(disc, h_s)

    def _native_step(self, disc: ZohDiscretisation, h_s: float) -> tuple[int, np.ndarray]:
        """(samples, stacked matrices) of an interval of ``h_s`` (s), kept with ``disc``."""
        if self._steps_of is not disc:  # another mode: its own lengths
            self._steps = disc.native_steps.setdefault(self.max_event_samples, {})
            self._steps_of = disc
            step = self._steps.get(h_s)
            if step is not None:
                return step
        if len(self._steps) >= self.cache_size:
            self._steps.clear()  # as many lengths as the LRU keeps
        samples = self._sample_count(disc, h_s)
        step = self._steps[h_s] = (samples, disc.stacked_matrices(h_s, samples))
        return step

    def _sample_count(self, disc: ZohDiscretisation, h_s: float) -> int:
        rate_per_s = disc.fastest_rate_per_s
        if not math.isfinite(rate_per_s):
            return self.max_event_samples
        wanted = math.ceil(h_s * rate_per_s * _SAMPLES_PER_FASTEST_TIME_CONSTANT)
        # Comparisons rather than min/max: this runs at every synchronisation.
        if wanted >= self.max_event_samples:
            return self.max_event_samples
        return wanted if wanted > 1 else 1

    def _affine_scan(self, plant: Plant, specs: tuple[EventSpec, ...]) -> AffineScan | None:
        """The compiled scan of ``specs`` when every one declares its affine form, else None."""
        if specs is self._last_specs:
            return self._last_scan
        scan: AffineScan | None = None
        table: np.ndarray | None = None
        forms = tuple(spec.affine for spec in specs if spec.affine is not None)
        if len(forms) == len(specs):
            directions = tuple(spec.direction for spec in specs)
            key = (*map(id, forms), *directions)
            entry = self._scans.get(key)
            if entry is None:
                n, m = len(plant.states), len(plant.inputs)
                for spec, form in zip(specs, forms, strict=True):
                    if form.C.shape[1] != n or form.D.shape[1] not in (0, m):
                        raise SolverError(
                            f"{type(plant).__name__}: affine event {spec.name!r} has "
                            f"C{form.C.shape} and D{form.D.shape} for {n} states, {m} inputs")
                # The forms stay referenced by the entry, so their ids cannot be reused.
                entry = (forms, compile_affine_scan(forms, directions),
                         event_table(forms, directions, n, m))
                if len(self._scans) >= _EVENT_SETS_KEPT:
                    self._scans.pop(next(iter(self._scans)))
                self._scans[key] = entry
            scan, table = entry[1], entry[2]
        self._last_specs, self._last_scan, self._last_table = specs, scan, table
        return scan

    def _segment(self, plant: Plant, t_a_s: float, x_a: np.ndarray, u: np.ndarray,
                 t1_s: float) -> tuple[float, np.ndarray, EventSpec | None]:
        h_s = t1_s - t_a_s
        if h_s <= 0.0:
            return t1_s, x_a, None
        disc = self._last
        if disc is None or plant.linear() is not self._last_form:
            disc = self.discretisation(plant)
        specs = plant.events()
        if not specs:  # the mode an event switched to may have none
            return t1_s, disc.propagate(x_a, u, h_s), None
        samples = self._sample_count(disc, h_s)
        if samples == 1:
            # The one sample is the end state, which propagate gives with two numpy calls
            # fewer (the same bits: states_along adds x0 in the same way).
            x_end = disc.propagate(x_a, u, h_s)
            states = x_end[None, :]
            rows = [x_end.tolist()]
        else:
            states = disc.states_along(x_a, u, h_s, samples)
            x_end = states[-1]
            rows = states.tolist()
        scan = self._last_scan if specs is self._last_specs else self._affine_scan(plant, specs)
        if scan is not None and not scan(x_a.tolist(), rows, u.tolist()):
            return t1_s, x_end, None
        # A crossing (or events without affine forms): locate it through event_value, which
        # gives the same values the scan saw.
        scanner = EventScanner(plant, u, self.event_time_tolerance_s)
        t_prev_s, g_prev = t_a_s, scanner.values(t_a_s, x_a)
        for k in range(samples):
            t_s = t1_s if k == samples - 1 else t_a_s + h_s * (k + 1) / samples
            g_k = scanner.values(t_s, states[k])
            offset_s = t_prev_s - t_a_s

            def state_at(s: float, offset_s: float = offset_s) -> np.ndarray:
                return disc.state_at(x_a, u, offset_s + s)

            hit = scanner.first_crossing(t_prev_s, g_prev, t_s, states[k], g_k, state_at)
            if hit is not None:
                spec, t_event_s, x_event = hit
                return t_event_s, x_event, spec
            t_prev_s, g_prev = t_s, g_k
        return t1_s, states[-1], None
