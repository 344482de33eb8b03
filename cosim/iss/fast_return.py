"""The common exception return in C, inside Unicorn's interrupt hook (``_fastreturn.c``).

A handler's return costs a Python hook call per interrupt: the return itself (pop the
frame, charge the cycles, settle the branch's penalty) is already native (_frames.c),
but the hook, the checks and the bookkeeping around it are Python. When nothing is
pending (no tail-chain), no debugger is attached, sleep-on-exit is off and the run has no
exact stop planned, the C hook does the return as :meth:`Cpu._return_in_hook` would (a
taken-branch penalty it settles goes to the clock's profile while profiling) and returns
to Unicorn. The exception it took off the active list waits in the record until
:meth:`FastReturn.flush` applies it, which every Python callback and the end of each run
do first. Anything else calls the
Python hook, unchanged. ``COSIM_CLOCK=python`` keeps every return in Python.

The record's log (``_fastreturn.h``) also takes the entries the native wake
(:mod:`cosim.iss.native_wake`) makes, so that :meth:`FastReturn.flush` applies entries and
returns in the order they happened.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

from unicorn import arm_const as arm
from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.system.exception_state import ExceptionState
from cosim.iss.timing.clock import ClockState
from cosim.iss.unicorn_calls import address_of, check_layouts, engine_handle, native_helper
from cosim.switches import switch_on

MAX_RETURNED = 256  # as _fastreturn.h's FAST_MAX_RETURNED
ENTERED = 0x80000000  # a log item that is an entry (the native wake's), not a return
# "0" keeps every native fast path off: this hook, and cosim.sync's plant and peripherals.
FASTIO_ENV_VAR = "COSIM_FASTIO"
_PYTHON_HOOK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_uint32, ctypes.c_void_p)


class FastReturnState(ctypes.Structure):
    """``fast_return`` of _fastreturn.c, field for field."""

    _fields_ = (
        ("uc", ctypes.c_void_p), ("reg_read", ctypes.c_void_p),
        ("fr_return", ctypes.c_void_p), ("frame_config", ctypes.c_void_p),
        ("python", ctypes.c_void_p), ("clock_cycles", ctypes.c_void_p),
        ("pending_penalty", ctypes.c_void_p), ("fallthrough_address", ctypes.c_void_p),
        ("stop_flags", ctypes.c_void_p),
        ("pc_id", ctypes.c_int32), ("xpsr_id", ctypes.c_int32),
        ("enabled", ctypes.c_uint32), ("nothing_pending", ctypes.c_uint32),
        ("active_count", ctypes.c_uint32), ("return_cycles", ctypes.c_uint32),
        ("valid_count", ctypes.c_uint32), ("valid_returns", ctypes.c_uint32 * 8),
        ("returned_count", ctypes.c_uint32), ("returned", ctypes.c_uint32 * MAX_RETURNED),
        ("frame_out", ctypes.c_uint32), ("reserved", ctypes.c_uint32),
        ("served", ctypes.c_uint64),
        ("returned_cycles", ctypes.c_uint64 * MAX_RETURNED),
        ("pending_profile", ctypes.c_void_p),
        ("profiling", ctypes.c_uint32), ("entry_cycles", ctypes.c_uint32),
        ("folded_cycles", ctypes.c_uint64),
    )


def fast_return_library() -> ctypes.CDLL | None:
    """The built _fastreturn library, or None."""
    library = native_helper(Path(__file__).resolve().parent, "_fastreturn")
    if library is not None:
        check_layouts(library, "_fastreturn.c", {"fast_return_sizeof": FastReturnState})
    return library


class FastReturn:
    """The native interrupt hook of one CPU and its Python side."""

    def __init__(self, cpu: Any, library: ctypes.CDLL, frames: Any) -> None:
        self._cpu = cpu
        self._library = library
        engine = cpu.engine
        self._exceptions = engine.state
        self._clock, self._control = cpu.clock, cpu.scs.control
        state = self.state = FastReturnState()
        clock_state = cpu.clock.state
        base = ctypes.addressof(clock_state)
        state.uc = engine_handle(cpu.uc).value
        state.reg_read = address_of(uclib.uc_reg_read)
        state.fr_return = ctypes.cast(frames.fr_return, ctypes.c_void_p).value
        state.frame_config = engine.native_frame_config_address()
        state.clock_cycles = base + ClockState.cycles.offset
        state.pending_penalty = base + ClockState.pending_penalty.offset
        state.fallthrough_address = base + ClockState.fallthrough_address.offset
        state.stop_flags = base + ClockState.stop_flags.offset
        state.pending_profile = base + ClockState.pending_profile.offset
        state.pc_id, state.xpsr_id = arm.UC_ARM_REG_PC, arm.UC_ARM_REG_XPSR
        state.return_cycles = engine.costs.return_cycles
        valid = sorted(engine.valid_returns())
        state.valid_count = len(valid)
        state.valid_returns[: len(valid)] = valid
        self._python_hook = _PYTHON_HOOK(self._on_python_interrupt)
        state.python = ctypes.cast(self._python_hook, ctypes.c_void_p).value
        self._kept = (clock_state, engine)  # what the record points into stays alive
        engine.state.native_pending_flag = state  # every pend clears nothing_pending
        self.hook = ctypes.cast(library.fast_interrupt_hook, ctypes.c_void_p)

    def _on_python_interrupt(self, _uc: object, number: int, _user: object) -> None:
        # The Python hook, through RawCallbacks' guard: its state current before it runs.
        self.flush()
        self._cpu.callbacks.guarded_interrupt(number)
        self.state.active_count = len(self._exceptions.active)

    def prepare(self, exact: bool) -> None:
        """Before a run: whether it may return natively, and what Python knows now."""
        cpu, exceptions, state = self._cpu, self._exceptions, self.state
        # (bools into the record's ints: ctypes stores True as 1)
        state.enabled = not exact and cpu.debug is None and not self._control.sleep_on_exit
        state.profiling = self._clock.profiling
        state.nothing_pending = not exceptions.pending
        state.active_count = len(exceptions.active)

    def disable(self) -> None:
        """No more native returns in this run (a system register changed)."""
        self.state.enabled = 0

    def flush(self) -> None:
        """Apply the log of native exception work in order: the returns the native hook
        made (off the active list) and the entries the native wake made (onto it), with
        their cycles counted as exception cycles.

        An exception observer (the ``irq.*`` trace, the ISR profiler) reads the cycle
        count when told of a return: it reads the count of the moment it returned."""
        state = self.state
        count = state.returned_count
        if count:
            exceptions = self._exceptions
            observe_log = getattr(exceptions.observer, "observe_log", None)
            if observe_log is not None and type(exceptions) is ExceptionState:
                entries = self._flush_to_log(count, observe_log)
            else:
                entries = self._flush_items(count)
            state.returned_count = 0
            self._cpu.clock.exception_cycles += ((count - entries) * state.return_cycles
                                                 + entries * state.entry_cycles)
        if state.folded_cycles:
            self._cpu.clock.exception_cycles += state.folded_cycles
            state.folded_cycles = 0

    def _flush_items(self, count: int) -> int:
        """Apply the log's ``count`` items one by one (the observer told at each, at its
        cycle); returns how many were entries."""
        state, exceptions = self.state, self._exceptions
        clock_state = self._cpu.clock.state
        now = clock_state.cycles
        entries = 0
        for k in range(count):
            number = state.returned[k]
            if exceptions.observer is not None:
                clock_state.cycles = state.returned_cycles[k]
            if number & ENTERED:
                exceptions.activate(number & ~ENTERED)
                entries += 1
            else:
                exceptions.deactivate(number)
        clock_state.cycles = now
        return entries

    def _flush_to_log(self, count: int, observe_log: Any) -> int:
        """As :meth:`_flush_items` (ExceptionState.activate and deactivate, in order), for
        an observer that takes the items it hears of as one log, each at its cycle."""
        state, exceptions = self.state, self._exceptions
        pending, active = exceptions.pending, exceptions.active
        items, at = state.returned[:count], state.returned_cycles[:count]
        first, half = items[0], count // 2
        if first & ENTERED and count % 2 == 0 and (first & ~ENTERED) not in active \
                and items[0::2] == [first] * half and items[1::2] == [first & ~ENTERED] * half:
            # One exception entered and returned, again and again (a periodic interrupt
            # served by the native wake): the active list is as it was.
            number = first & ~ENTERED
            pending.discard(number)
            observe_log([number] * count, [1, 0] * half, at)
            return half
        numbers: list[int] = []
        levels: list[int] = []
        cycles: list[int] = []
        entries = 0
        for number, cycle in zip(items, at, strict=True):
            if number & ENTERED:
                number &= ~ENTERED
                pending.discard(number)
                active.append(number)
                entries += 1
                level = 1
            elif number in active:
                active.remove(number)
                level = 0
            else:
                continue
            numbers.append(number)
            levels.append(level)
            cycles.append(cycle)
        observe_log(numbers, levels, cycles)
        return entries

    def served(self) -> int:
        """How many returns the native hook has made."""
        return int(self.state.served)


def fast_paths_enabled() -> bool:
    """False when ``COSIM_FASTIO`` is 0 (off, no, false): every native fast path off."""
    return switch_on(FASTIO_ENV_VAR)


def fast_return_for(cpu: Any) -> FastReturn | None:
    """The native return hook for ``cpu``: with the native clock and exception frames,
    the library built and ``COSIM_FASTIO`` not 0; else None (every return in Python)."""
    if not fast_paths_enabled():
        return None
    frames = cpu.engine.native_frames()
    if frames is None or cpu.clock.kind != "native":
        return None
    library = fast_return_library()
    if library is None:
        return None
    return FastReturn(cpu, library, frames)
