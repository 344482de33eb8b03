"""The firmware's peripheral accesses, served from Unicorn's MMIO callbacks at the exact
cycle of the accessing instruction.

Unicorn reports a block's start as the PC inside an MMIO callback. A timed access (one
whose effect depends on the instant: a DAC write, a conversion start, a counter read) is
timed inside the callback from the registers where they prove which instruction made it
(:mod:`cosim.iss.access_locator`). Otherwise the CPU stops with no side effect applied,
and the access replays at its exact cycle when the CPU resumes (stop-and-replay,
DESIGN.md). An untimed access takes the clock as it stands.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from unicorn import UC_HOOK_MEM_READ, UC_HOOK_MEM_WRITE, UC_MEM_WRITE

from cosim.iss.access_locator import AccessLocator
from cosim.iss.bus import MmioDevice, PeripheralBus
from cosim.iss.faults import FaultInfo, FaultKind
from cosim.iss.register_batch import CoreRegister
from cosim.iss.scheduler import CycleScheduler
from cosim.iss.system.scs import SystemControlSpace
from cosim.iss.timing.clock import CycleClock
from cosim.iss.timing.cost_model import BlockFlags

Access = tuple[bool, int]  # (is_write, address)
_IT_BLOCK = int(BlockFlags.IT_BLOCK)  # tested as an int: IntFlag's & runs Python code
Route = tuple[MmioDevice | None, bool, bool]  # (device, timed read, timed write)


class MmioAccesses:
    """Unicorn's MMIO read and write callbacks for one CPU's peripheral bus.

    ``stop(fault)`` ends the CPU's current run: for a replay of the access (``fault``
    None; :attr:`pending` says which) or for a fault.
    """

    def __init__(self, uc: Any, bus: PeripheralBus, clock: CycleClock,
                 scheduler: CycleScheduler, scs: SystemControlSpace, pc: CoreRegister,
                 stop: Callable[[FaultInfo | None], None], fast_return: Any = None) -> None:
        self._uc = uc
        self._bus = bus
        self._clock = clock
        self._clock_state = clock.state  # its ``cycles`` is the clock's count, as an int
        self._scheduler = scheduler
        self._scs = scs
        self._pc = pc
        self._stop = stop
        self.locator = self._locator = AccessLocator(uc)
        # The native paths' records (cosim.sync.fastio, fastgpio, timed_writes), each with
        # a ``replay_pending`` flag: 1 while an access waits to be replayed, which C then
        # leaves to Python. And what drops their plans when the code changes.
        self._replay_records: list[Any] = []
        self._replay_flag = 0
        self._code_listeners: list[Callable[[], None]] = []
        # A native locator with the same rules (cosim.sync.fastgpio): (address, is_write,
        # value) -> the cycle, or -1 where only stop-and-replay can time the access.
        self.native_locate: Callable[[int, int, int], int] | None = None
        self.pending: Access | None = None  # the access the last stop was for
        self._replay: Access | None = None  # the access to apply when it reruns
        self._replay_cycles = 0
        self._alignment_hook: int | None = None
        self._routes: dict[int, Route] = {}
        # The native return hook (cosim.iss.fast_return): its returns are applied before
        # any access, which may look at the exceptions' state.
        self._fast_return = fast_return
        self._returned = fast_return.state if fast_return is not None else None

    # --- the CPU's side -------------------------------------------------------------

    def begin_replay(self) -> Access:
        """The access the run stopped for: applied when it reruns, at this cycle."""
        assert self.pending is not None
        self._replay_cycles = self._clock.cycles
        self._replay = self.pending
        self._set_replay_flag(1)
        return self.pending

    def cancel_replay(self) -> None:
        """The code that was to rerun the access will not (an exception, a jump)."""
        self._replay = None
        self._set_replay_flag(0)

    def forget_code(self) -> None:
        """The code in memory changed: drop the decoded blocks, and every native plan."""
        self._locator.forget()
        for listener in self._code_listeners:
            listener()

    def add_replay_record(self, record: Any) -> None:
        """Keep ``record.replay_pending`` (a native path's ctypes record) equal to the
        replay flag from now on."""
        record.replay_pending = self._replay_flag
        self._replay_records.append(record)

    def on_code_change(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` whenever the code in memory changes (after the decoded
        blocks are dropped)."""
        self._code_listeners.append(listener)

    def _set_replay_flag(self, value: int) -> None:
        # Every exception entry cancels a replay: mostly there is nothing to tell.
        if value != self._replay_flag:
            self._replay_flag = value
            for record in self._replay_records:
                record.replay_pending = value

    def set_alignment_trap(self, enabled: bool) -> None:
        """Fault unaligned accesses (CCR.UNALIGN_TRP) or not."""
        # A memory hook sends every access down Unicorn's slow path: only while trapping.
        if enabled and self._alignment_hook is None:
            self._alignment_hook = self._uc.hook_add(UC_HOOK_MEM_READ | UC_HOOK_MEM_WRITE,
                                                     self._on_access_alignment)
        elif not enabled and self._alignment_hook is not None:
            self._uc.hook_del(self._alignment_hook)
            self._alignment_hook = None

    # --- Unicorn's callbacks ----------------------------------------------------------

    def _route(self, address: int) -> Route:
        """The device at ``address`` and whether its reads and writes are timed (fixed
        once attached, like the decoding: kept per address)."""
        route = self._routes.get(address)
        if route is None:
            device = self._bus.device_at(address)
            if device is None:
                route = (None, False, False)
            else:
                route = (device, device.is_timed(address, False), device.is_timed(address, True))
            self._routes[address] = route
        return route

    def forget_routes(self) -> None:
        """A device was attached: decode every address again."""
        self._routes.clear()

    def on_read(self, offset: int, size: int, page: int) -> int:
        """A load from a peripheral page: the value loaded."""
        if self._returned is not None and self._returned.returned_count:
            self._fast_return.flush()
        address = page + offset
        route = self._routes.get(address) or self._route(address)
        device = route[0]
        if device is None:
            return self._unmapped(False, address)
        replay = self._replay
        if replay is not None and replay == (False, address):
            self._end_replay()
            return device.read(address, size, self._replay_cycles)
        if route[1]:
            cycle = self._cycle_of_access(address, False, None, stop_after=False)
            if cycle is None:
                return self._stop_for_replay(False, address)
            return device.read(address, size, cycle)
        return device.read(address, size, self._clock_state.cycles)

    def on_write(self, offset: int, size: int, value: int, page: int) -> None:
        """A store to a peripheral page."""
        if self._returned is not None and self._returned.returned_count:
            self._fast_return.flush()
        address = page + offset
        route = self._routes.get(address) or self._route(address)
        device = route[0]
        if device is self._scs and self._fast_return is not None:
            self._fast_return.disable()  # (sleep-on-exit, priorities: Python decides)
        if device is None:
            self._unmapped(True, address)
            return
        replay = self._replay
        if replay is not None and replay == (True, address):
            self._end_replay()
            device.write(address, size, value, self._replay_cycles)
            if device is self._scs:
                self.set_alignment_trap(self._scs.control.unaligned_trap)
            else:
                self._stop_for_new_events()
            return
        if route[2]:
            cycle = self._cycle_of_access(address, True, value, stop_after=device is self._scs)
            if cycle is None:
                self._stop_for_replay(True, address)
                return
            device.write(address, size, value, cycle)
            self._stop_for_new_events()
            return
        device.write(address, size, value, self._clock_state.cycles)

    def apply_timed_write(self, address: int, size: int, value: int, cycle: int) -> None:
        """A store to a timed register whose exact ``cycle`` a native path found by
        :meth:`_cycle_of_access`'s rules (cosim.sync.timed_writes): applied as
        :meth:`on_write` applies it once timed. Never a replay, never the SCS."""
        if self._returned is not None and self._returned.returned_count:
            self._fast_return.flush()
        route = self._routes.get(address) or self._route(address)
        device = route[0]
        assert device is not None and device is not self._scs and route[2]
        device.write(address, size, value, cycle)
        self._stop_for_new_events()

    def timed_store_applier(self, address: int, device: MmioDevice,
                            store: Callable[[int, int], None]) -> Callable[[int, int], None]:
        """:meth:`apply_timed_write` of a word store to ``address`` for a ``device`` that
        applies such a store itself, as ``store(value, cycle)`` with the effect of its
        ``write``: a function ``(value, cycle)`` doing the same steps without the device's
        layers (while ``address`` still routes to ``device``; else the usual way)."""
        returned, fast_return = self._returned, self._fast_return
        routes, stop = self._routes, self._stop_for_new_events

        def apply(value: int, cycle: int) -> None:
            route = routes.get(address)
            if route is None or route[0] is not device:
                self.apply_timed_write(address, 4, value, cycle)
                return
            if returned is not None and returned.returned_count:
                fast_return.flush()
            store(value, cycle)
            stop()

        return apply

    def _end_replay(self) -> None:
        self._replay = None
        self._set_replay_flag(0)

    def _cycle_of_access(self, address: int, is_write: bool, value: int | None, *,
                         stop_after: bool) -> int | None:
        """The exact cycle of a timed access, found without stopping the CPU, or None
        when only stop-and-replay can time it.

        The registers are current inside the callback, so decoding the block's loads and
        stores and evaluating their addresses names the accessing instruction, and the
        block's cost prefix gives its cycle. That saves a stop and a replay per access.
        When two instructions match, or none does (LDM, LDRD), or the access must stop
        right after itself (``stop_after``: a system register write may pend an
        exception), the caller stops and replays instead. Unicorn cannot stop inside an
        IT block, so there an ambiguous access is timed to the block's start.
        """
        locate = self.native_locate
        if locate is not None and not stop_after:
            cycle = locate(address, int(is_write), value or 0)
            return cycle if cycle >= 0 else None
        block = self._clock.current_block()
        if block is None:
            return None
        in_it_block = bool(int(block.flags) & _IT_BLOCK)
        if stop_after and not in_it_block:
            return None
        start = self._clock.cycles - block.cycles
        instruction = self._locator.locate(block, address, is_write, value)
        if instruction is not None:
            return start + block.cycles_before(instruction)
        return start if in_it_block else None

    def _stop_for_new_events(self) -> None:
        # The write may have scheduled an event earlier than the running deadline.
        upcoming = self._scheduler.next_cycle()
        if upcoming is not None and upcoming < self._clock.state.deadline_cycles:
            self._clock.set_deadline(upcoming)

    def _stop_for_replay(self, is_write: bool, address: int) -> int:
        # Stop-and-replay: stop with no side effect; the access reruns at its exact cycle.
        self.pending = (is_write, address)
        self._stop(None)
        return 0

    def _unmapped(self, is_write: bool, address: int) -> int:
        kind = FaultKind.UNMAPPED_WRITE if is_write else FaultKind.UNMAPPED_READ
        self._stop(FaultInfo(kind, self._pc.get(), address, "no device register here"))
        return 0

    def _on_access_alignment(self, uc: Any, access: int, address: int, size: int,
                             _value: int, _user: object) -> None:
        if size > 1 and address % size:
            kind = "write" if access == UC_MEM_WRITE else "read"
            self._stop(FaultInfo(FaultKind.UNALIGNED_ACCESS, self._pc.get(), address,
                                 f"{size}-byte {kind} with CCR.UNALIGN_TRP set"))
