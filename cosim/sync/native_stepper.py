"""The hybrid stepper held natively (``_fastgpio.c``), for the PlantRunner.

A stepper on the adaptive solver's DOPRI5 with its native kernel spends most of a
synchronisation in the Python around one C call: the runner, the solver's chain and step
hint, the event loop, the mode change of on_event, the kernel look-up. Here the whole of
``advance_to`` and ``set_input`` is one C call on the same DOPRI5 code, with the same
sequence of integrations, events and mode changes, so the states, events and outputs
have the bits of the Python runner; the native GPIO path (:mod:`cosim.sync.fastgpio`)
calls the same C code when a pin write changes the bridge inputs. What C did waits in its
logs (located events, the commits that listeners want to see) until Python looks.

``COSIM_FASTGPIO`` chooses: ``1`` (default) the native stepper and GPIO output writes,
``plant`` the native stepper with every access in Python, ``0`` neither (PlantRunner and
the adaptive solver, the reference). The Python path is also taken when the library was
not built, the DOPRI5 is not native (``COSIM_NATIVE_PLANT=0``) or the solver is not the
default adaptive DOPRI5. A plant that gains events later (a physics watchpoint wraps it)
or an event wired to the firmware hands the runner to PlantRunner's code for good.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from cosim.analog import native as native_dopri
from cosim.analog.models.stepper_motor import StepperMotor
from cosim.analog.solvers.adaptive import AdaptiveSolver
from cosim.analog.solvers.base import SolverError
from cosim.analog.solvers.dopri import Dopri5
from cosim.iss.scheduler import CycleScheduler
from cosim.iss.unicorn_calls import check_layouts, native_helper
from cosim.switches import OFF_VALUES, switch_value
from cosim.sync.native_plant import _Listeners
from cosim.sync.native_runner import NativeRunner
from cosim.sync.plant_runner import PlantEventRecord

ENV_VAR = "COSIM_FASTGPIO"
STATES, OUTPUTS = 4, 6  # as _fastgpio.c's FG_STATES, FG_OUTPUTS
NEED_HINT, FAILED, NO_MEMORY, CHATTER = 1, -1, -2, -3

_u64, _i32, _f64, _ptr = ctypes.c_uint64, ctypes.c_int32, ctypes.c_double, ctypes.c_void_p
_PROTOTYPED: set[int] = set()


class StepperState(ctypes.Structure):
    """``fg_plant`` of _fastgpio.c, field for field."""

    _fields_ = (
        ("cycles", _u64), ("syncs", _u64), ("clock_hz", _f64), ("time_s", _f64),
        ("x", _f64 * STATES), ("u", _f64 * STATES),
        ("direction", _i32), ("hint_valid", _i32), ("hint_h", _f64), ("hint_t", _f64),
        ("n", _f64), ("k", _f64), ("r", _f64), ("inv_l", _f64), ("detent", _f64),
        ("inv_j", _f64), ("viscous", _f64), ("friction", _f64), ("drive_V", _f64),
        ("n_events", _i32), ("log_samples", _i32),
        ("rtol", _f64), ("max_step", _f64), ("event_tolerance_s", _f64),
        ("atol", _f64 * STATES), ("tableau", _ptr),
        ("event_cycles", ctypes.POINTER(_u64)), ("event_times", ctypes.POINTER(_f64)),
        ("event_index", ctypes.POINTER(_i32)), ("event_len", _u64), ("event_cap", _u64),
        ("sample_cycles", ctypes.POINTER(_u64)), ("sample_values", ctypes.POINTER(_f64)),
        ("sample_len", _u64), ("sample_cap", _u64), ("failed_t", _f64),
    )


def fastgpio_mode() -> str:
    """``COSIM_FASTGPIO``: "all" (default), "plant" or "off"."""
    value = switch_value(ENV_VAR)
    if value in OFF_VALUES:
        return "off"
    return "plant" if value == "plant" else "all"


def fastgpio_library() -> ctypes.CDLL | None:
    """The built _fastgpio library with its prototypes, or None (not built)."""
    library = native_helper(Path(__file__).resolve().parent, "_fastgpio")
    if library is None:
        return None
    if id(library) not in _PROTOTYPED:
        pointer = ctypes.c_void_p
        library.fg_advance.argtypes = (pointer, ctypes.c_uint64)
        library.fg_advance.restype = ctypes.c_int
        library.fg_set_input.argtypes = (pointer, ctypes.c_uint32, ctypes.c_double,
                                         ctypes.c_uint64)
        library.fg_set_input.restype = ctypes.c_int
        library.fg_outputs.argtypes = (pointer, pointer)
        for name in ("fg_plant_free", "fg_port_free", "fg_cpu_init", "fg_cpu_free",
                     "fg_forget_plans"):
            getattr(library, name).argtypes = (pointer,)
        library.fg_set_plan.argtypes = (pointer, *(ctypes.c_uint32,) * 7, pointer)
        _PROTOTYPED.add(id(library))
        check_layouts(library, "_fastgpio.c", {"fg_sizeof_plant": StepperState})
    return library


def native_stepper_eligible(plant: Any, solver: Any) -> bool:
    """Whether ``plant`` and ``solver`` are the stepper on the native adaptive DOPRI5 that
    the C runner repeats: the model class itself, DOPRI5 continuing between calls, the
    native kernel available and allowed."""
    return (type(plant) is StepperMotor and isinstance(solver, AdaptiveSolver)
            and solver.method == "DOPRI5" and solver.continue_between_calls
            and solver.native is not False and native_dopri.available()
            and len(plant.events()) in (0, 2))


class NativeStepperRunner(NativeRunner):
    """A PlantRunner whose stepper state, inputs, mode and time live in ``_fastgpio.c``.

    Same interface and behaviour as PlantRunner on the adaptive DOPRI5; ``native`` is the
    state record the native GPIO path advances too. Listeners of ``on_commit`` see every
    commit at its cycle: C logs the outputs of each and :meth:`flush_native` hands them
    out (``output_values`` gives the logged outputs meanwhile).
    """

    def __init__(self, plant: StepperMotor, solver: AdaptiveSolver, clock_hz: int,
                 scheduler: CycleScheduler, *, lookahead_cycles: int,
                 library: ctypes.CDLL) -> None:
        self._lib = library
        state = self.native = StepperState()
        self._pointer = ctypes.addressof(state)
        state.clock_hz = float(clock_hz)
        state.n, state.k, state.r = plant._n, plant._k, plant._r
        state.inv_l, state.detent, state.inv_j = plant._inv_l, plant._detent, plant._inv_j
        state.viscous, state.friction = plant._viscous, plant._friction
        bridge = plant.bridge
        state.drive_V = max(0.0, bridge.supply_V - bridge.saturation_drop_V)
        state.n_events = len(plant.events())
        rtol, atol = solver.tolerances(plant)
        tolerances = [float(atol)] * STATES if isinstance(atol, float | int) \
            else [float(a) for a in atol]
        state.rtol, state.atol[:] = float(rtol), tolerances
        state.max_step = float(solver.max_step_s)
        state.event_tolerance_s = float(solver.event_time_tolerance_s)
        self._tableau = native_dopri._tableau()
        state.tableau = ctypes.addressof(self._tableau)
        self._event_names = [spec.name for spec in plant.events()]
        self._outputs = (ctypes.c_double * OUTPUTS)()
        self._python: dict[str, Any] | None = None  # the state, once Python holds it
        self._native_plant = plant
        self._n = self._m = STATES
        self._native_solver = solver
        self._events_list: list[PlantEventRecord] = []
        self._folding: list[float] | None = None
        super().__init__(plant, solver, clock_hz, scheduler, lookahead_cycles=lookahead_cycles)
        self.on_commit = _Listeners(self._update_logging)
        self.ports: list[Any] = []  # native GPIO ports told when Python takes over

    def __del__(self) -> None:
        library = getattr(self, "_lib", None)
        if library is not None:
            library.fg_plant_free(self._pointer)

    @property
    def is_native(self) -> bool:
        """Whether C holds the plant (else PlantRunner's Python code does, for good)."""
        return self._python is None

    def _update_logging(self) -> None:
        self.flush_native()
        self.native.log_samples = 1 if self.on_commit else 0
        for port in self.ports:
            port.update_native()

    def _to_python(self) -> None:
        """Hold the state in Python from now on, where C left it."""
        if self._python is not None:
            return
        self.flush_native()
        self._fold_events()
        state = self.native
        cycles = int(state.cycles)
        self._python = {"state": np.array(state.x[:STATES]), "inputs": np.array(state.u[:STATES]),
                        "cycles": cycles, "time_s": float(state.time_s),
                        "syncs": int(state.syncs), "events": self._events_list}
        self._native_plant.direction = int(state.direction)
        solver = self.solver
        solver._chain = None   # the next integration starts afresh, with the C step hint
        solver._step_hint = (self._native_plant, float(state.hint_h), float(state.hint_t)) \
            if state.hint_valid else None
        for port in self.ports:
            port.update_native()

    def reset(self) -> None:
        """Initial state and modes, inputs zero, time zero."""
        if self._python is not None:
            super().reset()
            return
        state = self.native
        state.sample_len = state.event_len = 0
        self._events_list = []
        plant = self.plant
        plant.restore(self._initial_snapshot)
        x = np.asarray(plant.initial_state(), dtype=float)
        inputs = np.zeros(STATES)
        x = np.asarray(plant.on_inputs(0.0, x, inputs), dtype=float)
        state.x[:] = x.tolist()
        state.u[:] = inputs.tolist()
        state.cycles = state.syncs = 0
        state.time_s = 0.0
        state.direction = int(plant.direction)
        state.hint_valid = 0   # a start after a reset takes no hint, as in Python
        self._output_values = None
        self._folding = None

    # --- the state, in the native module ------------------------------------------------

    def _held(self, name: str) -> Any:
        assert self._python is not None
        return self._python[name]

    @property
    def events(self) -> list[PlantEventRecord]:
        """The located plant events so far."""
        if self._python is not None:
            held: list[PlantEventRecord] = self._python["events"]
            return held
        self._fold_events()
        return self._events_list

    @events.setter
    def events(self, value: list[PlantEventRecord]) -> None:
        if self._python is not None:
            self._python["events"] = value
        else:
            self.native.event_len = 0
            self._events_list = value

    # --- what C did, folded in ----------------------------------------------------------

    def _fold_events(self) -> None:
        state = self.native
        count = int(state.event_len)
        if count:
            names = self._event_names
            cycles, times, index = state.event_cycles, state.event_times, state.event_index
            self._events_list.extend(PlantEventRecord(int(cycles[k]), float(times[k]),
                                                      names[index[k]]) for k in range(count))
            state.event_len = 0

    def flush_native(self) -> None:
        """Hand the logged commits to the listeners and give the plant object its present
        mode (the located events are folded in when ``events`` is read)."""
        if self._python is not None:
            return
        state = self.native
        self._native_plant.direction = int(state.direction)
        count = int(state.sample_len)
        if not count:
            return
        state.sample_len = 0
        listeners = list(self.on_commit)
        cycles, values = state.sample_cycles, state.sample_values
        if not listeners:
            return
        block = values[:count * OUTPUTS]
        ticks = cycles[:count]
        owner = getattr(listeners[0], "__self__", None)
        bulk = getattr(owner, "record_plant_block", None)
        if len(listeners) == 1 and bulk is not None and \
                getattr(listeners[0], "__func__", None) is getattr(type(owner), "_record_plant",
                                                                  None):
            bulk(ticks, block, OUTPUTS)   # the trace recorder alone: one call per channel
            return
        try:
            for k in range(count):
                self._folding = block[k * OUTPUTS:(k + 1) * OUTPUTS]
                for listener in listeners:
                    listener(ticks[k])
        finally:
            self._folding = None

    # --- advancing ------------------------------------------------------------------

    def _raise(self, status: int) -> None:
        if status == FAILED:
            raise SolverError(f"DOPRI5 failed on {type(self.plant).__name__} at "
                              f"t={float(self.native.failed_t)!r} s: Required step size is "
                              "less than spacing between numbers.")
        if status == CHATTER:
            raise SolverError(f"{type(self.plant).__name__}: events without end before "
                              f"{self.native.cycles} cycles; the event functions may chatter")
        raise MemoryError("the native stepper's logs could not grow")

    def _give_hint(self, cycles: int) -> None:
        """The adaptive solver's first step for a fresh start here (Dopri5's estimate)."""
        state, plant = self.native, self._native_plant
        plant.direction = int(state.direction)
        u = np.array(state.u[:STATES])
        x = np.array(state.x[:STATES])
        rtol, atol = self.solver.tolerances(plant)
        estimate = Dopri5(plant.derivatives_held(u), float(state.time_s), x,
                          cycles / self.clock_hz, rtol=rtol, atol=atol,
                          max_step=self.solver.max_step_s).h_abs
        state.hint_h, state.hint_t, state.hint_valid = estimate, float(state.time_s), 1

    def advance_to(self, cycles: int) -> None:
        """Integrate the plant to the instant of ``cycles`` with the inputs held."""
        if self._python is not None:
            super().advance_to(cycles)
            return
        if cycles <= self.native.cycles:
            return
        status = self._lib.fg_advance(self._pointer, cycles)
        if status == NEED_HINT:
            self._give_hint(cycles)
            status = self._lib.fg_advance(self._pointer, cycles)
        if status != 0:
            self._raise(status)
        self._output_values = None
        self.flush_native()

    def output_values(self) -> list[float]:
        """Every plant output at the committed instant (while listeners are handed a
        logged commit: at that commit)."""
        folding = self._folding
        if folding is not None:
            return folding
        if self._python is not None:
            return super().output_values()
        values = self._output_values
        if values is None:
            self._lib.fg_outputs(self._pointer, self._outputs)
            values = self._output_values = self._outputs[:]
        return values

    def set_input(self, index: int, value: float, cycles: int) -> None:
        """Change input ``index`` at ``cycles`` (after advancing to that instant)."""
        if self._python is not None:
            super().set_input(index, value, cycles)
            return
        self.advance_to(cycles)
        if self.native.u[index] == value:
            return
        self._lib.fg_set_input(self._pointer, index, value, cycles)
        self._output_values = None
        self._native_plant.direction = int(self.native.direction)

    def schedule_lookahead(self, now_cycles: int) -> None:
        """Nothing to look for while C holds the plant (no event is wired)."""
        if self._python is not None:
            super().schedule_lookahead(now_cycles)


def make_stepper_runner(plant: Any, solver: Any, clock_hz: int, scheduler: CycleScheduler, *,
                        lookahead_cycles: int) -> NativeStepperRunner | None:
    """A NativeStepperRunner when the plant qualifies, the library is built and
    ``COSIM_FASTGPIO`` allows it; else None."""
    if fastgpio_mode() == "off" or not native_stepper_eligible(plant, solver):
        return None
    library = fastgpio_library()
    if library is None:
        return None
    return NativeStepperRunner(plant, solver, clock_hz, scheduler,
                               lookahead_cycles=lookahead_cycles, library=library)
