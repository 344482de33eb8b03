"""Timed register writes timed in C (``_timedwrite.c``) and applied by Python.

A DAC's DR write must take effect at the exact cycle of the storing instruction.
:class:`~cosim.iss.mmio_access.MmioAccesses` finds that cycle from the registers in
Python (the block's candidate stores, :mod:`cosim.iss.access_locator`); for a DAC the
native fast path (:mod:`cosim.sync.fastio`) does not serve (its plant has modes or is
traced at every synchronisation, as the disk drive's is), the same rule runs here in C,
and Python is called once with the cycle and the value: ``MmioAccesses.apply_timed_write``
then does what the Python callback would have done after timing the access. What C
cannot time (several matching stores outside an IT block, LDM/STRD-type stores), a
replay and every other register take the Python callback as before, so the run is the
same either way (``COSIM_NATIVE_TIMING=0`` or ``COSIM_FASTIO=0`` keep Python;
tests/testbenches/test_disk_fast_paths.py compares). A plain DAC's DR store is then
applied by the DAC itself in one call (``COSIM_DIRECT_DAC=0``: through the device's
layers, the same run). A C function may apply a served word's stores itself
(:meth:`TimedWrites.apply_natively`: the DAC store of :mod:`cosim.sync.native_turn`), the
Python apply taking what it leaves.

A block's plan (its stores, their address operands and cost prefixes) is handed to C
once and dropped whenever the block costs it was built from may change: the code
changes, or the clock seeds a block's cost in another context (a block resumed
mid-way).
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

from unicorn.unicorn_py3.unicorn import uclib

from cosim.iss.bus import PAGE_BYTES
from cosim.iss.cpu import Cpu
from cosim.iss.peripherals.dac import Dac
from cosim.iss.raw_callbacks import NativeMmio, native_mmio
from cosim.iss.timing.clock import ClockState
from cosim.iss.unicorn_calls import address_of, check_layouts, engine_handle, native_helper
from cosim.switches import switch_on
from cosim.sync.access_plans import MAX_CANDIDATES, Candidate, block_plan

PLAN_SLOTS = 64
MAX_REGISTERS = 8
_PLAN = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_uint32, ctypes.c_uint32)
_APPLY = ctypes.CFUNCTYPE(None, ctypes.c_uint64, ctypes.c_uint64, ctypes.c_uint64)


class _Plan(ctypes.Structure):
    """``tw_plan``: a block's stores (count = stores + 1; 0 marks a free slot)."""

    _fields_ = (
        ("block_address", ctypes.c_uint32), ("block_size", ctypes.c_uint32),
        ("count", ctypes.c_uint32), ("usable", ctypes.c_uint32),
        ("block_cycles", ctypes.c_uint32), ("it_block", ctypes.c_uint32),
        ("reserved0", ctypes.c_uint32), ("reserved1", ctypes.c_uint32),
        ("candidates", Candidate * MAX_CANDIDATES),
    )


class TimedWriteRegion(ctypes.Structure):
    """``tw_region`` of _timedwrite.c: one MMIO page whose timed words C times."""

    _fields_ = (
        ("py_read", ctypes.c_void_p), ("py_write", ctypes.c_void_p),
        ("uc", ctypes.c_void_p), ("reg_read", ctypes.c_void_p),
        ("clock_cycles", ctypes.c_void_p), ("block_address", ctypes.c_void_p),
        ("block_size", ctypes.c_void_p), ("plan", ctypes.c_void_p), ("apply", ctypes.c_void_p),
        ("page", ctypes.c_uint64),
        ("replay_pending", ctypes.c_uint32), ("registers", ctypes.c_uint32),
        ("offsets", ctypes.c_uint32 * MAX_REGISTERS),
        ("native_accesses", ctypes.c_uint64), ("python_accesses", ctypes.c_uint64),
        ("native_apply", ctypes.c_void_p * MAX_REGISTERS),
        ("native_state", ctypes.c_void_p * MAX_REGISTERS),
        ("native_applied", ctypes.c_uint64),
        ("plans", _Plan * PLAN_SLOTS),
    )


def timing_library() -> ctypes.CDLL | None:
    """``_timedwrite`` when built and not switched off (``COSIM_NATIVE_TIMING=0`` or
    ``COSIM_FASTIO=0``), else None."""
    if not (switch_on("COSIM_FASTIO") and switch_on("COSIM_NATIVE_TIMING")):
        return None
    library = native_helper(Path(__file__).resolve().parent, "_timedwrite")
    if library is None:
        return None
    check_layouts(library, "_timedwrite.c", {"tw_sizeof_region": TimedWriteRegion})
    library.tw_set_plan.argtypes = [ctypes.c_void_p, *(ctypes.c_uint32,) * 6,
                                    ctypes.c_void_p]
    library.tw_forget_plans.argtypes = [ctypes.c_void_p]
    return library


def direct_stores_enabled() -> bool:
    """Whether a DAC's C-timed DR store is applied by the DAC in one call
    (``Dac.direct_dr_store``) rather than through ``MmioAccesses.apply_timed_write`` and
    the device's layers (``COSIM_DIRECT_DAC=0``: the layers; the same run either way)."""
    return switch_on("COSIM_DIRECT_DAC")


class TimedWrites:
    """The C-timed write registers of one Simulation's devices (``serve`` them before the
    CPU attaches them; :meth:`native_pages` is then the pages' lookup)."""

    def __init__(self, library: ctypes.CDLL, cpu: Cpu) -> None:
        self._lib = library
        self._cpu = cpu
        self._regions: dict[int, TimedWriteRegion] = {}
        # Per page, by offset: a register whose device applies the store in one call.
        self._directs: dict[int, dict[int, Any]] = {}
        self._kept: list[Any] = [cpu.clock.state]
        self._plan_callback = _PLAN(self._plan)
        clock = cpu.clock
        # The plans hold block costs: they go when a cost changes.
        clock.costs.on_change(self.forget_plans)
        cpu.mmio.on_code_change(self.forget_plans)

    def _region(self, page: int) -> TimedWriteRegion:
        region = self._regions.get(page)
        if region is None:
            cpu, state = self._cpu, self._cpu.clock.state
            base = ctypes.addressof(state)
            mmio = cpu.mmio
            apply = mmio.apply_timed_write
            fail = cpu.callbacks.fail

            directs = self._directs.setdefault(page, {})

            def on_write(offset: int, value: int, cycle: int) -> None:
                try:
                    direct = directs.get(offset)
                    if direct is None:
                        apply(page + offset, 4, value, cycle)
                    else:
                        direct(value, cycle)
                except BaseException as error:  # raised again after emu_start
                    fail(error)

            callback = _APPLY(on_write)
            region = TimedWriteRegion(
                uc=engine_handle(cpu.uc).value, reg_read=address_of(uclib.uc_reg_read),
                clock_cycles=base + ClockState.cycles.offset,
                block_address=base + ClockState.block_address.offset,
                block_size=base + ClockState.block_size.offset,
                plan=ctypes.cast(self._plan_callback, ctypes.c_void_p).value,
                apply=ctypes.cast(callback, ctypes.c_void_p).value, page=page)
            mmio.add_replay_record(region)
            self._kept += [callback, region]
            self._regions[page] = region
        return region

    def serve(self, device: Any) -> None:
        """Time ``device``'s timed write registers in C when it is a DAC no other native
        path serves (its DR)."""
        if not isinstance(device, Dac) or device.native is not None:
            return
        address = device.base + 0x04
        page = address & ~(PAGE_BYTES - 1)
        if page != device.base & ~(PAGE_BYTES - 1) or not device.is_timed(address, True):
            return
        region = self._region(page)
        if region.registers >= MAX_REGISTERS:
            return
        region.offsets[region.registers] = address - page
        region.registers += 1
        store = device.direct_dr_store() if direct_stores_enabled() else None
        if store is not None:
            self._directs[page][address - page] = self._cpu.mmio.timed_store_applier(
                address, device, store)

    def apply_natively(self, address: int, function: int, state: int) -> bool:
        """Have the C function ``function(state, offset, value, cycle)`` apply the word
        stores to the served register at ``address`` (0: applied; else the Python apply
        does, as before); False when no served register is there."""
        page = address & ~(PAGE_BYTES - 1)
        region = self._regions.get(page)
        if region is None:
            return False
        for k in range(region.registers):
            if region.offsets[k] == address - page:
                region.native_apply[k], region.native_state[k] = function, state
                return True
        return False

    def native_pages(self, page: int) -> NativeMmio | None:
        """The C callbacks and region record of ``page``, when it holds a served register."""
        region = self._regions.get(page)
        if region is None:
            return None
        return native_mmio(self._lib.tw_mmio_read, self._lib.tw_mmio_write, region)

    def forget_plans(self) -> None:
        """Drop every block's plan (built again on next use)."""
        for region in self._regions.values():
            self._lib.tw_forget_plans(ctypes.addressof(region))

    def counts(self) -> tuple[int, int]:
        """(writes timed in C, accesses passed to Python) on the served pages."""
        regions = self._regions.values()
        return (sum(int(r.native_accesses) for r in regions),
                sum(int(r.python_accesses) for r in regions))

    def _plan(self, block_address: int, block_size: int) -> int:
        # Called from C for a block it has no plan of: its stores, into every region (a
        # block's plan is the same whichever page it writes).
        try:
            plan = block_plan(self._cpu, block_address, block_size, True)
            status = 0
            for region in self._regions.values():
                status |= self._lib.tw_set_plan(
                    ctypes.addressof(region), block_address, block_size, plan.block_cycles,
                    plan.it_block, plan.usable, plan.count, ctypes.addressof(plan.candidates))
            return 0 if status == 0 else -1
        except BaseException:  # the access then goes to Python, which reports it
            return -1


def timed_writes_for(cpu: Cpu) -> TimedWrites | None:
    """The C timing of ``cpu``'s timed writes, or None: it needs the native cycle clock
    and the library built and switched on."""
    library = timing_library()
    if library is None or cpu.clock.kind != "native":
        return None
    return TimedWrites(library, cpu)
