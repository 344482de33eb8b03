"""Recognising the WFI that ended a run: Unicorn stops after it with PC past it."""

from __future__ import annotations

from typing import Any

from cosim.iss.timing.cost_model import BlockCost

WFI = 0xBF30
WFE = 0xBF20


def executed_wfi(uc: Any, known: dict[int, bool], pc: int, block: BlockCost | None) -> bool:
    """Whether the instruction before ``pc`` is a WFI inside ``block``, the block that ran
    (a run that reached its `until` at a block's start may follow a WFI too). ``known``
    caches the answer per address: a sleeping loop stops here every turn."""
    if block is None or not block.address <= pc - 2 < block.address + block.size_bytes:
        return False
    answer = known.get(pc - 2)
    if answer is None:
        answer = int.from_bytes(uc.mem_read(pc - 2, 2), "little") == WFI
        known[pc - 2] = answer
    return answer
