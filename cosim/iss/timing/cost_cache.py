"""The cost of each translated block by (address, size), computed on first use from the
CPU's memory, and who to tell when a cached cost changes."""

from __future__ import annotations

from collections.abc import Callable

from unicorn import Uc

from cosim.iss.timing.cost_model import BlockCost, CostModel


class BlockCostCache:
    """Block costs by ``(address, size_bytes)``, read from the CPU's memory on first use."""

    def __init__(self, uc: Uc, model: CostModel) -> None:
        self._uc = uc
        self._model = model
        self._costs: dict[tuple[int, int], BlockCost] = {}
        self._listeners: list[Callable[[], None]] = []

    def on_change(self, listener: Callable[[], None]) -> None:
        """Call ``listener`` whenever a cached cost changes (``seed`` replaced a different
        one, or ``clear``): whoever keeps data derived from costs, such as the cycle of
        an access inside a block, drops it then."""
        self._listeners.append(listener)

    def _changed(self) -> None:
        for listener in self._listeners:
            listener()

    def get(self, address: int, size_bytes: int) -> BlockCost:
        """The cost of the block of ``size_bytes`` at ``address``."""
        key = (address, size_bytes)
        cost = self._costs.get(key)
        if cost is None:
            code = bytes(self._uc.mem_read(address, size_bytes))
            cost = self._model.block_cost(address, code)
            self._costs[key] = cost
        return cost

    def peek(self, address: int, size_bytes: int) -> BlockCost | None:
        """The cached cost of that block, without computing it."""
        return self._costs.get((address, size_bytes))

    def seed(self, cost: BlockCost) -> None:
        """Use ``cost`` for its ``(address, size)`` from now on."""
        key = (cost.address, cost.size_bytes)
        previous = self._costs.get(key)
        self._costs[key] = cost
        if previous is not None and previous != cost:
            self._changed()

    def clear(self) -> None:
        """Forget all costs (code changed)."""
        self._costs.clear()
        self._changed()
