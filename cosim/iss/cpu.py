"""A Cortex-M core on Unicorn with an exact cycle clock and a host-emulated NVIC.

The run loop lets Unicorn execute natively until the next scheduled event, then steps to
the exact instruction boundary of that event. Python sees only stops: deadlines, system
register accesses (stop-and-replay, so each is timed to the instruction), exception
returns, semihosting, sleep and faults. See DESIGN.md, "Cycle clock" and "Unicorn facts".
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from unicorn import (
    UC_ARCH_ARM,
    UC_HOOK_INSN_INVALID,
    UC_HOOK_MEM_FETCH_UNMAPPED,
    UC_HOOK_MEM_READ_UNMAPPED,
    UC_HOOK_MEM_WRITE_PROT,
    UC_HOOK_MEM_WRITE_UNMAPPED,
    UC_MODE_THUMB,
    Uc,
    UcError,
)
from unicorn import arm_const as arm

from cosim.iss.board import Board
from cosim.iss.bus import PAGE_BYTES, MmioDevice, PeripheralBus
from cosim.iss.cpu_stops import CpuStops
from cosim.iss.debug_hooks import DebugHooks, WatchHit
from cosim.iss.elf import ElfImage
from cosim.iss.exception_engine import (
    ExceptionCosts,
    ExceptionEngine,
    StackingError,
)
from cosim.iss.fast_return import fast_return_for
from cosim.iss.faults import FaultInfo, FaultKind
from cosim.iss.memory_map import MemoryMap
from cosim.iss.mmio_access import MmioAccesses
from cosim.iss.native_wake import NativeWake, native_wake_for
from cosim.iss.raw_callbacks import NativePages, RawCallbacks
from cosim.iss.register_batch import CoreRegister, RegisterBatch
from cosim.iss.run_outcome import Pause, Replay, RunResult, StopKind
from cosim.iss.scheduler import CycleScheduler
from cosim.iss.semihosting import Semihosting
from cosim.iss.system.scs import SystemControlSpace
from cosim.iss.timing.clock import CycleClock, StopReason, clock_for, requested_clock_kind
from cosim.iss.timing.cost_model import BlockCost, BlockFlags, CostModel, core_timing
from cosim.iss.wfi import executed_wfi

UNICORN_CPU_MODELS = {  # board core -> Unicorn CPU model (never UC_MODE_MCLASS)
    "cortex-m0": arm.UC_CPU_ARM_CORTEX_M0,
    "cortex-m3": arm.UC_CPU_ARM_CORTEX_M3,
    "cortex-m4f": arm.UC_CPU_ARM_CORTEX_M4,
}
REGISTER_NAMES = (*(f"r{i}" for i in range(13)), "sp", "lr", "pc", "xpsr")
_REGISTER_IDS = (*(arm.UC_ARM_REG_R0 + i for i in range(13)), arm.UC_ARM_REG_SP,
                 arm.UC_ARM_REG_LR, arm.UC_ARM_REG_PC, arm.UC_ARM_REG_XPSR)


class Cpu(CpuStops):
    """A Cortex-M core of ``board`` running ``image``.

    ``console`` receives semihosting output. ``clock_kind`` picks the cycle clock: auto
    (native when built), native or python; the ``COSIM_CLOCK`` variable does the same.
    """

    def __init__(self, board: Board, image: ElfImage | None = None, *,
                 console: Callable[[str], None] | None = None,
                 clock_kind: str | None = None) -> None:
        self.board = board
        self.image = image
        # Any: Uc() returns the ARM subclass, whose batch register calls the stubs lack.
        self.uc: Any = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
        # Must precede every other call; UC_MODE_MCLASS would silently give an M33.
        self.uc.ctl_set_cpu_model(UNICORN_CPU_MODELS[board.core])
        # The Python clock runs every helper in Python: the reference implementations.
        native = requested_clock_kind(clock_kind) != "python"
        self.memory = MemoryMap(self.uc, board, native=None if native else False)

        self.timing = core_timing(board.core, board.flash.wait_states)
        self.scheduler = CycleScheduler()
        self.bus = PeripheralBus()
        self.scs = SystemControlSpace(board, self.scheduler, self._request_reset)
        self.clock: CycleClock = clock_for(self.uc, CostModel(self.timing), clock_kind)
        self.engine = ExceptionEngine(
            self.uc, board, self.scs.state, self.scs.control,
            ExceptionCosts(self.timing.exception_entry_cycles,
                           self.timing.exception_return_cycles,
                           self.timing.tail_chain_cycles),
            native=native,
        )
        write = console if console is not None else _write_stdout
        self.semihosting = Semihosting(self.uc, write, board.clock_hz, lambda: self.clock.cycles)

        self.callbacks = RawCallbacks(self.uc)
        self.fast_return = fast_return_for(self) if native else None
        self.callbacks.add_interrupt_hook(self._on_interrupt, self.fast_return)
        self.uc.hook_add(UC_HOOK_INSN_INVALID, self._on_invalid_instruction)
        self.memory.add_memory_hook(
            UC_HOOK_MEM_READ_UNMAPPED | UC_HOOK_MEM_WRITE_UNMAPPED | UC_HOOK_MEM_FETCH_UNMAPPED
            | UC_HOOK_MEM_WRITE_PROT,
            self._on_bad_memory,
        )
        self._core_registers = RegisterBatch(self.uc, _REGISTER_IDS)
        self._pc = CoreRegister(self.uc, arm.UC_ARM_REG_PC)
        self.mmio = MmioAccesses(self.uc, self.bus, self.clock, self.scheduler, self.scs,
                                 self._pc, self._stop_run, self.fast_return)
        self.wake: NativeWake | None = None  # made last: it needs the rest
        self.attach(self.scs)
        self._sp_register = CoreRegister(self.uc, arm.UC_ARM_REG_SP)
        self._reset_registers = RegisterBatch(self.uc, [
            arm.UC_ARM_REG_PRIMASK, arm.UC_ARM_REG_BASEPRI, arm.UC_ARM_REG_FAULTMASK,
            arm.UC_ARM_REG_MSP, arm.UC_ARM_REG_PSP, arm.UC_ARM_REG_LR, arm.UC_ARM_REG_PC])
        self._pause: Pause | None = None
        self._running_exact = False  # the current run has an `until` or a count
        self._wfi_at: dict[int, bool] = {}  # whether a WFI is at an address (code_changed clears)
        self._sleep_pc: int | None = None  # PC while asleep: nothing runs, so it stays
        self._fault: FaultInfo | None = None
        # emu_start always needs an `until`. Unicorn looks that address up on every call,
        # which costs a TLB fill unless it is mapped: use the last halfword of flash,
        # past any real image.
        self._no_until = board.flash.end - 2
        self._until = self._no_until
        self._resume_block: BlockCost | None = None
        # The whole block an `until` stop splits: resuming at the split point re-costs it.
        self._until_block: BlockCost | None = None
        self._reset_requested = False
        self._deferred_return: int | None = None  # EXC_RETURN held by sleep-on-exit
        self.debug: DebugHooks | None = None  # created by debug_hooks() when a debugger attaches
        self.watch_hit: WatchHit | None = None  # the last watchpoint hit
        self._debug_stop: StopKind | None = None
        self._external_stop = False
        self.sleeping = False
        self.resets = 0
        self.wake = native_wake_for(self)  # the sleep-wake cycle in C, when it can be
        if image is not None:
            self.load(image)

    # --- set-up -------------------------------------------------------------------

    def load(self, image: ElfImage) -> None:
        """Write the image's loadable segments into memory and reset the core."""
        self.image = image
        for segment in image.segments:
            if segment.data:
                self.uc.mem_write(segment.physical_address, segment.data)
        self.clock.forget_costs()  # and every translation
        self._wfi_at.clear()
        if self.wake is not None:
            self.wake.forget_code()
        self.reset()

    def reset(self) -> None:
        """A power-on reset: counters zero, SP and PC from the vector table."""
        self.scheduler.clear()
        for device in self.bus.devices:
            device.reset()
        self.clock.set_counters(0, 0)
        self.clock.state.pending_penalty = 0
        self.clock.state.block_size = 0
        self.sleeping, self._sleep_pc = False, None
        self._deferred_return = None
        self._until = self._no_until
        self._resume_block = None
        self.mmio.cancel_replay()
        self.mmio.set_alignment_trap(False)
        uc = self.uc
        initial_sp = int.from_bytes(uc.mem_read(0, 4), "little")
        reset_vector = int.from_bytes(uc.mem_read(4, 4), "little")
        uc.reg_write(arm.UC_ARM_REG_CONTROL, 0)
        uc.reg_write(arm.UC_ARM_REG_XPSR, 1 << 24)
        self._reset_registers.write([0, 0, 0, initial_sp, 0, 0xFFFFFFFF, reset_vector & ~1])

    def attach(self, device: MmioDevice, native: NativePages | None = None) -> None:
        """Put a memory-mapped device on the bus (before running), ``native`` pages too."""
        for page in self.bus.attach(device):
            self.callbacks.map_mmio(page, PAGE_BYTES, self.mmio.on_read, self.mmio.on_write,
                                    page, native(page) if native is not None else None)
        self.mmio.forget_routes()
        if self.wake is not None:
            self.wake.forget_devices()

    def debug_hooks(self) -> DebugHooks:
        """The breakpoint/watchpoint hooks, created on first use (a debugger attached)."""
        if self.debug is None:
            self.debug = DebugHooks(self.uc, self._on_breakpoint, self._on_watch)
        return self.debug

    def request_stop(self) -> None:
        """Stop a running :meth:`run` soon (thread-safe): it returns INTERRUPTED.

        The CPU stops before its next block, never in the middle of one: Unicorn's own
        emu_stop from another thread can land while a peripheral callback runs, and the
        access would then replay with its side effects applied twice."""
        self._external_stop = True
        self.clock.request_stop()

    def clear_stop_request(self) -> None:
        """Forget a request_stop() that arrived after the run it meant had stopped."""
        self._external_stop = False
        self.clock.clear_stop_request()

    def halt_at(self, cycle: int) -> None:
        """Make :meth:`run` return HALTED when the clock reaches ``cycle``."""
        self.scheduler.schedule(cycle, self._on_halt, priority=1, name="halt")

    def _on_halt(self, _cycle: int) -> None:
        self._debug_stop = StopKind.HALTED

    def _on_breakpoint(self, _address: int) -> None:
        self._pause = Pause.BREAKPOINT

    def _on_watch(self, hit: WatchHit) -> None:
        self.watch_hit = hit
        self._pause = Pause.WATCHPOINT

    def _request_reset(self) -> None:
        self._reset_requested = True

    # --- state --------------------------------------------------------------------

    @property
    def cycles(self) -> int:
        """Core cycles since reset (exact whenever the CPU is stopped)."""
        return self.clock.cycles

    @property
    def instructions(self) -> int:
        """Instructions executed since reset."""
        return self.clock.instructions

    @property
    def pc(self) -> int:
        """The address of the next instruction."""
        return self._pc.get()

    def set_pc(self, address: int) -> None:
        """Continue at ``address`` (a debugger's jump): planned replays and stops go."""
        self._pc.set(address & ~1)
        self._sleep_pc = None
        self.mmio.cancel_replay()
        self._resume_block = None
        self._until, self._until_block = self._no_until, None

    def code_changed(self, address: int, length: int) -> None:
        """Code at ``address`` (``length`` bytes) was rewritten: drop every translation and
        block cost (a block's cost also depends on the code around it)."""
        self.clock.forget_costs()
        self.engine.forget_vectors()
        self.mmio.forget_code()
        self._wfi_at.clear()
        if self.wake is not None:
            self.wake.forget_code()

    def registers(self) -> dict[str, int]:
        """r0-r12, sp, lr, pc and xpsr."""
        values = self._core_registers.read()
        return dict(zip(REGISTER_NAMES, values, strict=True))

    # --- the run loop ---------------------------------------------------------------

    def run(self, until_cycles: int | None = None) -> RunResult:
        """Run until the firmware exits, ``until_cycles`` is reached or it idles forever.

        Raises :class:`CpuFault` for a fault the firmware does not handle.
        """
        clock_state, scheduler = self.clock.state, self.scheduler
        while True:
            now = clock_state.cycles
            scheduler.fire_due(now)
            if self._debug_stop is not None or self._external_stop:
                stop = self._take_debug_stop()
                if stop is not None:
                    return self._result(stop, None)
            if self._reset_requested:
                self._reset_requested = False
                self.resets += 1
                self.reset()
                continue
            handler_pc = self._take_exceptions()
            if until_cycles is not None and now >= until_cycles:
                return self._result(StopKind.CYCLE_LIMIT, None)
            target = scheduler.next_cycle(self.sleeping)
            if until_cycles is not None and (target is None or until_cycles < target):
                target = until_cycles
            if self.sleeping:
                if target is None:
                    return self._result(StopKind.IDLE, None)
                wake = self.wake
                if wake is not None and wake.ready(until_cycles):
                    exit_code = self._wake_natively(wake, until_cycles)
                    if exit_code is not None:
                        return self._result(StopKind.EXIT, exit_code)
                    continue
                self.clock.add_sleep_cycles(max(0, target - now))  # sleep straight to the event
                continue
            exit_code = self._execute(target, pc=handler_pc)
            if exit_code is not None:
                return self._result(StopKind.EXIT, exit_code)

    def _take_debug_stop(self) -> StopKind | None:
        stop, self._debug_stop = self._debug_stop, None
        if self._external_stop:
            self.clear_stop_request()
            return StopKind.INTERRUPTED
        return stop

    def step(self) -> RunResult:
        """Execute one instruction, as a debugger's single step.

        An exception that is pending and may preempt is taken first, as on hardware, and
        the step then stops at its handler's first instruction. A sleeping core sleeps to
        the next event. Time, plant and peripherals advance by exactly what ran.
        """
        self.scheduler.fire_due(self.clock.cycles)
        active = len(self.scs.state.active)
        self._take_exceptions()
        if len(self.scs.state.active) > active:
            return self._result(StopKind.STEPPED, None)
        if self.sleeping:
            upcoming = self.scheduler.next_cycle()
            if upcoming is None:
                return self._result(StopKind.IDLE, None)
            self.clock.add_sleep_cycles(max(0, upcoming - self.clock.cycles))
            self.scheduler.fire_due(self.clock.cycles)
            self._take_exceptions()
            return self._result(StopKind.STEPPED, None)
        if self.debug is not None:
            self.debug.skip_breakpoint_at = self.pc
        # Unicorn counts instructions with a hook that code translated earlier lacks.
        self.uc.ctl_remove_cache(self.pc, self.pc + 2)
        exit_code = self._execute(None, count=1)
        self._debug_stop = None  # the step itself is the stop
        self.scheduler.fire_due(self.clock.cycles)
        if exit_code is not None:
            return self._result(StopKind.EXIT, exit_code)
        return self._result(StopKind.STEPPED, None)

    def _result(self, stop: StopKind, exit_code: int | None) -> RunResult:
        cycles = self.clock.cycles
        return RunResult(stop, exit_code, cycles, self.clock.instructions,
                         cycles / self.board.clock_hz)

    def _take_exceptions(self) -> int | None:
        """Take what preempts; returns PC when the last thing done was an entry (the
        handler's address, known without reading it back)."""
        engine, handler_pc = self.engine, None
        # Nothing pending (the common turn, and after an entry, usually): nothing to take,
        # nothing to wake for, nothing held off.
        while engine.state.pending:
            try:
                if self._deferred_return is not None:
                    number = engine.preempting()
                    if number is None:
                        break
                    # Woken from sleep-on-exit: chain straight in on the thread's frame.
                    cost = engine.tail_chain(0, number, self._deferred_return)
                    self._deferred_return, handler_pc = None, None
                else:
                    # Asleep, PC is where the stop left it; else the engine reads it.
                    taken = engine.take_preempting(self._sleep_pc if self.sleeping else None)
                    if taken is None:
                        break
                    number, cost, handler_pc = taken
            except StackingError as error:
                raise self._stacking_fault(error, self.pc) from None
            self.clock.add_cycles(cost)
            # The handler runs now: a replay or an exact stop planned for the interrupted
            # code no longer applies (the access reruns when the code does).
            self.sleeping, self._sleep_pc = False, None
            self.mmio.cancel_replay()
            self._resume_block = None
            self._until, self._until_block = self._no_until, None
        if not engine.state.pending:
            self.clock.set_stop_flags(BlockFlags.NONE)
            return handler_pc
        if self.sleeping and self._deferred_return is None:
            _primask, basepri, faultmask = engine.masks()
            # WFI wakes for an interrupt that would be taken if PRIMASK were clear.
            if self.scs.state.preempting(0, basepri, faultmask) is not None:
                self.sleeping, self._sleep_pc = False, None
        self._refresh_stop_flags()
        return handler_pc

    def _refresh_stop_flags(self) -> None:
        # An exception held off by the execution priority is taken as soon as a masking
        # instruction lowers it: stop before any block holding one.
        masked = self.engine.pending_but_masked()
        self.clock.set_stop_flags(BlockFlags.MASK_CHANGE if masked else BlockFlags.NONE)

    def _execute(self, target: int | None, count: int = 0, pc: int | None = None) -> int | None:
        """Run towards ``target`` (or ``count`` instructions) from ``pc`` (None: read it);
        returns an exit code when the firmware exits."""
        pc = self._pc.get() if pc is None else pc
        return self._replay_now(self._emulate(target, pc, count), target, count)

    def _replay_now(self, outcome: int | Replay | None, target: int | None,
                    count: int) -> int | None:
        while outcome is Replay.NOW:
            # A stop-and-replay of a peripheral access: nothing ran and no time passed, so
            # resume at once rather than through the run loop. A breakpoint on the access
            # has already had its say.
            pc = self._pc.get()
            if self.debug is not None:
                self.debug.skip_breakpoint_at = pc
            outcome = self._emulate(target, pc, count)
        return outcome

    def _wake_natively(self, wake: NativeWake, until_cycles: int | None) -> int | None:
        """Wakes served in C from this sleep on (cosim.iss.native_wake), then the stop of
        the run that ended them, if one did, as after :meth:`_emulate`'s own run."""
        stopped = wake.run(until_cycles)
        if stopped is None:
            return None
        target, start_pc, error = stopped
        return self._replay_now(
            self._after_run(target, start_pc, self._no_until, None, error), target, 0)

    def _emulate(self, target: int | None, pc: int, count: int = 0) -> int | Replay | None:
        """One emu_start from ``pc`` to ``target``, then act on why it stopped."""
        clock = self.clock
        clock.set_deadline(target)
        until, self._until = self._until, self._no_until
        start_pc, resume_block = pc, self._resume_block
        if resume_block is not None:  # (prepare_resume has nothing to do without one)
            clock.prepare_resume(pc, resume_block, until)
        self._resume_block = None
        if until != self._no_until:
            self.uc.ctl_remove_cache(until, until + 2)
        self._pause = None
        self._fault = None
        error: UcError | None = None
        # An exact stop or a counted step must end this run where planned.
        self._running_exact = until != self._no_until or count != 0
        self.callbacks.prepare_native(self._running_exact)
        try:
            self.uc.emu_start(pc | 1, until, count=count)
            self.callbacks.raise_error()  # (the native returns applied first)
        except UcError as raised:
            self.callbacks.flush_native()
            error = raised
        return self._after_run(target, start_pc, until, resume_block, error)

    def _after_run(self, target: int | None, start_pc: int, until: int,
                   resume_block: BlockCost | None, error: UcError | None) -> int | Replay | None:
        """Act on why the run from ``start_pc`` towards ``target`` stopped."""
        clock = self.clock
        # Read as an enum only when set: the conversion costs more than the stop's test.
        reason = clock.take_stop_reason() if clock.state.stop_reason else StopReason.NONE
        pc = self._pc.get()
        pause = self._pause
        if reason is StopReason.REQUESTED and pause is None and error is None:
            # Stopped before a block, as another thread asked. A planned exact stop lies
            # still ahead (reaching it ends the run), and a resume inside a block that has
            # not started yet must be costed in that block's context again.
            clock.settle(pc, True)
            self._until = until
            self._resume_block = resume_block if pc == start_pc else None
            return None
        if pause is None and error is None and reason is not StopReason.NONE:
            return self._on_clock_stop(reason, pc, target)
        if pause is Pause.FAULT or (error is not None and pause is None):
            fault = self._fault or FaultInfo(FaultKind.CLOCK, pc, detail=f"Unicorn: {error}")
            self._escalate(fault)
            return None
        if pause is Pause.EXC_RETURN:
            self._exception_return(pc | 1)
            return None
        last_block = clock.current_block()
        self._resume_block = clock.settle(pc, False, last_block)
        if pause is Pause.MMIO:
            self._start_replay(pc)
            if self._until == self._no_until:
                return Replay.NOW
        elif pause is Pause.SVC:
            self._supervisor_call()
        elif pause is Pause.BKPT:
            return self._breakpoint(pc)
        elif pause is Pause.SLEEP:
            self.sleeping = self.engine.state.highest_pending() is None
            self._sleep_pc = pc
        elif pause is Pause.BREAKPOINT:
            self._debug_stop = StopKind.BREAKPOINT
            if self.debug is not None:
                self.debug.skip_breakpoint_at = pc  # resuming executes it
        elif pause is Pause.WATCHPOINT:
            # GDB reports a watchpoint after the access: replay just that instruction.
            assert self.debug is not None
            self.debug.watch_suspended = True
            try:
                exit_code = self._execute(None, count=1)
            finally:
                self.debug.watch_suspended = False
            self._debug_stop = StopKind.WATCHPOINT
            return exit_code
        elif executed_wfi(self.uc, self._wfi_at, pc, last_block):
            self.sleeping, self._sleep_pc = True, pc
        elif pc == self._no_until:
            raise self._fault_error(FaultInfo(
                FaultKind.UNMAPPED_FETCH, pc, pc,
                "execution reached the last halfword of flash, which the simulator reserves"))
        elif pc == until:
            # At the exact boundary asked for, inside the block it split.
            self._resume_block, self._until_block = self._until_block, None
        elif reason is StopReason.MISS_FAILED:
            raise self._fault_error(FaultInfo(FaultKind.CLOCK, pc, detail="block cost failed"))
        return None

    def _on_clock_stop(self, reason: StopReason, pc: int, target: int | None) -> int | None:
        clock = self.clock
        clock.settle(pc, True)
        if reason is StopReason.MISS_FAILED:
            raise self._fault_error(FaultInfo(FaultKind.CLOCK, pc,
                                              detail="the cost model could not decode this block"))
        block = clock.stopped_block(pc)
        if reason is StopReason.DEADLINE:
            if target is None or clock.cycles >= target:
                return None  # at the boundary: the loop fires the due events
            boundary = block.boundary_at_or_after(target - clock.cycles)
        else:  # a masking instruction while an exception waits: stop right after it
            boundary = block.address + block.mask_change_end_offsets[0]
        clock.pass_next_block()
        if boundary is not None and boundary < block.address + block.size_bytes:
            self._until = boundary
            self._until_block = block
        elif reason is StopReason.FLAGS:
            self._until = block.address + block.size_bytes
        return None



def _write_stdout(text: str) -> None:
    sys.stdout.write(text)
    sys.stdout.flush()
