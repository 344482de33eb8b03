"""Flash, SRAM and the translation hook that keeps SRAM stores on Unicorn's fast path.

In Unicorn 2.1.4 a store takes the fast path only when its TLB entry is not executable
and no memory hook covers the address (``notdirty_write`` clears TLB_NOTDIRTY only
then); with the default CPU TLB the Cortex-M default memory map makes SRAM executable,
so every store went through the slow helper (about 2x slower on store-heavy code).
A virtual TLB with our own fill hook decides permissions instead: flash is read/execute,
SRAM read/write until code is fetched from a page, which then stays executable (so
self-modifying code still invalidates its translations). Memory hooks are registered on
ranges that leave SRAM out.

The fill runs natively (``_tlbfill.c``) when the package build compiled it: Unicorn
refills a peripheral page about once per interrupt, and a Python fill cost a few µs of
every control step. The Python fill below is the fallback and the reference policy.
"""

from __future__ import annotations

import ctypes
import weakref
from pathlib import Path
from typing import Any

from unicorn import (
    UC_HOOK_TLB_FILL,
    UC_MEM_FETCH,
    UC_PROT_ALL,
    UC_PROT_EXEC,
    UC_PROT_READ,
    UC_PROT_WRITE,
    UC_TLB_VIRTUAL,
)
from unicorn.arm_const import UC_ARM_REG_CPSR
from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.board import Board
from cosim.iss.unicorn_calls import add_native_hook, address_of, native_helper

TLB_PAGE_MASK = ~0x3FF  # QEMU's ARM target page is 1 KiB
_IT_STATE_BITS = 0x0600FC00  # CPSR IT[7:0], split over bits 26:25 and 15:10


class NativeFillState(ctypes.Structure):
    """What the native fill reads and counts; field order matches ``fill_state``."""

    _fields_ = (
        ("flash_base", ctypes.c_uint32),
        ("flash_end", ctypes.c_uint32),
        ("sram_base", ctypes.c_uint32),
        ("sram_end", ctypes.c_uint32),
        ("sram_executable", ctypes.c_void_p),
        ("fills", ctypes.c_uint64),
        ("reg_read", ctypes.c_void_p),
        ("reg_write", ctypes.c_void_p),
    )


# The native hook reads its state for as long as the engine lives, whoever still holds
# the MemoryMap: the engine keeps it alive (the binding keeps Python hooks the same way).
_NATIVE_STATES: weakref.WeakKeyDictionary[Any, tuple[object, ...]] = weakref.WeakKeyDictionary()


def _native_fill_library() -> ctypes.CDLL | None:
    return native_helper(Path(__file__).parent, "_tlbfill")


class MemoryMap:
    """Maps a board's memories into ``uc`` and answers its TLB fills.

    ``native`` None picks the native fill when it is built; False forces the Python one.
    """

    def __init__(self, uc: Any, board: Board, native: bool | None = None) -> None:
        self._uc = uc
        self._board = board
        self.executable_sram_pages: set[int] = set()
        self._fills = 0
        # Must follow ctl_set_cpu_model and precede mem_map.
        uc.ctl_set_tlb_mode(UC_TLB_VIRTUAL)
        library = None if native is False else _native_fill_library()
        self.native = library is not None
        if library is not None:
            self._install_native_fill(library)
        else:
            uc.hook_add(UC_HOOK_TLB_FILL, self._on_tlb_fill)
        uc.mem_map(board.flash.base, board.flash.size_bytes, UC_PROT_READ | UC_PROT_EXEC)
        uc.mem_map(board.sram.base, board.sram.size_bytes, UC_PROT_ALL)

    def _install_native_fill(self, library: ctypes.CDLL) -> None:
        board = self._board
        # One byte per SRAM page, owned here for as long as the hook can run.
        self._sram_executable = (ctypes.c_uint8 * -(-board.sram.size_bytes // 1024))()
        state = NativeFillState(
            flash_base=board.flash.base, flash_end=board.flash.end,
            sram_base=board.sram.base, sram_end=board.sram.end,
            sram_executable=ctypes.addressof(self._sram_executable),
            reg_read=address_of(uclib.uc_reg_read), reg_write=address_of(uclib.uc_reg_write))
        self._native_state = state
        _NATIVE_STATES[self._uc] = (state, self._sram_executable)
        add_native_hook(self._uc, UC_HOOK_TLB_FILL, library.tf_fill, state, "TLB fill")

    @property
    def fills(self) -> int:
        """TLB fills answered so far (either implementation)."""
        return int(self._native_state.fills) if self.native else self._fills

    def is_executable_sram_page(self, address: int) -> bool:
        """Whether code has been fetched from the SRAM page holding ``address``."""
        page = address & TLB_PAGE_MASK
        if self.native:
            return bool(self._sram_executable[(page - self._board.sram.base) >> 10])
        return page in self.executable_sram_pages

    def hook_ranges(self) -> list[tuple[int, int]]:
        """Inclusive address ranges for memory hooks: everything but SRAM."""
        sram = self._board.sram
        return [(0, sram.base - 1), (sram.end, 0xFFFFFFFF)]

    def add_memory_hook(self, kind: int, callback: Any) -> list[int]:
        """Register a memory hook on every range but SRAM; returns the handles."""
        return [self._uc.hook_add(kind, callback, None, low, high)
                for low, high in self.hook_ranges()]

    def _on_tlb_fill(self, uc: Any, address: int, access: int, entry: Any, _user: Any) -> bool:
        self._fills += 1
        if access != UC_MEM_FETCH:
            # 2.1.4 restores CPU state for a data fill and can leak IT bits into the next
            # block; a fill happens between blocks' instructions, where IT state is zero.
            cpsr = int(uc.reg_read(UC_ARM_REG_CPSR))
            if cpsr & _IT_STATE_BITS:
                uc.reg_write(UC_ARM_REG_CPSR, cpsr & ~_IT_STATE_BITS)
        page = address & TLB_PAGE_MASK
        entry.paddr = page
        if self._board.sram.contains(address):
            if access == UC_MEM_FETCH or page in self.executable_sram_pages:
                self.executable_sram_pages.add(page)
                entry.perms = UC_PROT_ALL
            else:
                entry.perms = UC_PROT_READ | UC_PROT_WRITE
        elif self._board.flash.contains(address):
            entry.perms = UC_PROT_READ | UC_PROT_EXEC
        else:
            entry.perms = UC_PROT_ALL
        return True
