"""Flat profile: instructions and cycles per function and per source line.

Built from the cycle clock's block execution counts (:meth:`CycleClock.execution_counts`)
and the ELF's symbols and line table; nothing runs per instruction or per block in
Python. Every figure is exact for the cost model: the instruction column sums to
``cpu.instructions``, and the cycle column, with the rows for cycles spent outside any
code, sums to ``cpu.cycles``.

Rows that are no function:

* ``(exception entry/return)``: stacking, unstacking and tail-chaining cycles that the
  host exception engine charges (no instructions);
* ``(sleep)``: cycles asleep in WFI/WFE (the WFI instruction itself is in its function);
* ``(no symbol)``: code outside every function symbol.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.iss.cpu import Cpu
from cosim.iss.elf import ElfImage
from cosim.iss.profiling.calls import FunctionWatch
from cosim.iss.timing.execution_counts import ExecutionCounts

EXCEPTION_ROW = "(exception entry/return)"
SLEEP_ROW = "(sleep)"
NO_SYMBOL_ROW = "(no symbol)"


@dataclass(frozen=True)
class FunctionProfile:
    """One row of the flat profile.

    ``calls`` counts executions of the function's first instruction (exact unless the
    function branches back to its own entry; :meth:`Profiler.watch_function` counts
    calls by return address). It is 0 for the rows that are no function.
    """

    name: str
    address: int | None  # the function's start, None for the other rows
    calls: int
    instructions: int
    cycles: int
    percent_of_cycles: float  # of the run's total cycles


@dataclass(frozen=True)
class LineProfile:
    """Instructions and cycles charged to one source line of a function."""

    file: str | None  # None for instructions the line table does not cover
    line: int | None
    instructions: int
    cycles: int
    percent_of_function_cycles: float


def _percent(part: int, whole: int) -> float:
    return 100.0 * part / whole if whole else 0.0


def flat_profile(image: ElfImage, counts: ExecutionCounts, total_cycles: int,
                 exception_cycles: int, sleep_cycles: int) -> list[FunctionProfile]:
    """Rows by decreasing cycles (then name): every function that ran, plus the rows
    for exception entry/return and sleep when they are nonzero."""
    by_name: dict[str, list[int]] = {}  # name -> [address, calls, instructions, cycles]
    for address, executions in counts.executions.items():
        symbol = image.function_at(address)
        name = symbol.name if symbol is not None else NO_SYMBOL_ROW
        row = by_name.get(name)
        if row is None:
            start = (symbol.address & ~1) if symbol is not None else -1
            row = by_name[name] = [start, 0, 0, 0]
        row[2] += executions
        row[3] += counts.cycles.get(address, 0)
        if address == row[0]:
            row[1] += executions
    rows = [FunctionProfile(name, start if start >= 0 else None, calls, instructions, cycles,
                            _percent(cycles, total_cycles))
            for name, (start, calls, instructions, cycles) in by_name.items()
            if instructions or cycles]
    for name, cycles in ((EXCEPTION_ROW, exception_cycles), (SLEEP_ROW, sleep_cycles)):
        if cycles:
            rows.append(FunctionProfile(name, None, 0, 0, cycles, _percent(cycles, total_cycles)))
    rows.sort(key=lambda r: (-r.cycles, r.name))
    return rows


def annotate(image: ElfImage, counts: ExecutionCounts, function: str) -> list[LineProfile]:
    """Per source line of ``function``, in (file, line) order; instructions the line table
    does not cover come last as one row with ``line`` None. KeyError if no such function."""
    symbol = image.symbol(function)
    if symbol is None or symbol.kind != "func":
        raise KeyError(f"function {function!r} is not defined in {image.path.name}")
    start = symbol.address & ~1
    per_line: dict[tuple[str, int] | None, list[int]] = {}
    total = 0
    for address, executions in counts.executions.items():
        found = image.function_at(address)
        if found is None or (found.address & ~1) != start:
            continue
        key = image.line_at(address)
        row = per_line.setdefault(key, [0, 0])
        row[0] += executions
        cycles = counts.cycles.get(address, 0)
        row[1] += cycles
        total += cycles
    keyed = sorted(k for k in per_line if k is not None)
    out = []
    for f, n in keyed:
        instructions, cycles = per_line[(f, n)]
        out.append(LineProfile(f, n, instructions, cycles, _percent(cycles, total)))
    if None in per_line:
        instructions, cycles = per_line[None]
        out.append(LineProfile(None, None, instructions, cycles, _percent(cycles, total)))
    return out


class Profiler:
    """Flat profile, line annotation and per-call statistics of one CPU's run.

    Call :meth:`enable` before running (counting starts from zero then; a core reset
    restarts it). Reports may be taken whenever the CPU is stopped.
    """

    def __init__(self, cpu: Cpu) -> None:
        if cpu.image is None:
            raise ValueError("profiling needs a firmware image with symbols")
        self.cpu = cpu
        self.image: ElfImage = cpu.image
        self._watches: dict[str, FunctionWatch] = {}

    def enable(self) -> None:
        """Start counting block executions (from zero)."""
        self.cpu.clock.enable_profiling()

    def disable(self) -> None:
        """Stop counting; the counts are dropped."""
        self.cpu.clock.disable_profiling()

    @property
    def enabled(self) -> bool:
        return self.cpu.clock.profiling

    def counts(self) -> ExecutionCounts:
        """Executions and cycles per instruction address."""
        return self.cpu.clock.execution_counts()

    def flat_profile(self) -> list[FunctionProfile]:
        """See :func:`flat_profile`."""
        clock = self.cpu.clock
        return flat_profile(self.image, self.counts(), clock.cycles, clock.exception_cycles,
                            clock.sleep_cycles)

    def annotate(self, function: str) -> list[LineProfile]:
        """See :func:`annotate`."""
        return annotate(self.image, self.counts(), function)

    def watch_function(self, function: str) -> FunctionWatch:
        """Per-call statistics of ``function`` from now on (see :class:`FunctionWatch`);
        watching the same function twice returns the same watch."""
        watch = self._watches.get(function)
        if watch is None:
            watch = self._watches[function] = FunctionWatch(self.cpu, function)
        return watch

__all__ = ["EXCEPTION_ROW", "NO_SYMBOL_ROW", "SLEEP_ROW", "FunctionProfile", "LineProfile",
           "Profiler", "annotate", "flat_profile"]
