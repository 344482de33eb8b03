"""What a Cpu does when a run stops (split from cpu.py): the stop handlers, the fault
reporting they lead to, and the Unicorn callbacks (rare events only) that stop a run.

Mixed into :class:`cosim.iss.cpu.Cpu`, whose ``__init__`` creates every attribute used here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from unicorn import (
    UC_MEM_FETCH_UNMAPPED,
    UC_MEM_WRITE_PROT,
    UC_MEM_WRITE_UNMAPPED,
    Uc,
)

from cosim.iss.cpu_inspection import FirmwareInspection
from cosim.iss.exception_engine import InvalidExcReturn, StackingError, is_exc_return
from cosim.iss.faults import CpuFault, FaultInfo, FaultKind
from cosim.iss.run_outcome import Pause
from cosim.iss.semihosting import SEMIHOSTING_BKPT_IMMEDIATE
from cosim.iss.system.exception_state import Exc
from cosim.iss.system.scb import HFSR_FORCED
from cosim.iss.timing.cost_model import BlockCost
from cosim.iss.wfi import WFE

_HINTS_AS_NOPS = (0xBF10, 0xBF40)  # YIELD, SEV: come as invalid instructions


class CpuStops(FirmwareInspection):
    """The stop handlers and Unicorn callbacks of a :class:`~cosim.iss.cpu.Cpu`."""

    uc: Any
    board: Any
    bus: Any
    mmio: Any
    scs: Any
    clock: Any
    engine: Any
    semihosting: Any
    debug: Any
    sleeping: bool
    _pc: Any
    _sp_register: Any
    _pause: Pause | None
    _fault: FaultInfo | None
    _until: int
    _until_block: BlockCost | None
    _resume_block: BlockCost | None
    _deferred_return: int | None
    _sleep_pc: int | None
    _running_exact: bool

    if TYPE_CHECKING:  # Cpu's own, which these handlers call
        def registers(self) -> dict[str, int]: ...

        def _refresh_stop_flags(self) -> None: ...

    # --- stop handlers --------------------------------------------------------------

    def _start_replay(self, pc: int) -> None:
        is_write, address = self.mmio.begin_replay()
        if is_write and self.bus.device_at(address) is self.scs:
            # A system register write can pend an exception that must be taken right
            # after the store: stop there. (Peripheral writes only schedule events, and
            # the replay moves the clock's deadline forward to them instead.)
            block = self._resume_block or self.clock.costs.get(pc, 4)
            offsets = [block.address + o for o in block.offsets] + [block.address
                                                                     + block.size_bytes]
            self._until = next(a for a in offsets if a > pc)
            self._until_block = block

    def _supervisor_call(self) -> None:
        state = self.engine.state
        primask, basepri, faultmask = self.engine.masks()
        current = state.execution_priority(primask, basepri, faultmask)
        if state.group_priority(state.priority(Exc.SVCALL)) < current:
            state.pend(Exc.SVCALL)
        else:
            # SVC while it cannot preempt escalates (ARMv7-M B1.5.6).
            self.scs.control.faults.hfsr |= HFSR_FORCED
            state.pend(Exc.HARDFAULT)

    def _breakpoint(self, pc: int) -> int | None:
        instruction = int.from_bytes(self.uc.mem_read(pc, 2), "little")
        if instruction & 0xFF != SEMIHOSTING_BKPT_IMMEDIATE:
            raise self._fault_error(FaultInfo(FaultKind.BREAKPOINT, pc,
                                              detail=f"bkpt 0x{instruction & 0xFF:02x}"))
        request = self.semihosting.handle()
        if request is not None:
            return request.exit_code
        self._pc.set(pc + 2)
        return None

    def _exception_return(self, exc_return: int) -> None:
        # The branch to EXC_RETURN ended its block: settle resolves its penalty.
        self.clock.settle(exc_return & ~1, False)
        engine = self.engine
        returning = engine.current_exception()
        try:
            engine.validate_return(exc_return)
            chained = engine.tail_chain_candidate(returning)
            if chained is not None:
                self.clock.add_cycles(engine.tail_chain(returning, chained, exc_return))
            elif (self.scs.control.sleep_on_exit and exc_return & 0x8
                  and engine.state.active == [returning]):
                engine.state.deactivate(returning)
                self._deferred_return = exc_return
                self.sleeping, self._sleep_pc = True, None
            else:
                self.clock.add_cycles(engine.unstack(returning, exc_return))
        except InvalidExcReturn as invalid:
            block = self.clock.current_block()
            at = block.address + block.offsets[-1] if block else self._pc.get()
            self._escalate(FaultInfo(FaultKind.INVALID_EXC_RETURN, at, invalid.value, str(invalid)))
        except StackingError as error:
            raise self._stacking_fault(error, self._pc.get()) from None

    def _escalate(self, fault: FaultInfo) -> None:
        """Take the architectural fault exception, or raise CpuFault when none can run."""
        self.clock.settle(fault.pc, False)
        self._resume_block = None
        if fault.kind is not FaultKind.STACK_OUTSIDE_SRAM and not self._sp_in_sram():
            fault = FaultInfo(FaultKind.STACK_OUTSIDE_SRAM, fault.pc, fault.address,
                              f"sp 0x{self._sp():08x} is outside SRAM; {fault.kind.value}")
        number = self.engine.fault_exception(fault)
        if number is None:
            raise self._fault_error(fault)
        return_address = self._pc.get() if fault.kind is FaultKind.INVALID_EXC_RETURN else fault.pc
        try:
            self.clock.add_cycles(self.engine.enter(number, return_address))
        except StackingError as error:
            raise self._stacking_fault(error, fault.pc) from None

    def _sp(self) -> int:
        return self._sp_register.get()

    def _sp_in_sram(self) -> bool:
        sram = self.board.sram
        return sram.base < self._sp() <= sram.end

    def _stacking_fault(self, error: StackingError, pc: int) -> CpuFault:
        return self._fault_error(FaultInfo(FaultKind.STACK_OUTSIDE_SRAM, pc,
                                           error.stack_pointer, str(error)))

    def _fault_error(self, fault: FaultInfo) -> CpuFault:
        registers = self.registers()
        registers["pc"] = fault.pc
        return CpuFault(fault.kind, fault.pc, self.describe(fault.pc), registers,
                        fault.address, fault.detail, self.clock.cycles)

    # --- Unicorn hooks (rare events only) ---------------------------------------------

    def _on_interrupt(self, number: int) -> None:
        pc = self._pc.get()
        if number == 2:
            self._pause = Pause.SVC
        elif number == 7:
            self._pause = Pause.BKPT
        elif number == 8 or is_exc_return(pc):
            if self._return_in_hook(pc):
                return
            self._pause = Pause.EXC_RETURN
        elif number == 1:
            self._fault = FaultInfo(FaultKind.UNDEFINED_INSTRUCTION, pc)
            self._pause = Pause.FAULT
        elif number == 4:
            # Unmapped data accesses arrive through the memory hook, so a data abort here
            # is an alignment fault: any unaligned access on ARMv6-M, LDM/STRD on ARMv7-M.
            self._fault = FaultInfo(FaultKind.UNALIGNED_ACCESS, pc,
                                    detail="alignment fault raised by the core")
            self._pause = Pause.FAULT
        else:
            self._fault = FaultInfo(FaultKind.UNMAPPED_FETCH, pc,
                                    detail=f"Unicorn interrupt {number}")
            self._pause = Pause.FAULT
        self.uc.emu_stop()

    def _return_in_hook(self, exc_return: int) -> bool:
        """Return from an exception without leaving emu_start: the return writes PC and
        Unicorn resumes there, saving a stop and a run-loop turn per interrupt (about 9 %
        of a 10 kHz control step, same cycles). A debugger session, sleep-on-exit, a
        single step and a run that must end at an exact address take the stop instead."""
        if self.debug is not None or self._running_exact or self.scs.control.sleep_on_exit:
            return False
        self._exception_return(exc_return | 1)
        self._refresh_stop_flags()
        return True

    def _on_invalid_instruction(self, uc: Uc, _user: object) -> bool:
        pc = self._pc.get()
        previous = int.from_bytes(uc.mem_read(pc - 2, 2), "little") if pc >= 2 else 0
        if previous == WFE:
            self._pause = Pause.SLEEP
        elif previous in _HINTS_AS_NOPS:
            self._pause = Pause.SLEEP if self.engine.state.pending else None
            if self._pause is None:
                return True
        else:
            self._fault = FaultInfo(FaultKind.UNDEFINED_INSTRUCTION, pc)
            self._pause = Pause.FAULT
        return False

    def _on_bad_memory(self, uc: Uc, access: int, address: int, _size: int, _value: int,
                       _user: object) -> bool:
        pc = self._pc.get()
        if access == UC_MEM_FETCH_UNMAPPED and is_exc_return(address):
            self._pc.set(address)
            self._pause = Pause.EXC_RETURN
            return False
        if access == UC_MEM_FETCH_UNMAPPED:
            block = self.clock.current_block()
            source = block.address + block.offsets[-1] if block else pc
            kind = FaultKind.UNMAPPED_FETCH
            detail = f"branch from 0x{source:08x} in {self.describe(source)}"
            pc = address
        elif access == UC_MEM_WRITE_PROT:
            kind, detail = FaultKind.WRITE_TO_FLASH, ""
        elif access == UC_MEM_WRITE_UNMAPPED:
            kind, detail = FaultKind.UNMAPPED_WRITE, ""
        else:
            kind, detail = FaultKind.UNMAPPED_READ, ""
        self._fault = FaultInfo(kind, pc, address, detail)
        self._pause = Pause.FAULT
        return False

    def _stop_run(self, fault: FaultInfo | None) -> None:
        """End the current run from a callback: to replay an access, or for a fault."""
        self._fault = fault
        self._pause = Pause.MMIO if fault is None else Pause.FAULT
        self.uc.emu_stop()
