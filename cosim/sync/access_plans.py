"""A block's candidate loads or stores in the form the C locators of the native paths
read (_fastio.c, _fastgpio.c, _timedwrite.c): how each access's address is formed from
the registers at the block's start, and the cycles before it, so C times an access to
the instruction without entering Python (the rules of cosim.iss.access_locator)."""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from typing import Any

from cosim.iss.access_locator import register_id
from cosim.iss.timing.cost_model import BlockFlags

MAX_CANDIDATES = 8  # as FIO_, FG_ and TW_MAX_CANDIDATES in the C files
_IT_BLOCK = int(BlockFlags.IT_BLOCK)


class Candidate(ctypes.Structure):
    """``fio_candidate`` (and ``fg_``, ``tw_``): one load or store of a block and how its
    address is formed."""

    _fields_ = (
        ("base", ctypes.c_int32), ("index", ctypes.c_int32), ("source", ctypes.c_int32),
        ("imm", ctypes.c_int32), ("shift", ctypes.c_uint32), ("width_mask", ctypes.c_uint32),
        ("cycles_before", ctypes.c_uint32), ("reserved", ctypes.c_uint32),
    )


@dataclass(frozen=True)
class BlockPlan:
    """What a C locator stores for one block and direction. ``usable`` 0: more candidates
    than C holds, so Python decides; ``it_block`` 1: a load or store made conditional by
    IT (Unicorn cannot stop inside the block)."""

    block_cycles: int
    it_block: int
    usable: int
    count: int
    candidates: Any  # Candidate * MAX_CANDIDATES


def block_plan(cpu: Any, block_address: int, block_size: int, is_write: bool) -> BlockPlan:
    """The plan of ``cpu``'s block of ``block_size`` bytes at ``block_address`` for its
    stores (``is_write``) or loads, from the block's cost (cycles) and the locator."""
    block = cpu.clock.costs.get(block_address, block_size)
    operands = cpu.mmio.locator.candidates(block, is_write)
    candidates = (Candidate * MAX_CANDIDATES)()
    for k, operand in enumerate(operands[:MAX_CANDIDATES]):
        candidates[k] = Candidate(
            register_id(operand.base),
            register_id(operand.index) if operand.index else -1,
            register_id(operand.source) if operand.source else -1,
            operand.imm, operand.shift, operand.width_mask,
            block.cycles_before(operand.address), 0)
    return BlockPlan(block.cycles, 1 if int(block.flags) & _IT_BLOCK else 0,
                     int(len(operands) <= MAX_CANDIDATES), min(len(operands), MAX_CANDIDATES),
                     candidates)


def store_plan(set_plan: Any, table_address: int, cpu: Any, block_address: int,
               block_size: int, is_write: int) -> int:
    """Answer a C path's request for a block's plan (its ``plan`` callback) by storing
    :func:`block_plan` with ``set_plan`` (``fio_set_plan``, ``fg_set_plan``) into the
    table owned by the record at ``table_address``; 0, or -1 when it cannot, and the
    access then goes to Python, which reports what went wrong."""
    try:
        plan = block_plan(cpu, block_address, block_size, bool(is_write))
        set_plan(table_address, block_address, block_size, is_write, plan.block_cycles,
                 plan.it_block, plan.usable, plan.count, plan.candidates)
        return 0
    except BaseException:
        return -1
