"""A piecewise-linear plant held natively (``_zohturn.c``), for the PlantRunner.

A plant the ZOH solver integrates exactly, whose modes are linear forms switched by
affine events (the disk actuator's amplifier), spends a quiet synchronisation in the
Python around one C call: the runner, the solver's look-ups, the ports. Here the state,
inputs and time live in a C record, and a quiet ``advance_to`` or ``set_input`` is one C
call on the same ``zoh_step`` code and arrays as ``ZohSolver.advance_quiet``'s native
quick path, so the states and outputs have its bits; the native servo mark and DAC write
(:mod:`cosim.sync.native_turn`) call the same C code from inside a run. Whatever is not
quiet (a crossing, located by Python from the same start; a mode the native step cannot
serve) is PlantRunner's own code, on the same state. The commits a trace recorder wants
are logged in C until Python looks (:meth:`NativeZohRunner.flush_native`, a settler of
the trace).

``COSIM_NATIVE_TURN`` chooses: ``1`` (default) this runner with the native mark and DAC
write, ``plant`` this runner alone, ``0`` neither (PlantRunner, the reference). A plant
given events to a sink, another plant (a physics watchpoint wraps it) or another solver
hands the runner to PlantRunner's code for good.
"""

from __future__ import annotations

import ctypes
import threading
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cosim.analog.plant import Plant
from cosim.analog.solvers.zoh import ZohSolver
from cosim.analog.solvers.zoh_native import MAX_INPUTS, MAX_STATES
from cosim.iss.fast_return import fast_paths_enabled
from cosim.iss.scheduler import CycleScheduler
from cosim.iss.unicorn_calls import check_layouts, native_helper
from cosim.switches import OFF_VALUES, switch_value
from cosim.sync.native_plant import _Listeners
from cosim.sync.native_runner import NativeRunner

ENV_VAR = "COSIM_NATIVE_TURN"
MAX_OUTPUTS = 64  # as zoh_step.h's ZS_MAX_OUTPUTS
STEP_SLOTS = 512  # as _zohturn.c's ZT_STEP_SLOTS
LOG_COMMITS = 4096  # commits logged before C hands the next one to Python

_u32, _u64, _i64, _f64, _ptr = (ctypes.c_uint32, ctypes.c_uint64, ctypes.c_int64,
                                ctypes.c_double, ctypes.c_void_p)
_FILL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_uint32, ctypes.c_double)
_PROTOTYPED: set[int] = set()


class _Step(ctypes.Structure):
    _fields_ = (("h_bits", _u64), ("samples", _u64), ("stacked", _ptr))


class ZohTurnSteps(ctypes.Structure):
    """``zt_steps`` of _zohturn.c: a discretisation's steps by interval length."""

    _fields_ = (("step_count", _u64), ("steps", _Step * STEP_SLOTS))


class ZohTurnMode(ctypes.Structure):
    """``zt_mode`` of _zohturn.c: one linear form's event table, [C D] and steps."""

    _fields_ = (
        ("table", _ptr), ("cd", _ptr), ("table_len", _i64),
        ("usable", _u32), ("index", _u32), ("steps", _ptr),
    )


# (discretisation, max event samples) -> its C steps and the arrays they point into: a
# function of the interval alone, so kept across runs (a testbench run builds a new
# runner, and a long seek meets about 70 interval lengths).
_step_tables: weakref.WeakKeyDictionary[Any, dict[int, tuple[ZohTurnSteps, list[Any]]]] = \
    weakref.WeakKeyDictionary()


# Held while a table is written: runs in several threads share the tables (their C
# readers never take this lock; see zt_set_step).
_step_tables_lock = threading.Lock()


def _steps_of(disc: Any, max_event_samples: int) -> tuple[ZohTurnSteps, list[Any]]:
    with _step_tables_lock:
        by_samples = _step_tables.setdefault(disc, {})
        entry = by_samples.get(max_event_samples)
        if entry is None:
            entry = by_samples[max_event_samples] = (ZohTurnSteps(), [])
        return entry


class ZohTurnPlant(ctypes.Structure):
    """``zt_plant`` of _zohturn.c, field for field."""

    _fields_ = (
        ("n", _u32), ("m", _u32), ("p", _u32), ("ok", _u32),
        ("cycles", _u64), ("syncs", _u64), ("clock_hz", _f64), ("time_s", _f64),
        ("x", _f64 * MAX_STATES), ("u", _f64 * MAX_INPUTS), ("y", _f64 * MAX_OUTPUTS),
        ("y_valid", _u32), ("log_on", _u32),
        ("mode", _ptr), ("fill", _ptr),
        ("log_cycles", ctypes.POINTER(_u64)), ("log_values", ctypes.POINTER(_f64)),
        ("log_len", _u64), ("log_cap", _u64), ("native_syncs", _u64),
    )


def turn_mode() -> str:
    """``COSIM_NATIVE_TURN``: "all" (default), "plant" or "off" (also with every fast
    path off, ``COSIM_FASTIO=0``)."""
    value = switch_value(ENV_VAR)
    if value in OFF_VALUES or not fast_paths_enabled():
        return "off"
    return "plant" if value == "plant" else "all"


def turn_library() -> ctypes.CDLL | None:
    """The built _zohturn library with its prototypes, or None (not built)."""
    library = native_helper(Path(__file__).resolve().parent, "_zohturn")
    if library is None:
        return None
    if id(library) not in _PROTOTYPED:
        library.zt_advance.argtypes = (_ptr, _u64)
        library.zt_advance.restype = ctypes.c_int
        library.zt_set_input.argtypes = (_ptr, _u32, _f64, _u64)
        library.zt_set_input.restype = ctypes.c_int
        library.zt_set_step.argtypes = (_ptr, _f64, _u64, _ptr)
        library.zt_set_step.restype = ctypes.c_int
        _PROTOTYPED.add(id(library))
        check_layouts(library, "_zohturn.c", {"zt_sizeof_plant": ZohTurnPlant,
                                              "zt_sizeof_mode": ZohTurnMode,
                                              "zt_sizeof_steps": ZohTurnSteps})
    return library


def native_zoh_eligible(plant: Any, solver: Any) -> bool:
    """Whether this runner can hold ``plant``: ZOH-solved with the native quiet step,
    every mode's outputs linear and its events affine (checked per mode as it comes), no
    on_inputs of its own, within the C sizes."""
    if not isinstance(solver, ZohSolver) or not isinstance(plant, Plant):
        return False
    if not solver.native_step_available or not plant.outputs_linear:
        return False
    if type(plant).on_inputs is not Plant.on_inputs or plant.linear() is None:
        return False
    n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
    return 0 < n <= MAX_STATES and m <= MAX_INPUTS and 0 < p <= MAX_OUTPUTS


class _FoldingListeners(_Listeners):
    """``on_commit``: the commits C logged for the listeners there are recorded before
    the list changes."""

    def __init__(self, before: Callable[[], None], changed: Callable[[], None]) -> None:
        super().__init__(changed)
        self._before = before

    def append(self, listener: Callable[[int], None]) -> None:
        """Add a listener."""
        self._before()
        super().append(listener)

    def remove(self, listener: Callable[[int], None]) -> None:
        """Remove a listener."""
        self._before()
        super().remove(listener)

    def clear(self) -> None:
        """Remove every listener."""
        self._before()
        super().clear()


class NativeZohRunner(NativeRunner):
    """A PlantRunner whose state, inputs and time live in ``native`` (a ZohTurnPlant).

    Same interface and results as PlantRunner for the plants :func:`native_zoh_eligible`
    accepts; PlantRunner's own code runs whatever C hands back (crossings), on the same
    state, and then the mode it left is handed to C."""

    def __init__(self, plant: Plant, solver: ZohSolver, clock_hz: int,
                 scheduler: CycleScheduler, *, lookahead_cycles: int,
                 library: ctypes.CDLL) -> None:
        self._lib = library
        self.native = native = ZohTurnPlant()
        self._pointer = ctypes.addressof(native)
        self._advance = library.zt_advance
        self._set_input = library.zt_set_input
        n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
        self._n, self._m, self._p = n, m, p
        native.n, native.m, native.p = n, m, p
        native.clock_hz = float(clock_hz)
        self._log_cycles = (_u64 * LOG_COMMITS)()
        self._log_values = (_f64 * (LOG_COMMITS * p))()
        native.log_cycles = ctypes.cast(self._log_cycles, ctypes.POINTER(_u64))
        native.log_values = ctypes.cast(self._log_values, ctypes.POINTER(_f64))
        native.log_cap = LOG_COMMITS
        # id(form) -> (form, events, mode record, discretisation, arrays C points into)
        self._modes: dict[int, tuple[Any, ...]] = {}
        self._mode_list: list[tuple[Any, ...]] = []
        self._fill_callback = _FILL(self._fill)
        native.fill = ctypes.cast(self._fill_callback, ctypes.c_void_p).value
        self._python: dict[str, Any] | None = None  # the state, once Python holds it
        self._native_plant = plant
        self._native_solver = solver
        super().__init__(plant, solver, clock_hz, scheduler, lookahead_cycles=lookahead_cycles)
        self.on_commit = _FoldingListeners(self.flush_native, self._update_ok)
        self._update_ok()

    @property
    def is_native(self) -> bool:
        """Whether C may advance the plant (else PlantRunner's code does, for good)."""
        return self._python is None

    def _update_ok(self) -> None:
        listeners = self.on_commit
        self.native.log_on = 1 if listeners else 0
        self.native.ok = int(self._python is None and (not listeners or (
            len(listeners) == 1 and self._bulk_recorder() is not None)))

    def _bulk_recorder(self) -> Any:
        """The trace recorder's block record when it is the one listener, else None."""
        listeners = self.on_commit
        if len(listeners) != 1:
            return None
        owner = getattr(listeners[0], "__self__", None)
        bulk = getattr(owner, "record_plant_block", None)
        if bulk is None or getattr(listeners[0], "__func__", None) is not getattr(
                type(owner), "_record_plant", None):
            return None
        return bulk

    def flush_native(self) -> None:
        """Record the commits C logged into the trace (in order, before any later one)."""
        native = self.native
        count = native.log_len
        if not count:
            return
        native.log_len = 0
        p = self._p
        ticks = self._log_cycles[:count]
        values = self._log_values[:count * p]
        bulk = self._bulk_recorder()
        if bulk is not None:
            bulk(ticks, values, p)
            return
        # (The listeners changed while C logged: _FoldingListeners folds before that.)
        raise RuntimeError("native plant commits logged without their recorder")

    def _to_python(self) -> None:
        """Hold the state in Python from now on, where C left it."""
        if self._python is not None:
            return
        self.flush_native()
        native = self.native
        self._python = {"state": np.array(native.x[: self._n]),
                        "inputs": np.array(native.u[: self._m]),
                        "cycles": int(native.cycles), "time_s": float(native.time_s),
                        "syncs": int(native.syncs),
                        "outputs": list(native.y[: self._p]) if native.y_valid else None}
        native.ok = 0

    def reset(self) -> None:
        """Initial state and modes, inputs zero, time zero."""
        self.native.log_len = 0
        super().reset()
        if self._python is None:
            self._select_mode()

    # --- the state, in the native record ------------------------------------------------

    @property
    def _output_values(self) -> list[float] | None:
        """The outputs at the committed instant once computed, else None."""
        python = getattr(self, "_python", None)
        if python is not None:
            held: list[float] | None = python["outputs"]
            return held
        native = self.native
        return native.y[: self._p] if native.y_valid else None

    @_output_values.setter
    def _output_values(self, values: list[float] | None) -> None:
        python = getattr(self, "_python", None)
        if python is not None:
            python["outputs"] = values
            return
        native = self.native
        if values is None:
            native.y_valid = 0
        else:
            native.y[: self._p] = values
            native.y_valid = 1

    # --- the modes ------------------------------------------------------------------

    def _select_mode(self) -> None:
        """Hand C the tables of the plant's current linear form (after Python moved it)."""
        plant = self._plant
        form, specs = plant.linear(), plant.events()
        entry = self._modes.get(id(form))
        if entry is None or entry[0] is not form or entry[1] is not specs:
            mode = ZohTurnMode(index=len(self._mode_list))
            tables = self._solver.native_tables(plant)
            kept: list[Any] = []
            disc = None
            if tables is not None:
                disc, table, matrix = tables
                if matrix.shape[0] == self._p:
                    steps = _steps_of(disc, self._solver.max_event_samples)
                    kept += [table, matrix, steps]
                    mode.table, mode.cd = table.ctypes.data, matrix.ctypes.data
                    mode.table_len = table.shape[0]
                    mode.steps = ctypes.addressof(steps[0])
                    mode.usable = 1
            entry = (form, specs, mode, disc, kept)
            self._modes[id(form)] = entry
            self._mode_list.append(entry)
        self.native.mode = ctypes.addressof(entry[2])

    def _fill(self, index: int, h_s: float) -> int:
        # Called from C for an interval length its mode has no step of.
        try:
            _form, _specs, _mode, disc, kept = self._mode_list[index]
            samples, stacked = self._solver.native_step_for(disc, h_s)
            stacked = np.ascontiguousarray(stacked, dtype=float)
            steps, arrays = kept[2]
            with _step_tables_lock:
                if self._lib.zt_set_step(ctypes.addressof(steps), h_s, samples,
                                         stacked.ctypes.data) != 0:
                    return -1  # (the table is full: this length syncs in Python)
                arrays.append(stacked)  # C points into it from now on
            return 0
        except BaseException:  # Python's path then meets the error itself
            return -1

    # --- advancing ------------------------------------------------------------------

    def advance_to(self, cycles: int) -> None:
        """Integrate the plant to the instant of ``cycles`` with the inputs held."""
        if self._python is None:
            if cycles <= self.native.cycles:
                return
            if self._advance(self._pointer, cycles) == 0:
                return
            self.flush_native()
            super().advance_to(cycles)
            if self._python is None:
                self._select_mode()
            return
        super().advance_to(cycles)

    def set_input(self, index: int, value: float, cycles: int) -> None:
        """Change input ``index`` at ``cycles`` (after advancing to that instant)."""
        if self._python is not None:
            super().set_input(index, value, cycles)
            return
        if self._set_input(self._pointer, index, value, cycles) == 0:
            return
        self.advance_to(cycles)
        native = self.native
        if native.u[index] == value:
            return
        native.u[index] = value
        native.y_valid = 0
        # (No on_inputs of its own, no event sinks and so no lookahead: eligibility.)


def make_zoh_runner(plant: Any, solver: Any, clock_hz: int, scheduler: CycleScheduler, *,
                    lookahead_cycles: int) -> NativeZohRunner | None:
    """A NativeZohRunner when the plant qualifies, the library is built and
    ``COSIM_NATIVE_TURN`` allows it; else None."""
    if turn_mode() == "off" or not native_zoh_eligible(plant, solver):
        return None
    library = turn_library()
    if library is None:
        return None
    return NativeZohRunner(plant, solver, clock_hz, scheduler,
                           lookahead_cycles=lookahead_cycles, library=library)
