"""Exception entry, return and tail-chaining, done by the host (Unicorn performs none).

Follows the ARMv7-M architecture manual's pseudocode: PushStack/ExceptionTaken (B1.5.6),
ExceptionReturn/PopStack (B1.5.8) and tail-chaining (B1.5.12). Register writes are
ordered so QEMU's banked stack pointer stays consistent: CONTROL.SPSEL only swaps the
live SP in thread mode, so entry writes CONTROL before IPSR and return writes IPSR first.
"""

from __future__ import annotations

import ctypes
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from unicorn.arm_const import (
    UC_ARM_REG_APSR_NZCV,
    UC_ARM_REG_BASEPRI,
    UC_ARM_REG_CONTROL,
    UC_ARM_REG_FAULTMASK,
    UC_ARM_REG_FPSCR,
    UC_ARM_REG_LR,
    UC_ARM_REG_MSP,
    UC_ARM_REG_PC,
    UC_ARM_REG_PRIMASK,
    UC_ARM_REG_PSP,
    UC_ARM_REG_R0,
    UC_ARM_REG_R1,
    UC_ARM_REG_R2,
    UC_ARM_REG_R3,
    UC_ARM_REG_R12,
    UC_ARM_REG_S0,
    UC_ARM_REG_XPSR,
)
from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.board import Board
from cosim.iss.fast_return import fast_paths_enabled
from cosim.iss.faults import FaultInfo, FaultKind
from cosim.iss.register_batch import CoreRegister, RegisterBatch
from cosim.iss.system.exception_state import THREAD_PRIORITY, Exc, ExceptionState
from cosim.iss.system.scb import (
    CFSR_BFARVALID,
    CFSR_IBUSERR,
    CFSR_INVPC,
    CFSR_PRECISERR,
    CFSR_UNALIGNED,
    CFSR_UNDEFINSTR,
    HFSR_FORCED,
    SystemControl,
)
from cosim.iss.unicorn_calls import (
    MEM_READ,
    MEM_WRITE,
    address_of,
    bare_function,
    engine_handle,
    native_helper,
)

BASIC_FRAME_BYTES = 0x20
EXTENDED_FRAME_BYTES = 0x68  # basic frame + s0-s15, FPSCR and a reserved word
XPSR_T = 1 << 24
XPSR_REALIGNED = 1 << 9
XPSR_EPSR_IT_MASK = (0x3 << 25) | (0x3F << 10)
CONTROL_SPSEL = 1 << 1
CONTROL_FPCA = 1 << 2
EXC_RETURN_BASE = 0xFFFFFFE0
VALID_EXC_RETURNS = (0xFFFFFFF1, 0xFFFFFFF9, 0xFFFFFFFD)
VALID_FP_EXC_RETURNS = (0xFFFFFFE1, 0xFFFFFFE9, 0xFFFFFFED)
INFINITE_LOOP = 0xE7FE  # "b ." : the shape of a missing handler
_NZCV_MASK = 0xF000_0000  # APSR.NZCV as Unicorn reads and writes it, in place

_FRAME_REGS = (UC_ARM_REG_R0, UC_ARM_REG_R1, UC_ARM_REG_R2, UC_ARM_REG_R3, UC_ARM_REG_R12,
               UC_ARM_REG_LR)
_FP_REGS = tuple(UC_ARM_REG_S0 + i for i in range(16))


# Which architectural fault a detected fault becomes, and its CFSR bits (ARMv7-M B3.2.15).
FAULT_CLASSES = {
    FaultKind.UNMAPPED_READ: (Exc.BUSFAULT, CFSR_PRECISERR | CFSR_BFARVALID),
    FaultKind.UNMAPPED_WRITE: (Exc.BUSFAULT, CFSR_PRECISERR | CFSR_BFARVALID),
    FaultKind.WRITE_TO_FLASH: (Exc.BUSFAULT, CFSR_PRECISERR | CFSR_BFARVALID),
    FaultKind.UNMAPPED_FETCH: (Exc.BUSFAULT, CFSR_IBUSERR),
    FaultKind.UNDEFINED_INSTRUCTION: (Exc.USAGEFAULT, CFSR_UNDEFINSTR),
    FaultKind.UNALIGNED_ACCESS: (Exc.USAGEFAULT, CFSR_UNALIGNED),
    FaultKind.INVALID_EXC_RETURN: (Exc.USAGEFAULT, CFSR_INVPC),
}


def is_exc_return(address: int) -> bool:
    """True when a branch target is in the EXC_RETURN range (0xFFFFFFE0-0xFFFFFFFF)."""
    return (address & EXC_RETURN_BASE) == EXC_RETURN_BASE


class StackingError(Exception):
    """The exception frame would lie outside SRAM (the stack pointer left it)."""

    def __init__(self, stack_pointer: int) -> None:
        super().__init__(f"exception frame at 0x{stack_pointer:08x} is outside SRAM")
        self.stack_pointer = stack_pointer


class InvalidExcReturn(Exception):
    """A handler returned with a value the architecture does not allow."""

    def __init__(self, value: int) -> None:
        super().__init__(f"invalid EXC_RETURN 0x{value:08x}")
        self.value = value


class NativeFrameConfig(ctypes.Structure):
    """What the native frames (``_frames.c``) need; field order matches ``frame_config``."""

    _fields_ = (
        ("reg_read_batch", ctypes.c_void_p),
        ("reg_write_batch", ctypes.c_void_p),
        ("mem_read", ctypes.c_void_p),
        ("mem_write", ctypes.c_void_p),
        ("sram_base", ctypes.c_uint32),
        ("sram_end", ctypes.c_uint32),
        ("has_fpu", ctypes.c_uint32),
        ("mode_ids", ctypes.c_int * 4),
        ("frame_ids", ctypes.c_int * 6),
        ("fp_ids", ctypes.c_int * 17),
        ("sp_ids", ctypes.c_int * 2),
        ("xpsr_id", ctypes.c_int),
        ("control_id", ctypes.c_int),
        ("lr_id", ctypes.c_int),
        ("pc_id", ctypes.c_int),
        ("nzcv_id", ctypes.c_int),
        ("mask_ids", ctypes.c_int * 3),
    )


def _native_frames_library() -> ctypes.CDLL | None:
    library = native_helper(Path(__file__).parent, "_frames")
    if library is not None:
        word, pointer = ctypes.c_uint32, ctypes.c_void_p
        library.fr_enter.argtypes = (pointer, pointer, word, word, word, word, pointer)
        library.fr_return.argtypes = (pointer, pointer, word, pointer)
        signed = ctypes.c_int32
        library.fr_take.argtypes = (pointer, pointer, signed, signed, word, word, word, word,
                                    word, word, word, pointer)
        for function in (library.fr_enter, library.fr_return, library.fr_take):
            function.restype = ctypes.c_int
        return library
    return None


_FRAME_OK, _FRAME_OUTSIDE_SRAM, _NOT_PREEMPTING = 0, 1, 3


@dataclass(frozen=True)
class ExceptionCosts:
    """Cycles charged by the engine (from the cores' TRMs)."""

    entry_cycles: int
    return_cycles: int
    tail_chain_cycles: int


class ExceptionEngine:
    """Takes exceptions and returns from them on a Unicorn Cortex-M core."""

    def __init__(self, uc: Any, board: Board, state: ExceptionState, scb: SystemControl,
                 costs: ExceptionCosts, *, native: bool = True) -> None:
        self._uc = uc
        self._board = board
        self._valid_returns = frozenset(
            VALID_EXC_RETURNS + (VALID_FP_EXC_RETURNS if board.has_fpu else ()))
        self.state = state
        self.scb = scb
        self.costs = costs
        self._masks = RegisterBatch(uc, [UC_ARM_REG_PRIMASK, UC_ARM_REG_BASEPRI,
                                         UC_ARM_REG_FAULTMASK])
        self._mode = RegisterBatch(uc, [UC_ARM_REG_CONTROL, UC_ARM_REG_XPSR, UC_ARM_REG_MSP,
                                        UC_ARM_REG_PSP])
        self._frame = RegisterBatch(uc, _FRAME_REGS)
        self._fp_context = RegisterBatch(uc, [*_FP_REGS, UC_ARM_REG_FPSCR])
        self._xpsr = CoreRegister(uc, UC_ARM_REG_XPSR)
        self._pc = CoreRegister(uc, UC_ARM_REG_PC)
        # Entry, tail-chain and return each write their registers in one call, in the
        # order the architecture needs (stack pointer and CONTROL before the branch);
        # NZCV last, written with its own value, rebuilds QEMU's hflags (DESIGN.md).
        branch = [UC_ARM_REG_XPSR, UC_ARM_REG_LR, UC_ARM_REG_PC, UC_ARM_REG_APSR_NZCV]
        self._branch = RegisterBatch(uc, branch)
        self._enter_on = {use_psp: RegisterBatch(uc, [sp, UC_ARM_REG_CONTROL, *branch])
                          for use_psp, sp in ((False, UC_ARM_REG_MSP), (True, UC_ARM_REG_PSP))}
        self._return_on = {use_psp: RegisterBatch(uc, [UC_ARM_REG_XPSR, UC_ARM_REG_CONTROL, sp,
                                                       *_FRAME_REGS, UC_ARM_REG_PC,
                                                       UC_ARM_REG_APSR_NZCV])
                           for use_psp, sp in ((False, UC_ARM_REG_MSP), (True, UC_ARM_REG_PSP))}
        self._frame_buffer = ctypes.create_string_buffer(EXTENDED_FRAME_BYTES)
        self._handle = engine_handle(uc)
        self._native = _native_frames_library() if native else None
        # The mask test and the entry in one call; COSIM_FASTIO=0 keeps the test in
        # Python and calls fr_enter (the parity tests compare the two).
        self._native_take = self._native is not None and fast_paths_enabled()
        self._priority_mask = state.priority_mask  # (the board fixes the priority bits)
        if self._native is not None:
            self._native_config = self._frame_config()
            self._frame_out = ctypes.c_uint32()
            # Converted once: every entry and return passes the same three pointers.
            self._native_pointers = (self._handle, ctypes.addressof(self._native_config),
                                     ctypes.addressof(self._frame_out))
            # fr_take without argtypes: ctypes then converts each int in C, where argtypes
            # call a converter per argument (twelve of them on every wake). The pointers
            # go as ctypes objects; every other argument is a 32-bit value.
            self._take = bare_function(self._native.fr_take)
            self._take_pointers = (self._handle, ctypes.c_void_p(self._native_pointers[1]),
                                   ctypes.c_void_p(self._native_pointers[2]))
        self._vectors: dict[tuple[int, int], int] = {}

    @property
    def native(self) -> bool:
        """Whether frames are stacked and popped by the native helper."""
        return self._native is not None

    def native_frames(self) -> Any:
        """The loaded _frames library, or None (frames in Python)."""
        return self._native

    def native_frame_config_address(self) -> int:
        """The address of the frame configuration the native helper is called with."""
        return int(self._native_pointers[1])

    def valid_returns(self) -> frozenset[int]:
        """The EXC_RETURN values this core accepts."""
        return self._valid_returns

    def _frame_config(self) -> NativeFrameConfig:
        sram = self._board.sram
        config = NativeFrameConfig(
            reg_read_batch=address_of(uclib.uc_reg_read_batch),
            reg_write_batch=address_of(uclib.uc_reg_write_batch),
            mem_read=address_of(uclib.uc_mem_read), mem_write=address_of(uclib.uc_mem_write),
            sram_base=sram.base, sram_end=sram.end, has_fpu=int(self._board.has_fpu),
            xpsr_id=UC_ARM_REG_XPSR, control_id=UC_ARM_REG_CONTROL, lr_id=UC_ARM_REG_LR,
            pc_id=UC_ARM_REG_PC, nzcv_id=UC_ARM_REG_APSR_NZCV)
        config.mode_ids[:] = [UC_ARM_REG_CONTROL, UC_ARM_REG_XPSR, UC_ARM_REG_MSP,
                              UC_ARM_REG_PSP]
        config.frame_ids[:] = list(_FRAME_REGS)
        config.fp_ids[:] = [*_FP_REGS, UC_ARM_REG_FPSCR]
        config.sp_ids[:] = [UC_ARM_REG_MSP, UC_ARM_REG_PSP]
        config.mask_ids[:] = [UC_ARM_REG_PRIMASK, UC_ARM_REG_BASEPRI, UC_ARM_REG_FAULTMASK]
        return config

    def _native_call(self, function: Any, *arguments: int) -> None:
        handle, config, frame_out = self._native_pointers
        status = function(handle, config, *arguments, frame_out)
        if status != _FRAME_OK:
            self._native_failed(status)

    def _native_failed(self, status: int) -> None:
        if status == _FRAME_OUTSIDE_SRAM:
            raise StackingError(self._frame_out.value)
        raise RuntimeError(f"Unicorn refused a register access stacking a frame ({status})")

    # --- queries ------------------------------------------------------------------

    def masks(self) -> tuple[int, int, int]:
        """(PRIMASK, BASEPRI, FAULTMASK) as the firmware set them."""
        primask, basepri, faultmask = self._masks.read()
        return primask, basepri, faultmask

    def preempting(self) -> int | None:
        """The pending exception that would be taken now, or None."""
        if not self.state.pending:
            return None  # the common case: no register reads at all
        return self.state.preempting(*self.masks())

    def take_preempting(self, return_address: int | None) -> tuple[int, int, int] | None:
        """Enter the pending exception that preempts now, returning to ``return_address``
        (None: the current PC): ``(number, cycles charged, handler address)``, or None
        when none preempts.

        Natively, reading the mask registers (and PC), the test and the stacking are one
        call (``fr_take``, the same decision as :meth:`ExceptionState.preempting`)."""
        state, native = self.state, self._native
        if not state.pending:
            return None  # (after an entry, the loop asks again)
        if not self._native_take or native is None:
            number = self.preempting()
            if number is None:
                return None
            at = self._pc.get() if return_address is None else return_address
            return number, self.enter(number, at), self.vector(number) & ~1
        number = state.highest_pending()
        if number is None:
            return None
        # The execution priority without the masks: no active exception is the usual case.
        active = state.execution_priority(0, 0, 0) if state.active else THREAD_PRIORITY
        handler = self.vector(number)
        handle, config, frame_out = self._take_pointers
        status = self._take(
            handle, config, state.group_priority(state.priority(number)), active,
            self._priority_mask, state.prigroup, number, return_address is None,
            return_address or 0, handler, (self.scb.ccr >> 9) & 1, frame_out)
        if status == _NOT_PREEMPTING:
            return None
        if status != _FRAME_OK:
            self._native_failed(status)
        state.activate(number)
        return number, self.costs.entry_cycles, handler & ~1

    def pending_but_masked(self) -> bool:
        """An enabled exception is pending but the execution priority holds it off."""
        if not self.state.pending:
            return False  # the common case, as in preempting
        return self.state.highest_pending() is not None and self.preempting() is None

    def vector(self, number: int) -> int:
        """The handler address of exception ``number`` from the table at VTOR."""
        vtor = self.scb.vtor
        key = (vtor, number)
        cached = self._vectors.get(key)
        if cached is not None:
            return cached
        handler = int.from_bytes(self._uc.mem_read(vtor + 4 * number, 4), "little")
        # Firmware cannot write flash, and a debugger's writes call forget_vectors.
        if self._board.flash.contains(vtor):
            self._vectors[key] = handler
        return handler

    def forget_vectors(self) -> None:
        """Drop the cached vector table (after a debugger rewrote memory)."""
        self._vectors.clear()

    def has_handler(self, number: int) -> bool:
        """False when the vector is empty or points at a bare ``b .`` loop."""
        target = self.vector(number) & ~1
        if target == 0:
            return False
        try:
            return int.from_bytes(self._uc.mem_read(target, 2), "little") != INFINITE_LOOP
        except Exception:
            return False

    def fault_exception(self, fault: FaultInfo) -> int | None:
        """The fault exception to take for ``fault``, with CFSR/HFSR/BFAR set; None when
        no handler can run it (none present, or it cannot preempt: lockup)."""
        klass = FAULT_CLASSES.get(fault.kind)
        if klass is None:
            return None
        number, cfsr_bits = klass
        state = self.state
        current = state.execution_priority(*self.masks())
        if not (state.is_enabled(number) and state.priority(number) < current):
            number = Exc.HARDFAULT  # escalation: the configurable fault is off or too low
        if state.priority(number) >= current or not self.has_handler(number):
            return None
        faults = self.scb.faults
        faults.cfsr |= cfsr_bits
        if cfsr_bits & CFSR_BFARVALID and fault.address is not None:
            faults.bfar = fault.address
        if number == Exc.HARDFAULT:
            faults.hfsr |= HFSR_FORCED
        return number

    # --- entry --------------------------------------------------------------------

    def enter(self, number: int, return_address: int) -> int:
        """Stack a frame and branch to the handler of ``number``; returns cycles charged."""
        native = self._native
        if native is not None:
            # _native_call inlined: entry is on every interrupt's path.
            handle, config, frame_out = self._native_pointers
            status = native.fr_enter(handle, config, number, return_address,
                                     self.vector(number), (self.scb.ccr >> 9) & 1, frame_out)
            if status != _FRAME_OK:
                self._native_failed(status)
            self.state.activate(number)
            return self.costs.entry_cycles
        control, xpsr, msp, psp = self._mode.read()
        thread_mode = (xpsr & 0x1FF) == 0
        use_psp = thread_mode and bool(control & CONTROL_SPSEL)
        fp_frame = self._board.has_fpu and bool(control & CONTROL_FPCA)
        frame_bytes = EXTENDED_FRAME_BYTES if fp_frame else BASIC_FRAME_BYTES
        sp = psp if use_psp else msp
        realign = bool(sp & 4) and bool(self.scb.ccr & (1 << 9))
        frame = (sp - frame_bytes) & ~(4 if realign else 0)
        if not (self._board.sram.contains(frame) and frame + frame_bytes <= self._board.sram.end):
            raise StackingError(frame)

        stacked_xpsr = xpsr | (XPSR_REALIGNED if realign else 0)
        words = [*self._frame.read(), return_address & ~1, stacked_xpsr & 0xFFFFFFFF]
        if fp_frame:
            words += [*self._fp_context.read(), 0]
        struct.pack_into(f"<{len(words)}I", self._frame_buffer, 0, *words)
        if MEM_WRITE(self._handle, ctypes.c_uint64(frame), self._frame_buffer,
                     ctypes.c_uint64(4 * len(words))) != 0:
            raise StackingError(frame)

        exc_return = 0xFFFFFFF1 if not thread_mode else (0xFFFFFFFD if use_psp else 0xFFFFFFF9)
        if fp_frame:
            exc_return &= ~0x10
        new_xpsr = (xpsr & ~XPSR_EPSR_IT_MASK & ~0x1FF) | XPSR_T | number
        self._enter_on[use_psp].write([frame, control & ~(CONTROL_SPSEL | CONTROL_FPCA),
                                       *self._branch_values(number, new_xpsr, exc_return)])
        self.state.activate(number)
        return self.costs.entry_cycles

    def _branch_values(self, number: int, xpsr: int, exc_return: int) -> list[int]:
        # Bit 0 of a PC written through Unicorn selects Thumb state, which M-profile
        # code always runs in.
        return [xpsr, exc_return, self.vector(number) | 1, xpsr & _NZCV_MASK]

    def _branch_to_handler(self, number: int, xpsr_without_ipsr: int, exc_return: int) -> None:
        self._branch.write(self._branch_values(number, xpsr_without_ipsr | number, exc_return))
        self.state.activate(number)

    # --- return -------------------------------------------------------------------

    def validate_return(self, exc_return: int) -> None:
        """Raise InvalidExcReturn unless ``exc_return`` is allowed here."""
        if exc_return not in self._valid_returns or not self.state.active:
            raise InvalidExcReturn(exc_return)

    def tail_chain_candidate(self, returning: int) -> int | None:
        """The exception that would tail-chain if ``returning`` finished now."""
        if not self.state.pending:
            return None  # nothing could chain: the common return
        active = self.state.active
        self.state.active = [n for n in active if n != returning]
        try:
            return self.preempting()
        finally:
            self.state.active = active

    def tail_chain(self, returning: int, next_number: int, exc_return: int) -> int:
        """Finish ``returning`` and enter ``next_number`` on the same frame; returns cycles."""
        self.state.deactivate(returning)
        xpsr = self._xpsr.get()
        self._branch_to_handler(next_number, xpsr & ~0x1FF, exc_return)
        return self.costs.tail_chain_cycles

    def unstack(self, returning: int, exc_return: int) -> int:
        """Return from ``returning`` by popping its frame; returns cycles charged."""
        self.state.deactivate(returning)
        if self._native is not None:
            self._native_call(self._native.fr_return, exc_return)
            return self.costs.return_cycles
        to_thread = bool(exc_return & 0x8)
        use_psp = bool(exc_return & 0x4)
        fp_frame = not exc_return & 0x10
        control, _xpsr, msp, psp = self._mode.read()
        frame = psp if use_psp else msp
        frame_bytes = EXTENDED_FRAME_BYTES if fp_frame else BASIC_FRAME_BYTES
        if not (self._board.sram.contains(frame) and frame + frame_bytes <= self._board.sram.end):
            raise StackingError(frame)
        # One read into a buffer kept for it: the binding's mem_read builds objects per call.
        if MEM_READ(self._handle, ctypes.c_uint64(frame), self._frame_buffer,
                    ctypes.c_uint64(frame_bytes)) != 0:
            raise StackingError(frame)
        words = struct.unpack_from(f"<{frame_bytes // 4}I", self._frame_buffer)
        stacked_xpsr = words[7]
        new_sp = frame + frame_bytes + (4 if stacked_xpsr & XPSR_REALIGNED else 0)
        ipsr = 0 if to_thread else stacked_xpsr & 0x1FF
        xpsr = (stacked_xpsr & ~0x1FF & ~XPSR_REALIGNED) | ipsr | XPSR_T
        control = (control & ~(CONTROL_SPSEL | CONTROL_FPCA))
        if to_thread and use_psp:
            control |= CONTROL_SPSEL
        if fp_frame:
            control |= CONTROL_FPCA
            self._fp_context.write(words[8:25])
        # IPSR first: only in thread mode does CONTROL.SPSEL swap the live stack pointer.
        self._return_on[use_psp].write([xpsr, control, new_sp, *words[:6], words[6] | 1,
                                        xpsr & _NZCV_MASK])
        return self.costs.return_cycles

    def current_exception(self) -> int:
        """IPSR: the exception being handled, 0 in thread mode."""
        return self._xpsr.get() & 0x1FF


__all__ = ["Exc", "ExceptionCosts", "ExceptionEngine", "InvalidExcReturn", "StackingError",
           "is_exc_return"]
