"""Running a testbench: each variant built, run for its duration, measured and checked.

``run_testbench`` is the whole job of ``cosim run``; ``run_variant`` is one run, which a
sweep calls once per parameter set.
"""

from __future__ import annotations

import gc
import json
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.iss.cpu import RunResult, StopKind
from cosim.switches import switch_on
from cosim.sync.simulation import Simulation
from cosim.testbench import metrics as metric_kinds
from cosim.testbench import plots
from cosim.testbench.assembly import build_simulation
from cosim.testbench.record import RunRecord
from cosim.testbench.schema import AssertionSpec, Testbench

ProgressCallback = Callable[[str, float], None]  # (variant, fraction done 0..1)
RunDriver = Callable[[Simulation, int], RunResult]  # runs the simulation to a cycle
# Enough for the 30-character progress bar (and the sweep's deadline check): every slice
# end stops the CPU at its exact cycle, which at 200 slices cost ~6 % of a 20 ms disk seek.
PROGRESS_SLICES = 50


@dataclass(frozen=True)
class AssertionResult:
    """One assertion checked on one run."""

    spec: AssertionSpec
    variant: str
    value: Any
    passed: bool

    def describe(self) -> str:
        """``changeover_s <= 0.08 (default): 0.052``"""
        return f"{self.spec.describe()} ({self.variant}): measured {format_si(self.value)}"


@dataclass
class TestbenchResult:
    """Every run of a testbench and the assertions checked on them."""

    __test__ = False

    testbench: Testbench
    runs: dict[str, RunRecord]
    assertions: list[AssertionResult]

    @property
    def passed(self) -> bool:
        """True when every assertion held."""
        return all(result.passed for result in self.assertions)

    @property
    def failures(self) -> list[AssertionResult]:
        """The assertions that did not hold."""
        return [result for result in self.assertions if not result.passed]

    def metrics(self) -> dict[str, dict[str, Any]]:
        """variant -> metric -> value (SI), JSON-ready."""
        return {variant: {name: _json_value(value) for name, value in run.metrics.items()}
                for variant, run in self.runs.items()}


def format_si(value: Any) -> str:
    """A metric value as short text."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.6g}"


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def trace_names(bench: Testbench) -> list[str]:
    """What a run must record: the [trace] names plus those metrics and plots read."""
    names = list(bench.trace_signals)
    for spec in bench.metrics:
        names += metric_kinds.signals_used(spec)
    for plot in bench.plots:
        names += plots.signals_used(plot)
    return list(dict.fromkeys(names))


def run_in_slices(progress: ProgressCallback | None, variant: str) -> RunDriver:
    """A driver that runs to the end in slices, reporting the fraction done.

    A slice's end is no synchronisation: the plant synchronises only at the end of the
    run, so the trace and every metric are those of one unbroken ``sim.run`` (a slice
    end recording a sample, and splitting the plant's integration there, would make them
    depend on the slicing). Without a progress callback nobody looks between slices, so
    the run is one slice: each slice end is an exact stop (about 5 % of a 20 ms disk
    seek at 50 slices), and the results are the same bits either way.
    """
    slices = PROGRESS_SLICES if progress is not None else 1

    def drive(sim: Simulation, end_cycles: int) -> RunResult:
        step = max(1, end_cycles // slices)
        while True:
            result = sim.run(until_cycles=min(end_cycles, sim.cycles + step), sync_plant=False)
            done = result.stop is not StopKind.CYCLE_LIMIT or sim.cycles >= end_cycles
            if done:
                sim.sync_plant()
            if progress:
                progress(variant, min(1.0, sim.cycles / end_cycles))
            if done:
                return result

    return drive


def run_variant(bench: Testbench, *, driver: RunDriver | None = None,
                clock_kind: str | None = None,
                instrument: Callable[[Simulation], None] | None = None) -> RunRecord:
    """Build and run one configuration to its duration; the record with its metrics.

    ``instrument(sim)`` runs after the Simulation is built and before it starts (to
    attach profilers). A firmware fault raises CpuFault (naming fault, PC, symbol and
    line).
    """
    console: list[str] = []
    sim, captures = build_simulation(bench, trace_names(bench), console=console.append,
                                     clock_kind=clock_kind)
    if instrument is not None:
        instrument(sim)
    end_cycles = round(bench.duration_s * sim.board.clock_hz)
    drive = driver or run_in_slices(None, bench.variant)
    # What exists before the run (the modules, earlier runs' records and garbage) is
    # left out of the cyclic collector's passes while it runs: a full pass over that
    # heap cost a 20 ms disk seek up to a third of its wall time. The run's own objects
    # are collected as usual; the rest is collected after (COSIM_GC_FREEZE=0: not set
    # aside). A heap the caller froze already (before a fork, say) stays as it was.
    freeze = switch_on("COSIM_GC_FREEZE") and gc.get_freeze_count() == 0
    if freeze:
        gc.freeze()
    try:
        started = time.perf_counter()
        result = drive(sim, end_cycles)
        wall_s = time.perf_counter() - started
    finally:
        if freeze:
            gc.unfreeze()
    run = RunRecord(testbench=bench, simulation=sim, result=result, wall_s=wall_s,
                    console="".join(console),
                    uart_output={name: capture.data for name, capture in captures.items()})
    for spec in bench.metrics:
        run.metrics[spec.name] = metric_kinds.evaluate(spec, run)
    return run


def check(spec: AssertionSpec, variant: str, value: Any) -> AssertionResult:
    """Whether ``value`` meets assertion ``spec``."""
    if spec.expected_truth is not None:
        passed = isinstance(value, bool) and value is spec.expected_truth
    elif not isinstance(value, int | float) or isinstance(value, bool) or \
            not math.isfinite(value):
        passed = False
    else:
        passed = (spec.minimum is None or value >= spec.minimum) and \
            (spec.maximum is None or value <= spec.maximum) and \
            (spec.equals is None or abs(value - spec.equals) <= spec.tolerance)
    return AssertionResult(spec=spec, variant=variant, value=value, passed=passed)


def check_assertions(bench: Testbench, runs: dict[str, RunRecord]) -> list[AssertionResult]:
    """Every assertion on every run it applies to."""
    results = []
    for spec in bench.assertions:
        for variant, run in runs.items():
            if spec.variant is None or spec.variant == variant:
                results.append(check(spec, variant, run.metrics.get(spec.metric)))
    return results


def run_testbench(bench: Testbench, variants: Iterable[str] | None = None, *,
                  progress: ProgressCallback | None = None,
                  clock_kind: str | None = None) -> TestbenchResult:
    """Run the default configuration and every variant (or those named)."""
    chosen = list(variants) if variants is not None else bench.variants
    runs = {}
    for name in chosen:
        configured = bench.with_variant(name)
        runs[name] = run_variant(configured, driver=run_in_slices(progress, name),
                                 clock_kind=clock_kind)
    return TestbenchResult(testbench=bench, runs=runs,
                           assertions=check_assertions(bench, runs))


def write_outputs(result: TestbenchResult, out_dir: Path) -> list[Path]:
    """Traces (NPZ, VCD), console text, plots and metrics.json into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for variant, run in result.runs.items():
        folder = out_dir / variant
        folder.mkdir(exist_ok=True)
        written.append(run.trace.write_npz(folder / "trace.npz"))
        if run.trace.names():
            written.append(run.trace.write_vcd(folder / "trace.vcd"))
        console = folder / "console.txt"
        console.write_text(run.console)
        written.append(console)
        for uart, data in run.uart_output.items():
            if data:
                path = folder / f"{uart}.txt"
                path.write_bytes(data)
                written.append(path)
    for plot in result.testbench.plots:
        written += plots.draw(plot, result.runs, out_dir)
    summary = {"testbench": result.testbench.name, "metrics": result.metrics(),
               "assertions": [{"assertion": a.spec.describe(), "variant": a.variant,
                               "value": _json_value(a.value), "passed": a.passed}
                              for a in result.assertions],
               "passed": result.passed}
    metrics_path = out_dir / "metrics.json"
    metrics_path.write_text(json.dumps(summary, indent=2, sort_keys=False) + "\n")
    written.append(metrics_path)
    return written
