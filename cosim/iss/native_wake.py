"""The native wake: a core sleeping in WFI between a periodic timer's interrupts, served
in C (``_wake.c``) without returning to Python at every interrupt.

:meth:`Cpu.run <cosim.iss.cpu.Cpu.run>` asks :meth:`NativeWake.ready` when the core
sleeps and the next event is the overflow of a timer the wake can serve (a
:class:`~cosim.iss.peripherals.timer.BasicTimer` whose SR clears the native peripheral
path serves, compare interrupt off). :meth:`NativeWake.run` then hands the timers'
overflows to C, which sleeps the clock to each overflow, applies it as the timer would,
takes the interrupt (``fr_take``) and runs the firmware to its next WFI, in the
scheduler's order of events, until something needs Python; it takes the overflows back
and brings the CPU's Python state up to date. Cycles, instructions, registers, events
and their order are those of the Python path (``COSIM_NATIVE_WAKE=0``), which stays in
charge whenever a debugger, the ISR monitor (which watches pends), sleep-on-exit, an exact
stop or an active exception is involved. Block counting (profiling) goes on as in Python:
the translated code counts, and the wake leaves a run whose last branch's penalty is
still to be settled to Python. An exception observer (the ``irq.*``
trace) is told of the wake's entries, and of the returns, at their cycles when Python
replays the exception log: the wake returns to Python each time the log fills.

Other modules' native events join through :attr:`NativeWake.sources` (a timer's compare
match planned in C, a UART's frame end, the trace's periodic samples, a servo
demodulator's mark with the disk plant held in C). Each source has a ``name``, says which
scheduled event it can serve (``serves(event)``), lends it for a call (``hand_over(record)``
fills a :class:`WakeSourceRecord` and withdraws the event; False: not now) and takes it
back (``take_back()``, folding in what C did).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

from unicorn import UcError
from unicorn import arm_const as arm
from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.fast_return import fast_paths_enabled
from cosim.iss.peripherals.timer import BasicTimer
from cosim.iss.unicorn_calls import (
    address_of,
    bare_function,
    check_layouts,
    engine_handle,
    native_helper,
)
from cosim.switches import switch_on

WAKE_ENV_VAR = "COSIM_NATIVE_WAKE"  # "0": every wake in Python
MAX_TIMERS = 4  # as _wake.c's WAKE_MAX_TIMERS
MAX_SOURCES = 8  # as _wake.c's WAKE_MAX_SOURCES
LOG_CYCLES = 4096  # overflows a timer logs before the wake returns for Python to fold them
# A call that serves fewer wakes than this costs more than it saves (every run needed
# Python: a plant traced at every sync, a peripheral on the Python path): the next
# BACKOFF_SLEEPS sleeps stay in Python before the wake tries again.
WORTHWHILE_WAKES, BACKOFF_SLEEPS = 2, 32
_NONE = 2**64 - 1
_ASLEEP, _RAN = 1, 2
_U64 = ctypes.c_uint64


class WakeTimerRecord(ctypes.Structure):
    """``wake_timer`` of _wake.c: one timer while the wake serves its overflows."""

    _fields_ = (
        ("owned", ctypes.c_uint32), ("sr", ctypes.c_uint32), ("irq", ctypes.c_int32),
        ("enabled", ctypes.c_uint32), ("group", ctypes.c_int32), ("handler", ctypes.c_uint32),
        ("period_cycles", _U64), ("next_cycle", _U64), ("next_sequence", _U64),
        ("anchor_cycle", _U64), ("overflowed", ctypes.c_uint32), ("reserved", ctypes.c_uint32),
        ("pending_clear", ctypes.c_void_p), ("log_cycles", ctypes.POINTER(_U64)),
        ("log_len", _U64), ("log_cap", _U64),
    )


class WakeSourceRecord(ctypes.Structure):
    """``wake_source`` of _wake.c: another module's native event, lent for one call."""

    _fields_ = (
        ("record", ctypes.c_void_p), ("fire", ctypes.c_void_p), ("cycle", ctypes.c_void_p),
        ("sequence", ctypes.c_void_p), ("draws", ctypes.c_void_p), ("owned", ctypes.c_void_p),
        ("quiet", ctypes.c_uint32), ("irq", ctypes.c_int32), ("enabled", ctypes.c_uint32),
        ("group", ctypes.c_int32), ("handler", ctypes.c_uint32), ("reserved", ctypes.c_uint32),
    )

    def lend(self, record: ctypes.Structure, fire: int, fields: tuple[str, str, str, str],
             irq: int, *, quiet: bool = False) -> None:
        """Point the wake at the event a module's C ``record`` keeps: ``fire`` (its
        function's address); ``fields``, the names of the record's fields holding the
        next event's cycle and sequence, the sequences the module draws while code runs
        and whether it still lends the event; ``irq``, the exception a fire may pend
        (-1: none); ``quiet``, whether the event wakes no core."""
        base, kind = ctypes.addressof(record), type(record)
        self.record, self.fire = base, fire
        self.cycle, self.sequence, self.draws, self.owned = (
            base + getattr(kind, name).offset for name in fields)
        self.quiet, self.irq = int(quiet), irq


class WakeState(ctypes.Structure):
    """``wake_state`` of _wake.c."""

    _fields_ = (
        ("uc", ctypes.c_void_p), ("emu_start", ctypes.c_void_p), ("reg_read", ctypes.c_void_p),
        ("mem_read", ctypes.c_void_p), ("fr_take", ctypes.c_void_p),
        ("frame_config", ctypes.c_void_p), ("fr", ctypes.c_void_p),
        ("cycles", ctypes.c_void_p), ("deadline", ctypes.c_void_p),
        ("block_address", ctypes.c_void_p), ("block_size", ctypes.c_void_p),
        ("pending_penalty", ctypes.c_void_p), ("stop_reason", ctypes.c_void_p),
        ("stop_requested", ctypes.c_void_p), ("sequence_counter", ctypes.c_void_p),
        ("head_cycle", _U64), ("head_priority", ctypes.c_int64), ("head_sequence", _U64),
        ("due_cycle", ctypes.c_void_p), ("due_sequence", ctypes.c_void_p),
        ("due_pending", ctypes.c_void_p), ("due_state", ctypes.c_void_p),
        ("complete_due", ctypes.c_void_p),
        ("until_cycles", _U64), ("no_until", ctypes.c_uint32), ("sleep_pc", ctypes.c_uint32),
        ("priority_mask", ctypes.c_uint32), ("prigroup", ctypes.c_uint32),
        ("stkalign", ctypes.c_uint32), ("pc_id", ctypes.c_uint32),
        ("wfi_known", ctypes.c_uint32), ("timer_count", ctypes.c_uint32),
        ("timers", WakeTimerRecord * MAX_TIMERS),
        ("outcome", ctypes.c_uint32), ("run_status", ctypes.c_uint32),
        ("run_pc", ctypes.c_uint32), ("pended_count", ctypes.c_uint32),
        ("pended", ctypes.c_uint32 * (MAX_TIMERS + MAX_SOURCES)),
        ("run_target", _U64), ("sleep_cycles", _U64), ("wakes", _U64),
        ("frame_out", ctypes.c_uint32), ("fold", ctypes.c_uint32),
        ("source_count", ctypes.c_uint32), ("declined", ctypes.c_uint32),
        ("sources", WakeSourceRecord * MAX_SOURCES),
    )


def wake_enabled() -> bool:
    """False when ``COSIM_NATIVE_WAKE`` is 0 (off, no, false) or every fast path is off."""
    return switch_on(WAKE_ENV_VAR) and fast_paths_enabled()


def _wake_library() -> ctypes.CDLL | None:
    library = native_helper(Path(__file__).resolve().parent, "_wake")
    if library is not None:
        check_layouts(library, "_wake.c", {"wake_sizeof_state": WakeState,
                                           "wake_sizeof_timer": WakeTimerRecord,
                                           "wake_sizeof_source": WakeSourceRecord})
    return library


def _field(record: ctypes.Structure, name: str) -> int:
    return ctypes.addressof(record) + getattr(type(record), name).offset


class NativeWake:
    """The native wake of one CPU (with its native interrupt hook, ``cpu.fast_return``)."""

    def __init__(self, cpu: Any, library: ctypes.CDLL) -> None:
        self._cpu = cpu
        self._run = bare_function(library.wake_run)
        engine, fast_return = cpu.engine, cpu.fast_return
        self._fast_return = fast_return
        state = self.state = WakeState()
        clock_state = cpu.clock.state
        state.uc = engine_handle(cpu.uc).value
        state.emu_start = address_of(uclib.uc_emu_start)
        state.reg_read = address_of(uclib.uc_reg_read)
        state.mem_read = address_of(uclib.uc_mem_read)
        state.fr_take = ctypes.cast(engine.native_frames().fr_take, ctypes.c_void_p).value
        state.frame_config = engine.native_frame_config_address()
        state.fr = ctypes.addressof(fast_return.state)
        for name, field in (("cycles", "cycles"), ("deadline", "deadline_cycles"),
                            ("block_address", "block_address"), ("block_size", "block_size"),
                            ("pending_penalty", "pending_penalty"),
                            ("stop_reason", "stop_reason"),
                            ("stop_requested", "stop_requested")):
            setattr(state, name, _field(clock_state, field))
        state.sequence_counter = ctypes.addressof(cpu.scheduler.sequence_counter)
        state.no_until = cpu._no_until
        state.pc_id = arm.UC_ARM_REG_PC
        fast_return.state.entry_cycles = engine.costs.entry_cycles
        self._state_pointer = ctypes.c_void_p(ctypes.addressof(state))
        self._logs: list[Any] = []  # one per timer slot, made at its first hand-over
        self._timers: list[BasicTimer] | None = None  # found at the first sleep
        self._served: list[BasicTimer] = []
        self.sources: list[Any] = []  # other modules' native events (see the module)
        self._lent: list[Any] = []
        self._backoff = 0  # sleeps left to serve in Python (see BACKOFF_SLEEPS)
        self._kept = (clock_state, cpu.scheduler.sequence_counter, fast_return)

    def wakes(self) -> int:
        """How many interrupts the wake has taken natively."""
        return int(self.state.wakes)

    def forget_devices(self) -> None:
        """A device was attached: look for the timers again at the next sleep."""
        self._timers = None

    def forget_code(self) -> None:
        """The code changed: a WFI the wake knew of may be gone."""
        self.state.wfi_known = 0

    def _candidates(self) -> list[BasicTimer]:
        if self._timers is None:
            pend = self._cpu.scs.state.pend
            self._timers = [
                device for device in self._cpu.bus.devices
                if isinstance(device, BasicTimer) and device.native is not None and
                (device.irq_line is None or device.irq_line.pend_exception == pend)
            ][:MAX_TIMERS]
        return self._timers

    def ready(self, until_cycles: int | None) -> bool:
        """Whether the sleeping core's next wake can be native: the next event is a
        served timer's overflow, and nothing the wake leaves to Python is in play."""
        if self._backoff:
            self._backoff -= 1
            return False
        timers, sources = self._candidates(), self.sources[:MAX_SOURCES]  # (those it lends)
        if not timers and not sources:
            return False
        cpu = self._cpu
        head = cpu.scheduler.head()
        if head is None:
            return False
        if not any(head[3] is timer.overflow_event and timer.wake_capable()
                   for timer in timers) and \
                not any(source.serves(head[3]) for source in sources):
            return False
        if until_cycles is not None and head[0] >= until_cycles:
            return False
        exceptions = cpu.scs.state
        return (cpu.debug is None and type(exceptions.pending) is set and not exceptions.pending
                and not exceptions.active and cpu._deferred_return is None
                and not cpu.scs.control.sleep_on_exit and not cpu._external_stop
                and cpu._until == cpu._no_until and cpu._resume_block is None
                and cpu._sleep_pc is not None
                and cpu.board.flash.contains(cpu.scs.control.vtor))

    def run(self, until_cycles: int | None) -> tuple[int, int, UcError | None] | None:
        """Serve wakes natively from the current sleep until something needs Python.

        Returns None when the core is asleep again (the Python loop goes on from there),
        or ``(target, start_pc, error)`` of a run whose stop Python must handle, as after
        its own emu_start (``Cpu._after_run``)."""
        cpu, state = self._cpu, self.state
        self._hand_over()
        exceptions, control = cpu.scs.state, cpu.scs.control
        state.until_cycles = _NONE if until_cycles is None else until_cycles
        state.sleep_pc = cpu._sleep_pc
        state.priority_mask, state.prigroup = exceptions.priority_mask, exceptions.prigroup
        state.stkalign = (control.ccr >> 9) & 1
        state.fold = exceptions.observer is None
        cpu._pause = cpu._fault = None
        cpu._running_exact = False
        cpu.uc._hook_exception = None  # the binding's hooks keep their errors here
        self._fast_return.prepare(False)
        wakes = state.wakes
        outcome = self._run(self._state_pointer)
        # (An event a source left to Python, a plant crossing at a servo mark, a full
        # log, says nothing of the calls that follow.)
        if state.wakes - wakes < WORTHWHILE_WAKES and not state.declined:
            self._backoff = BACKOFF_SLEEPS
        # A source's error (a trace sample's callback raised) is raised once everything
        # the call did is Python's again: every source taken back, the sleep counted, the
        # exceptions pended, so a caller that goes on loses none of it.
        source_error = self._take_back()
        clock = cpu.clock
        clock.sleep_cycles += state.sleep_cycles
        state.sleep_cycles = 0
        if outcome == _ASLEEP:
            cpu.sleeping, cpu._sleep_pc = True, state.sleep_pc
            for k in range(state.pended_count):
                exceptions.pend(state.pended[k])
            state.pended_count = 0
            if source_error is not None:
                raise source_error
            # (A callback's error stops its run at the access, which is no WFI: none is
            # expected here, but one would be raised as after any run, with the
            # overflows already fired pended, so a caller that goes on loses none.)
            hook_error = cpu.uc._hook_exception
            if hook_error is not None:
                raise hook_error
            cpu.callbacks.raise_error()  # (the exception log applied first)
            return None
        cpu.sleeping, cpu._sleep_pc = False, None
        if source_error is not None:
            raise source_error
        error: UcError | None = None
        try:
            if state.run_status:
                raise UcError(state.run_status)
            hook_error = cpu.uc._hook_exception
            if hook_error is not None:
                raise hook_error
            cpu.callbacks.raise_error()
        except UcError as raised:
            cpu.callbacks.flush_native()
            error = raised
        return int(state.run_target), int(state.run_pc), error

    def _describe_exception(self, record: Any) -> None:
        # What _wake.c's take() needs of the exception a timer or source pends: whether
        # it is enabled, its group priority and its vector.
        number = record.irq
        if number >= 0:
            exceptions = self._cpu.scs.state
            record.enabled = int(exceptions.is_enabled(number))
            record.group = exceptions.group_priority(exceptions.priority(number))
            record.handler = self._cpu.engine.vector(number)

    def _hand_over(self) -> None:
        cpu, state = self._cpu, self.state
        served: list[BasicTimer] = []
        for timer in self._candidates():
            record = state.timers[len(served)]
            if not timer.hand_to_wake(record):
                continue
            self._describe_exception(record)
            record.pending_clear = _field(timer.native, "pending_clear")
            if len(self._logs) == len(served):
                self._logs.append((_U64 * LOG_CYCLES)())
            record.log_cycles = ctypes.cast(self._logs[len(served)], ctypes.POINTER(_U64))
            record.log_cap = LOG_CYCLES
            served.append(timer)
        state.timer_count = len(served)
        self._served = served
        lent: list[Any] = []
        for source in self.sources[:MAX_SOURCES]:
            record = state.sources[len(lent)]
            if not source.hand_over(record):
                continue
            self._describe_exception(record)
            lent.append(source)
        state.source_count = len(lent)
        self._lent = lent
        head = cpu.scheduler.head()
        if head is None:
            state.head_cycle, state.head_priority, state.head_sequence = _NONE, 0, _NONE
        else:
            state.head_cycle, state.head_priority, state.head_sequence = head[:3]
        native = cpu.scheduler.native_pending
        complete = cpu.scheduler.native_complete
        if native is not None and complete is not None:
            state.due_cycle = _field(native, "due_cycle")
            state.due_sequence = _field(native, "due_sequence")
            state.due_pending = _field(native, "pending")
            state.complete_due, state.due_state = complete
        else:
            state.due_cycle = state.due_sequence = state.due_pending = None
            state.complete_due = state.due_state = None

    def _take_back(self) -> BaseException | None:
        """Take every timer and source back (all of them, also after one raised); the
        first error raised."""
        for timer in self._served:
            timer.take_back_from_wake()
        self._served = []
        lent, self._lent = self._lent, []
        self.state.source_count = 0
        error: BaseException | None = None
        for source in lent:
            try:
                source.take_back()
            except BaseException as raised:
                error = error or raised
        return error


def native_wake_for(cpu: Any) -> NativeWake | None:
    """The native wake for ``cpu``: with its native interrupt hook and exception frames,
    the library built and neither ``COSIM_NATIVE_WAKE`` nor ``COSIM_FASTIO`` 0."""
    if cpu.fast_return is None or not wake_enabled() or cpu.engine.native_frames() is None:
        return None
    library = _wake_library()
    return NativeWake(cpu, library) if library is not None else None
