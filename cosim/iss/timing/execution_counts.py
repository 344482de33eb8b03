"""Per-instruction executions and cycles, built from the cycle clock's block counts while
profiling (:meth:`cosim.iss.timing.clock.CycleClock.execution_counts`)."""

from __future__ import annotations

from cosim.iss.timing.cost_model import BlockCost


class ExecutionCounts:
    """Executions and cycles per instruction address, built from block counts.

    ``executions[a]`` is how often the instruction at ``a`` ran; ``cycles[a]`` the core
    clock cycles charged to it, a taken branch's refill penalty included.
    """

    def __init__(self) -> None:
        self.executions: dict[int, int] = {}
        self.cycles: dict[int, int] = {}

    def add_block(self, cost: BlockCost, executions: int, taken_penalty_cycles: int = 0) -> None:
        """``cost``'s block ran whole ``executions`` times (negative: it did not)."""
        if executions:
            ends = (*cost.prefix_cycles[1:], cost.cycles)
            for offset, before, end in zip(cost.offsets, cost.prefix_cycles, ends, strict=True):
                address = cost.address + offset
                self.executions[address] = self.executions.get(address, 0) + executions
                self.cycles[address] = self.cycles.get(address, 0) + executions * (end - before)
        if taken_penalty_cycles:
            self.add_cycles_at(cost.address + cost.offsets[-1], taken_penalty_cycles)

    def remove_tail(self, cost: BlockCost, pc: int, times: int) -> None:
        """The instructions of ``cost`` from ``pc`` on were charged ``times`` times too often."""
        start = cost.instructions_before(pc)
        ends = (*cost.prefix_cycles[1:], cost.cycles)
        for k in range(start, cost.instructions):
            address = cost.address + cost.offsets[k]
            self.executions[address] = self.executions.get(address, 0) - times
            self.cycles[address] = (self.cycles.get(address, 0)
                                    - times * (ends[k] - cost.prefix_cycles[k]))

    def add_cycles_at(self, address: int, cycles: int) -> None:
        """Charge ``cycles`` more to the instruction at ``address``."""
        self.cycles[address] = self.cycles.get(address, 0) + cycles
        self.executions.setdefault(address, 0)

    def merge(self, other: ExecutionCounts) -> None:
        """Add ``other``'s counts to these."""
        for address, n in other.executions.items():
            self.executions[address] = self.executions.get(address, 0) + n
        for address, c in other.cycles.items():
            self.cycles[address] = self.cycles.get(address, 0) + c

    def copy(self) -> ExecutionCounts:
        """An independent copy."""
        out = ExecutionCounts()
        out.executions = dict(self.executions)
        out.cycles = dict(self.cycles)
        return out
