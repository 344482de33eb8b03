"""The cycle clock: charges every translated block its cost and stops the CPU at a deadline.

Two implementations share one state record (:class:`ClockState`) and one block-cost cache,
so they give identical counts by construction:

* the native one, a C block hook loaded with ctypes (``_cycleclock.c``), keeps Python off
  the per-block path. On a Unicorn rebuilt with cosim's changes (scripts/unicorn_patch.py,
  patch level 8 on) translated code charges each block its cost, a constant in its code,
  and calls the hook only for the rest (the inline clock); ``COSIM_INLINE_CLOCK=0``
  keeps the hook;
* the Python one runs the same logic in a Python block hook, about 100x slower. It is
  chosen when the native library is missing, or forced with ``COSIM_CLOCK=python``.

Costs come from :mod:`cosim.iss.timing.cost_model`, computed once per ``(address, size)``.

Profiling (:meth:`CycleClock.enable_profiling`) makes both hooks count each block's
executions and the taken-branch penalties it incurred, with no Python on the native
path. The rare corrections made in Python (a stop inside a block, a penalty resolved
at a stop) are recorded beside them, so :meth:`CycleClock.execution_counts` gives
per-instruction executions and cycles that add up exactly to the counters.
"""

from __future__ import annotations

import ctypes
import enum
import os
from pathlib import Path
from typing import Any, cast

from unicorn import UC_HOOK_BLOCK, Uc
from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.timing.cost_cache import BlockCostCache
from cosim.iss.timing.cost_model import BlockCost, BlockFlags, CostModel
from cosim.iss.timing.execution_counts import ExecutionCounts
from cosim.iss.unicorn_calls import (
    add_native_hook,
    address_of,
    engine_handle,
    native_helper,
    unicorn_patch_level,
)
from cosim.switches import switch_on

CLOCK_ENV_VAR = "COSIM_CLOCK"
INLINE_CLOCK_ENV_VAR = "COSIM_INLINE_CLOCK"
_INLINE_CLOCK_PATCH_LEVEL = 12
_NO_DEADLINE = (1 << 64) - 1


class StopReason(enum.IntEnum):
    """Why the clock stopped the CPU (mirrors STOP_* in the C source)."""

    NONE = 0
    DEADLINE = 1
    FLAGS = 2
    MISS_FAILED = 3
    REQUESTED = 4  # another thread asked for a stop (request_stop)


class ClockState(ctypes.Structure):
    """The clock's counters, shared with the C hook; field order matches ``clock_state``."""

    _fields_ = (
        ("cycles", ctypes.c_uint64),
        ("instructions", ctypes.c_uint64),
        ("deadline_cycles", ctypes.c_uint64),
        ("block_address", ctypes.c_uint32),
        ("block_size", ctypes.c_uint32),
        ("fallthrough_address", ctypes.c_uint32),
        ("pending_penalty", ctypes.c_uint32),
        ("table", ctypes.c_void_p),
        ("table_mask", ctypes.c_uint32),
        ("attention", ctypes.c_uint32),
        ("stop_requested", ctypes.c_uint32),
        ("stop_reason", ctypes.c_uint32),
        ("stop_flags", ctypes.c_uint32),
        ("pass_once", ctypes.c_uint32),
        ("stop_block_size", ctypes.c_uint32),
        ("emu_stop", ctypes.c_void_p),
        ("miss", ctypes.c_void_p),
        ("table_used", ctypes.c_uint32),
        ("reserved1", ctypes.c_uint32),
        ("profile", ctypes.c_void_p),
        ("pending_profile", ctypes.c_void_p),
        ("records", ctypes.c_void_p),
        ("records_lost", ctypes.c_ssize_t),
    )


_CACHE_LINE_BYTES = 64


def _line_aligned_state() -> ClockState:
    """A zeroed ClockState starting on a cache line, so the fields every translated block
    touches share one line (``from_buffer`` keeps the buffer alive)."""
    buffer = (ctypes.c_char * (ctypes.sizeof(ClockState) + _CACHE_LINE_BYTES))()
    return ClockState.from_buffer(buffer, -ctypes.addressof(buffer) % _CACHE_LINE_BYTES)


def _state_inside_cpu(uc: Uc) -> ClockState | None:
    """A zeroed ClockState in the memory the rebuilt Unicorn keeps for it inside the CPU,
    on a cache line, where translated code reaches it from the env register (the inline
    clock needs that); None when this build has none. The memory lives as long as the
    engine, which the state keeps alive."""
    if unicorn_patch_level() < _INLINE_CLOCK_PATCH_LEVEL:
        return None
    clock_memory = getattr(uclib, "uc_cosim_clock_memory", None)
    if clock_memory is None:
        return None
    memory, size_bytes = ctypes.c_void_p(), ctypes.c_uint32()
    status = clock_memory(engine_handle(uc), ctypes.byref(memory), ctypes.byref(size_bytes))
    if status != 0 or memory.value is None or size_bytes.value < ctypes.sizeof(ClockState):
        return None
    ctypes.memset(memory.value, 0, ctypes.sizeof(ClockState))
    state = ClockState.from_address(memory.value)
    state.__dict__["engine"] = uc
    return state


class _BlockEntry(ctypes.Structure):
    """One slot of the native cost table (``block_entry``)."""

    _fields_ = (
        ("address", ctypes.c_uint32),
        ("size", ctypes.c_uint16),
        ("instructions", ctypes.c_uint16),
        ("cycles", ctypes.c_uint32),
        ("flags", ctypes.c_uint16),
        ("taken_penalty", ctypes.c_uint16),
    )


class _BlockProfile(ctypes.Structure):
    """One slot of the native profile array (``block_profile``)."""

    _fields_ = (
        ("executions", ctypes.c_uint64),
        ("taken_penalty_cycles", ctypes.c_uint64),
    )


_MISS_CALLBACK = ctypes.CFUNCTYPE(
    ctypes.c_int, ctypes.c_uint32, ctypes.c_uint32, ctypes.POINTER(ctypes.c_uint32)
)


def requested_clock_kind(kind: str | None) -> str:
    """``kind``, else ``COSIM_CLOCK``, else "auto"; ValueError unless auto, native or python.

    "python" also sets aside the other native helpers (TLB fill, exception frames), so the
    whole simulator runs its Python reference implementations.
    """
    requested = (kind or os.environ.get(CLOCK_ENV_VAR, "auto")).lower()
    if requested not in ("auto", "native", "python"):
        raise ValueError(f"{CLOCK_ENV_VAR} must be auto, native or python, not {requested!r}")
    return requested


def _native_library() -> ctypes.CDLL | None:
    return native_helper(Path(__file__).parent, "_cycleclock")


class CycleClock:
    """Cycle and instruction counters driven by a block hook (native or Python).

    Counts are in CPU cycles of the core clock. ``deadline_cycles`` stops the CPU before
    the first block that would end past it; the caller then steps to the exact boundary.
    """

    def __init__(self, uc: Uc, costs: BlockCostCache, kind: str | None = None) -> None:
        self._uc = uc
        self.costs = costs
        inside_cpu = _state_inside_cpu(uc)
        self._state_inside_cpu = inside_cpu is not None
        self.state = inside_cpu if inside_cpu is not None else _line_aligned_state()
        self.state.deadline_cycles = _NO_DEADLINE
        self._stop_flags = 0  # mirrors state.stop_flags, which only set_stop_flags writes
        requested = requested_clock_kind(kind)
        library = None if requested == "python" else _native_library()
        if requested == "native" and library is None:
            raise RuntimeError("the native cycle clock is not built (pip install -e . builds it)")
        self.kind = "native" if library is not None else "python"
        self._library = library
        self._miss_callback = _MISS_CALLBACK(self._on_miss)
        # Tails costed in context, by (address, size): the block they were split from.
        self._seeded: dict[tuple[int, int], tuple[int, int]] = {}
        self._hook_handle: int | ctypes.c_size_t | None = None
        self.inline = False  # translated code charges blocks itself (the inline clock)
        # Cycles charged outside translated code, by cause (reset with the counters).
        self.exception_cycles = 0
        self.sleep_cycles = 0
        # Profiling: live counts are in the native profile array or _py_counts; _archive
        # holds counts folded in before their costs changed; _partials counts the stops
        # inside a block by (block address, block size, pc); _settled_penalty_cycles the
        # penalties settle() resolved, by the branch's address.
        self.profiling = False
        self._py_counts: dict[tuple[int, int], list[int]] = {}
        self._py_pending_key: tuple[int, int] | None = None
        self._archive = ExecutionCounts()
        self._partials: dict[tuple[int, int, int], int] = {}
        self._install()

    def _install(self) -> None:
        if self._library is not None:
            self.state.emu_stop = address_of(uclib.uc_emu_stop)
            self.state.miss = ctypes.cast(self._miss_callback, ctypes.c_void_p).value
            if not self._attach_inline():
                self._hook_handle = self._add_native_hook(self._library.cc_block_hook)
        else:
            self._hook_handle = self._uc.hook_add(UC_HOOK_BLOCK, self._on_block_python)

    def _attach_inline(self, profiling: bool = False) -> bool:
        """Switch to the inline clock (counting blocks when ``profiling``) where the
        Unicorn build offers it; whether it did. Drops all translated code."""
        assert self._library is not None
        if not switch_on(INLINE_CLOCK_ENV_VAR) or not self._state_inside_cpu:
            return False
        status = self._library.cc_inline_attach(
            engine_handle(self._uc), ctypes.byref(self.state),
            ctypes.c_void_p(address_of(uclib.uc_cosim_set_clock)), int(profiling))
        if status != 0:
            raise RuntimeError(f"the inline cycle clock could not attach (status {status})")
        self.inline = True
        return True

    def _detach_inline(self) -> None:
        assert self._library is not None and self.inline
        status = self._library.cc_inline_detach(
            engine_handle(self._uc), ctypes.c_void_p(address_of(uclib.uc_cosim_set_clock)))
        if status != 0:
            raise RuntimeError(f"the inline cycle clock could not detach (status {status})")
        self.inline = False

    def _add_native_hook(self, function: Any) -> ctypes.c_size_t:
        return add_native_hook(self._uc, UC_HOOK_BLOCK, function, self.state, "clock")

    def _swap_native_hook(self, function: Any) -> None:
        """Replace the native hook (or the inline clock) by ``function`` (between runs).
        The new one goes in before the old one goes, so translated code never lacks a
        block hook; detaching the inline clock drops all translated code."""
        assert self._library is not None
        handle = self._add_native_hook(function)
        if self.inline:
            self._detach_inline()
        else:
            assert self._hook_handle is not None
            uclib.uc_hook_del(self._uc._uch, self._hook_handle)
        self._hook_handle = handle

    def _restore_plain_clock(self) -> None:
        """From profiling back to the plain inline clock, or to the plain hook."""
        assert self._library is not None
        if self.inline:
            self._attach_inline()
        elif self._attach_inline():
            uclib.uc_hook_del(self._uc._uch, self._hook_handle)
            self._hook_handle = None
        else:
            self._swap_native_hook(self._library.cc_block_hook)

    def close(self) -> None:
        """Remove the hook (or the inline clock) and free the native table."""
        if self._hook_handle is None and not self.inline:
            return
        if self._library is not None:
            if self.inline:
                self._detach_inline()
            else:
                uclib.uc_hook_del(self._uc._uch, self._hook_handle)
            self._library.cc_release(ctypes.byref(self.state))
            self.state.profile = None
        else:
            self._uc.hook_del(self._hook_handle)
        self._hook_handle = None

    def _on_miss(self, address: int, size: int, out: ctypes.Array[ctypes.c_uint32]) -> int:
        try:
            cost = self.costs.get(address, size)
        except Exception:  # a failure here must not unwind through C; the stop reason reports it
            return 1
        out[0] = cost.cycles
        out[1] = cost.instructions
        out[2] = cost.taken_branch_penalty_cycles
        out[3] = int(cost.flags)
        return 0

    def _on_block_python(self, uc: Uc, address: int, size: int, _user: object) -> None:
        # Mirrors cc_block_hook line by line.
        s = self.state
        if s.pending_penalty:
            if address != s.fallthrough_address:
                s.cycles += s.pending_penalty
                if self.profiling and self._py_pending_key is not None:
                    self._py_counts[self._py_pending_key][1] += s.pending_penalty
            s.pending_penalty = 0
        if s.stop_requested:
            s.stop_requested = 0
            s.stop_reason = StopReason.REQUESTED
            s.stop_block_size = size
            uc.emu_stop()
            return
        try:
            cost = self.costs.get(address, size)
        except Exception:
            s.stop_reason = StopReason.MISS_FAILED
            uc.emu_stop()
            return
        if s.pass_once:
            s.pass_once = 0
            s.attention = s.stop_flags
        elif s.cycles + cost.cycles > s.deadline_cycles:
            s.stop_reason = StopReason.DEADLINE
            s.stop_block_size = size
            uc.emu_stop()
            return
        elif int(cost.flags) & s.stop_flags:
            s.stop_reason = StopReason.FLAGS
            s.stop_block_size = size
            uc.emu_stop()
            return
        s.block_address = address
        s.block_size = size
        s.cycles += cost.cycles
        s.instructions += cost.instructions
        if self.profiling:
            key = (address, size)
            counts = self._py_counts.get(key)
            if counts is None:
                counts = self._py_counts[key] = [0, 0]
            counts[0] += 1
            self._py_pending_key = key
        if cost.flags & BlockFlags.COND_BRANCH_END:
            s.pending_penalty = cost.taken_branch_penalty_cycles
            s.fallthrough_address = address + size

    def forget_costs(self) -> None:
        """The code in memory changed: drop every cached block cost, Python and native,
        and every translation (host writes do not invalidate translated code, and the
        inline clock's carries the costs it was made with)."""
        if self.profiling:
            self._checkpoint_profile()
        self.costs.clear()
        self._seeded.clear()
        if self._library is not None:
            self._library.cc_flush(ctypes.byref(self.state))
        cast(Any, self._uc).ctl_flush_tb()  # (the binding's types lack ctl_flush_tb)

    # --- counters -------------------------------------------------------------------

    @property
    def cycles(self) -> int:
        """Cycles charged so far (whole blocks; see :meth:`settle`)."""
        return int(self.state.cycles)

    @property
    def instructions(self) -> int:
        """Instructions charged so far."""
        return int(self.state.instructions)

    def add_cycles(self, cycles: int) -> None:
        """Charge cycles of exception entry, return or tail-chaining (outside any code)."""
        self.state.cycles += cycles
        self.exception_cycles += cycles

    def add_sleep_cycles(self, cycles: int) -> None:
        """Charge cycles spent asleep (WFI/WFE) until the next event."""
        self.state.cycles += cycles
        self.sleep_cycles += cycles

    def set_counters(self, cycles: int, instructions: int) -> None:
        """Overwrite both counters (on reset); the profile restarts with them."""
        self.state.cycles = cycles
        self.state.instructions = instructions
        self.exception_cycles = 0
        self.sleep_cycles = 0
        if self.profiling:
            self._clear_profile()

    def set_deadline(self, cycles: int | None) -> None:
        """Stop before the first block that would end after ``cycles`` (None: never)."""
        self.state.deadline_cycles = _NO_DEADLINE if cycles is None else max(0, cycles)

    def set_stop_flags(self, flags: BlockFlags) -> None:
        """Stop before any block containing an instruction of these kinds."""
        value = int(flags)
        if value == self._stop_flags:
            return  # the hook keeps attention consistent with unchanged flags
        self._stop_flags = value
        self.state.stop_flags = value
        self.state.attention = value | self.state.pass_once

    def request_stop(self) -> None:
        """Stop before the next block (thread-safe: one word written, read by the hook)."""
        self.state.stop_requested = 1

    def clear_stop_request(self) -> None:
        """Forget a request_stop() that has not been served."""
        self.state.stop_requested = 0

    def pass_next_block(self) -> None:
        """Let the next block run whatever the deadline and stop flags say."""
        self.state.pass_once = 1
        self.state.attention = 1

    def take_stop_reason(self) -> StopReason:
        """The reason the hook stopped the CPU in the last run, cleared on reading."""
        reason = StopReason(self.state.stop_reason)
        self.state.stop_reason = StopReason.NONE
        return reason

    def stopped_block(self, pc: int) -> BlockCost:
        """The block the hook refused to enter at ``pc`` (after a DEADLINE or FLAGS stop)."""
        return self.costs.get(pc, self.state.stop_block_size)

    def current_block(self) -> BlockCost | None:
        """The cost record of the block charged last, if any."""
        if self.state.block_size == 0:
            return None
        return self.costs.get(self.state.block_address, self.state.block_size)

    def settle(self, pc: int, stopped_at_block_entry: bool,
               charged: BlockCost | None = None) -> BlockCost | None:
        """Make the counters exact for a stop with the next instruction at ``pc``.

        The hook charges whole blocks on entry. When the CPU stopped inside the charged
        block, only the instructions before ``pc`` ran; a pending taken-branch penalty is
        resolved against ``pc`` as the next fetch address. ``charged``: the caller's
        :meth:`current_block`, when it has asked already.
        """
        s = self.state
        block = None if stopped_at_block_entry else (
            charged if charged is not None else self.current_block())
        if block is not None and block.address <= pc < block.address + block.size_bytes:
            # Only the instructions before pc ran, so the block's final branch did not
            # either; the block is over as far as the counters go.
            s.pending_penalty = 0
            if self.profiling:
                key = (block.address, block.size_bytes, pc)
                self._partials[key] = self._partials.get(key, 0) + 1
            s.cycles = s.cycles - block.cycles + block.cycles_before(pc)
            s.instructions = s.instructions - block.instructions + block.instructions_before(pc)
            s.block_size = 0
            return block
        if s.pending_penalty:
            if pc != s.fallthrough_address:
                s.cycles += s.pending_penalty
                if self.profiling and s.block_size:
                    # The branch ending the block charged last was taken.
                    owner = self.costs.get(s.block_address, s.block_size)
                    self._archive.add_block(owner, 0, s.pending_penalty)
            s.pending_penalty = 0
        return None

    def prepare_resume(self, pc: int, block: BlockCost | None, until: int) -> None:
        """Before resuming at ``pc`` inside ``block``: cost the block Unicorn will
        translate from there (to ``until`` when that lies inside, else to the end) in the
        original block's context, so counts, stops and located accesses stay exact."""
        if block is None or not block.address < pc < block.address + block.size_bytes:
            return
        end = block.address + block.size_bytes
        if pc < until < end:
            end = until
        key = (pc, end - pc)
        if self._seeded.get(key) == (block.address, block.size_bytes):
            return  # the same split as before: already costed in this context
        self._seeded[key] = (block.address, block.size_bytes)
        tail = block.tail(pc, end)
        if self.profiling:
            previous = self.costs.peek(pc, end - pc)
            if previous is not None and previous != tail:
                # Counts so far were charged at the old cost: fold them in at that cost.
                self._checkpoint_profile()
        self.costs.seed(tail)
        if self._library is not None:
            status = self._library.cc_store(
                ctypes.byref(self.state), tail.address, tail.size_bytes, tail.cycles,
                tail.instructions, tail.taken_branch_penalty_cycles, int(tail.flags))
            if status < 0:
                raise RuntimeError(f"the native clock could not store a block at {pc:#x}")
            if status == 1 and self.inline:
                # The inline clock bakes costs into translated code: retranslate.
                self._uc.ctl_remove_cache(tail.address, tail.address + tail.size_bytes)

    # --- profiling ------------------------------------------------------------------

    def enable_profiling(self) -> None:
        """Count block executions from now on, from zero (call between runs)."""
        if self._library is not None and not self.profiling:
            if self._library.cc_profile_enable(ctypes.byref(self.state)) != 0:
                raise MemoryError("the native clock could not allocate its profile")
            if not (self.inline and self._attach_inline(profiling=True)):
                self._swap_native_hook(self._library.cc_block_hook_profiled)
        s = self.state
        self._py_pending_key = (int(s.block_address), int(s.block_size)) if s.block_size else None
        self.profiling = True
        self._clear_profile()

    def disable_profiling(self) -> None:
        """Stop counting and drop the counts (call between runs)."""
        if self._library is not None and self.profiling:
            self._restore_plain_clock()
            self._library.cc_profile_disable(ctypes.byref(self.state))
        self.profiling = False
        self._clear_profile()

    def _clear_profile(self) -> None:
        if self._library is not None:
            self._library.cc_profile_clear(ctypes.byref(self.state))
        for counts in self._py_counts.values():
            counts[0] = counts[1] = 0
        self._archive = ExecutionCounts()
        self._partials.clear()

    def _live_counts(self) -> ExecutionCounts:
        """The hook's counts and the recorded stops inside blocks, at today's costs."""
        out = ExecutionCounts()
        if self._library is not None:
            s = self.state
            if self.inline and (self._library.cc_profile_fold(ctypes.byref(s)) != 0
                                or s.records_lost):
                raise MemoryError("the inline clock ran out of memory for its profile "
                                  "records: the counts are incomplete")
            if s.table and s.profile:
                capacity = s.table_mask + 1
                table = (_BlockEntry * capacity).from_address(s.table)
                profile = (_BlockProfile * capacity).from_address(s.profile)
                for entry, counts in zip(table, profile, strict=True):
                    if entry.size and (counts.executions or counts.taken_penalty_cycles):
                        out.add_block(self.costs.get(entry.address, entry.size),
                                      counts.executions, counts.taken_penalty_cycles)
        else:
            for (address, size), (executions, taken) in self._py_counts.items():
                if executions or taken:
                    out.add_block(self.costs.get(address, size), executions, taken)
        for (address, size, pc), times in self._partials.items():
            out.remove_tail(self.costs.get(address, size), pc, times)
        return out

    def _checkpoint_profile(self) -> None:
        """Fold the live counts into the archive and zero them (costs are about to change)."""
        live = self._live_counts()
        self._archive.merge(live)
        if self._library is not None:
            self._library.cc_profile_clear(ctypes.byref(self.state))
        for counts in self._py_counts.values():
            counts[0] = counts[1] = 0
        self._partials.clear()

    def execution_counts(self) -> ExecutionCounts:
        """Executions and cycles per instruction since profiling began (or the last reset).

        Their sums equal :attr:`instructions` and :attr:`cycles` minus
        :attr:`exception_cycles` and :attr:`sleep_cycles` whenever the CPU is stopped.
        """
        if not self.profiling:
            raise RuntimeError("profiling is not enabled: call enable_profiling() first")
        out = self._archive.copy()
        out.merge(self._live_counts())
        return out


def clock_for(uc: Uc, model: CostModel, kind: str | None = None) -> CycleClock:
    """A cycle clock on ``uc`` using ``model``; ``kind`` is auto, native or python."""
    return CycleClock(uc, BlockCostCache(uc, model), kind)


__all__ = ["CLOCK_ENV_VAR", "BlockCostCache", "ClockState", "CycleClock", "ExecutionCounts",
           "StopReason", "clock_for", "requested_clock_kind"]
