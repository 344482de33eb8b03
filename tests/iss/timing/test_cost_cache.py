"""BlockCostCache tells its listeners when a cached cost changes, and only then."""

from __future__ import annotations

import dataclasses
import struct

from unicorn import UC_ARCH_ARM, UC_MODE_THUMB, Uc

from cosim.iss.timing.cost_cache import BlockCostCache
from cosim.iss.timing.cost_model import CostModel, core_timing

CODE = 0x1000
PROGRAM = (0x6801, 0x6842, 0x3301, 0x42A3, 0xD1FB)  # ldr, ldr, adds, cmp, bne


def _cache() -> tuple[BlockCostCache, list[str]]:
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.mem_map(CODE, 0x1000)
    uc.mem_write(CODE, struct.pack(f"<{len(PROGRAM)}H", *PROGRAM))
    costs = BlockCostCache(uc, CostModel(core_timing("cortex-m3", 0)))
    calls: list[str] = []
    costs.on_change(lambda: calls.append("changed"))
    return costs, calls


def test_seeding_a_different_cost_and_clearing_notify() -> None:
    costs, calls = _cache()
    alone = costs.get(CODE + 2, 8)
    assert calls == []  # computing a cost changes nothing anyone derived
    costs.seed(alone)
    assert calls == []  # the same cost again
    costs.seed(dataclasses.replace(alone, cycles=alone.cycles + 1))
    assert calls == ["changed"]
    assert costs.get(CODE + 2, 8).cycles == alone.cycles + 1
    costs.clear()
    assert calls == ["changed", "changed"]
    assert costs.peek(CODE + 2, 8) is None


def test_seeding_an_uncached_block_notifies_nobody() -> None:
    costs, calls = _cache()
    tail = costs.get(CODE, 10).tail(CODE + 2, CODE + 10)
    costs.clear()
    calls.clear()
    costs.seed(tail)
    assert calls == []
    assert costs.get(CODE + 2, 8) == tail
