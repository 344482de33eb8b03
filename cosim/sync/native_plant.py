"""A linear plant held by the native fast path (``_fastio.c``), for the PlantRunner.

A plant that is linear with no events and no discrete modes (the RC and RLC filters,
a mass-spring-damper) needs nothing per synchronisation but x += M(h) [x; u], with
M(h) = [Φ(h) - I, Γ(h)] for an interval of h cycles, and its outputs C x + D u. The
native module keeps x, u and M per interval length, so a timed peripheral access can
advance the plant without entering Python (:mod:`cosim.sync.fastio`); the runner here
advances the same state through the same C code when Python asks (events, the end of a
run, the trace), so both paths give the same bits. M itself is built by
:class:`ZohDiscretisation` at h = cycles / clock_hz, once per interval length.

``COSIM_FASTIO`` chooses: ``1`` (default) the native plant and peripherals, ``plant`` the
native plant with every access in Python, ``0`` neither (the ZOH solver in Python, and
every exception return in Python too: :mod:`cosim.iss.fast_return`).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cosim.analog.plant import Plant
from cosim.analog.solvers.zoh import ZohSolver
from cosim.analog.solvers.zoh_discretisation import ZohDiscretisation
from cosim.iss.fast_return import FASTIO_ENV_VAR
from cosim.iss.scheduler import CycleScheduler
from cosim.iss.unicorn_calls import check_layouts, native_helper
from cosim.switches import OFF_VALUES, switch_value
from cosim.sync.native_runner import NativeRunner
from cosim.sync.plant_runner import PlantRunner

MAX_STATES, MAX_INPUTS, MAX_OUTPUTS = 16, 8, 16  # as _fastio.c's FIO_MAX_*
NO_DUE = 2**64 - 1  # FastIoState.due_cycle with no conversion ending in C

_PROTOTYPED: set[int] = set()  # the libraries (loaded once each) given their prototypes
_FILL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_uint64, ctypes.POINTER(ctypes.c_double))
_PLAN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_uint32, ctypes.c_uint32, ctypes.c_uint32)


class FastIoState(ctypes.Structure):
    """``fio_state`` of _fastio.c, field for field."""

    _fields_ = (
        ("n", ctypes.c_uint32), ("m", ctypes.c_uint32), ("p", ctypes.c_uint32),
        ("plant_ok", ctypes.c_uint32),
        ("cycles", ctypes.c_uint64), ("syncs", ctypes.c_uint64),
        ("x", ctypes.c_double * MAX_STATES), ("u", ctypes.c_double * MAX_INPUTS),
        ("c", ctypes.c_double * (MAX_OUTPUTS * MAX_STATES)),
        ("d", ctypes.c_double * (MAX_OUTPUTS * MAX_INPUTS)),
        ("fill", ctypes.c_void_p),
        ("uc", ctypes.c_void_p), ("reg_read", ctypes.c_void_p),
        ("clock_cycles", ctypes.c_void_p), ("deadline_cycles", ctypes.c_void_p),
        ("block_address", ctypes.c_void_p), ("block_size", ctypes.c_void_p),
        ("plan", ctypes.c_void_p),
        ("replay_pending", ctypes.c_uint32), ("pending", ctypes.c_uint32),
        ("native_accesses", ctypes.c_uint64), ("python_accesses", ctypes.c_uint64),
        ("sequence_counter", ctypes.c_void_p),
        ("due_cycle", ctypes.c_uint64), ("due_sequence", ctypes.c_uint64),
        ("due_adc", ctypes.c_void_p),
        ("m_slots", ctypes.c_void_p), ("m_storage", ctypes.c_void_p), ("plans", ctypes.c_void_p),
    )


def fastio_mode() -> str:
    """``COSIM_FASTIO``: "all" (default), "plant" or "off"."""
    value = switch_value(FASTIO_ENV_VAR)
    if value in OFF_VALUES:
        return "off"
    if value == "plant":
        return "plant"
    return "all"


def fastio_library() -> ctypes.CDLL | None:
    """The built _fastio library with its prototypes, or None (not built)."""
    library = native_helper(Path(__file__).resolve().parent, "_fastio")
    if library is None:
        return None
    if id(library) not in _PROTOTYPED:
        pointer = ctypes.c_void_p
        library.fio_plant_advance.argtypes = (pointer, ctypes.c_uint64)
        library.fio_plant_advance.restype = ctypes.c_int
        library.fio_plant_output.argtypes = (pointer, ctypes.c_uint32)
        library.fio_plant_output.restype = ctypes.c_double
        library.fio_init.argtypes = (pointer,)
        library.fio_free.argtypes = (pointer,)
        library.fio_dac_free.argtypes = (pointer,)
        library.fio_forget_plans.argtypes = (pointer,)
        library.fio_plan_count.argtypes = (pointer,)
        library.fio_plan_count.restype = ctypes.c_uint32
        library.fio_set_plan.argtypes = (pointer, *(ctypes.c_uint32,) * 7, pointer)
        library.fio_complete_due.argtypes = (pointer,)
        library.fio_adc_free.argtypes = (pointer,)
        _PROTOTYPED.add(id(library))
        check_layouts(library, "_fastio.c", {"fio_sizeof_state": FastIoState})
    return library


def native_plant_eligible(plant: Any, solver: Any) -> bool:
    """Whether the native module can hold ``plant``: ZOH-solved, linear in one fixed form,
    no events, no modes, no on_inputs of its own, small, and its outputs C x + D u."""
    if not isinstance(solver, ZohSolver) or not isinstance(plant, Plant):
        return False
    form = plant.linear()
    if form is None or plant.linear() is not form or plant.events() or plant.mode_attributes:
        return False
    if type(plant).on_inputs is not Plant.on_inputs:
        return False
    n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
    if not (0 < n <= MAX_STATES and m <= MAX_INPUTS and 0 < p <= MAX_OUTPUTS):
        return False
    if form.C.shape != (p, n):
        return False
    # The native outputs are C x + D u: the plant's own output() must agree.
    x = 1.0 + 0.25 * np.arange(n)
    u = 0.5 - 0.125 * np.arange(m)
    expected = form.C @ x + form.D @ u
    return bool(np.allclose(np.asarray(plant.output(0.0, x, u), dtype=float), expected,
                            rtol=1e-12, atol=0.0))


class _Listeners(list[Callable[[int], None]]):
    """``on_commit``: while it is empty, the native peripherals may advance the plant
    themselves (nobody needs to see each synchronisation)."""

    def __init__(self, changed: Callable[[], None]) -> None:
        super().__init__()
        self._changed = changed

    def append(self, listener: Callable[[int], None]) -> None:
        """Add a listener (the native peripherals then leave the plant to Python)."""
        super().append(listener)
        self._changed()

    def remove(self, listener: Callable[[int], None]) -> None:
        """Remove a listener."""
        super().remove(listener)
        self._changed()

    def clear(self) -> None:
        """Remove every listener."""
        super().clear()
        self._changed()


class NativeLinearRunner(NativeRunner):
    """A PlantRunner whose state x, inputs u and time (cycles) live in the native module.

    Same interface and behaviour as PlantRunner for the plants
    :func:`native_plant_eligible` accepts; ``native`` is the shared state the native
    peripherals advance too. A plant that gains events later (a debugger's physics
    watchpoint wraps it) hands the runner back to PlantRunner's Python code for good,
    from the state it had reached.
    """

    def __init__(self, plant: Plant, solver: ZohSolver, clock_hz: int,
                 scheduler: CycleScheduler, *, lookahead_cycles: int,
                 library: ctypes.CDLL) -> None:
        self._lib = library
        self.native = FastIoState(due_cycle=NO_DUE)
        self._pointer = ctypes.addressof(self.native)
        form = plant.linear()
        assert form is not None
        n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
        self._n, self._m, self._p = n, m, p
        self.native.n, self.native.m, self.native.p = n, m, p
        for k, value in enumerate(np.asarray(form.C, dtype=float).ravel()):
            self.native.c[k] = float(value)
        for k, value in enumerate(np.asarray(form.D, dtype=float).reshape(p, m).ravel()):
            self.native.d[k] = float(value)
        self._discretisation = ZohDiscretisation(form, cache_size=solver.cache_size,
                                                 fast_path=solver.fast_path,
                                                 max_condition=solver.max_condition)
        self._clock_hz = clock_hz
        self._fill_error: BaseException | None = None
        self._fill = _FILL(self._fill_matrix)
        self.native.fill = ctypes.cast(self._fill, ctypes.c_void_p).value
        if library.fio_init(self._pointer) != 0:
            raise MemoryError("the native plant's caches could not be allocated")
        self._python: dict[str, Any] | None = None  # the state, once Python holds it
        self._native_plant = plant
        super().__init__(plant, solver, clock_hz, scheduler, lookahead_cycles=lookahead_cycles)
        self.on_commit = _Listeners(self._update_plant_ok)
        self._update_plant_ok()

    def _update_plant_ok(self) -> None:
        # The native peripherals may advance the plant while nobody watches each sync.
        self.native.plant_ok = 0 if self.on_commit or self._python is not None else 1

    def _to_python(self) -> None:
        """Hold the state in Python from now on (PlantRunner's own code runs)."""
        if self._python is not None:
            return
        cycles = int(self.native.cycles)
        self._python = {"state": np.array(self.native.x[: self._n]),
                        "inputs": np.array(self.native.u[: self._m]),
                        "cycles": cycles, "time_s": cycles / self._clock_hz,
                        "syncs": int(self.native.syncs)}
        self._update_plant_ok()

    def __del__(self) -> None:
        library = getattr(self, "_lib", None)
        if library is not None:
            library.fio_free(self._pointer)

    def _fill_matrix(self, delta_cycles: int, out: Any) -> int:
        # Called from C on a cache miss: M at h = delta / clock_hz, rows of n + m.
        try:
            phi_minus_i, gamma = self._discretisation.matrices(delta_cycles / self._clock_hz)
            matrix = np.ascontiguousarray(np.hstack((phi_minus_i, gamma)), dtype=float)
            ctypes.memmove(out, matrix.ctypes.data, matrix.nbytes)
            return 0
        except BaseException as error:  # raised again by the caller
            self._fill_error = error
            return -1

    def _raise_fill_error(self) -> None:
        error, self._fill_error = self._fill_error, None
        raise error if error is not None else RuntimeError("native plant advance failed")

    # --- the state, in the native module ----------------------------------------------

    @property
    def time_s(self) -> float:
        """The committed instant, in seconds (mid-interval at an event, in Python)."""
        if self._python is not None:
            return float(self._python["time_s"])
        return self.native.cycles / self._clock_hz

    @time_s.setter
    def time_s(self, value: float) -> None:
        if self._python is not None:
            self._python["time_s"] = value
        # (natively it is derived from cycles, which reset and advance_to set)

    # --- advancing ------------------------------------------------------------------

    def advance_to(self, cycles: int) -> None:
        """Integrate the plant to the instant of ``cycles`` with the inputs held."""
        if self._python is not None:
            super().advance_to(cycles)
            return
        if cycles <= self.native.cycles:
            return
        if self._lib.fio_plant_advance(self._pointer, cycles) != 0:
            self._raise_fill_error()
        self._output_values = None
        for listener in self.on_commit:
            listener(cycles)

    def output_values(self) -> list[float]:
        """Every plant output at the committed instant (C x + D u, as the native path)."""
        if self._python is not None:
            return super().output_values()
        values = self._output_values
        if values is None:
            output = self._lib.fio_plant_output
            values = [output(self._pointer, k) for k in range(self._p)]
            self._output_values = values
        return values

    def set_input(self, index: int, value: float, cycles: int) -> None:
        """Change input ``index`` at ``cycles`` (after advancing to that instant)."""
        if self._python is not None:
            super().set_input(index, value, cycles)
            return
        self.advance_to(cycles)
        if self.native.u[index] == value:
            return
        self.native.u[index] = value
        self._output_values = None


def make_runner(plant: Any, solver: Any, clock_hz: int, scheduler: CycleScheduler, *,
                lookahead_cycles: int) -> PlantRunner:
    """A NativeLinearRunner when the plant qualifies, the native module is built and
    ``COSIM_FASTIO`` allows it; else a NativeZohRunner when that qualifies
    (:mod:`cosim.sync.native_zoh`); else a PlantRunner."""
    library = fastio_library() if fastio_mode() != "off" else None
    if library is not None and native_plant_eligible(plant, solver):
        return NativeLinearRunner(plant, solver, clock_hz, scheduler,
                                  lookahead_cycles=lookahead_cycles, library=library)
    from cosim.sync.native_zoh import make_zoh_runner  # (it imports this module)

    zoh = make_zoh_runner(plant, solver, clock_hz, scheduler, lookahead_cycles=lookahead_cycles)
    if zoh is not None:
        return zoh
    return PlantRunner(plant, solver, clock_hz, scheduler, lookahead_cycles=lookahead_cycles)
