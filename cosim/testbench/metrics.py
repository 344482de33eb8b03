"""Metric reducers: each turns a finished run's trace and counts into one figure.

Values are SI (seconds, the signal's own unit) or counts; a condition is a bool; a figure
the run never reached (no edge, never settled) is None. The kinds and their keys are
listed in ``testbenches/README.md`` and checked by ``cosim.testbench.schema``.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from cosim.iss.profiling.isr import edges_from_trace, execution_cycles
from cosim.testbench.record import RunRecord
from cosim.testbench.schema import MetricSpec, TestbenchError
from cosim.units import convert

MetricValue = float | int | bool | None
_Reducer = Callable[[MetricSpec, RunRecord], MetricValue]


def evaluate(spec: MetricSpec, run: RunRecord) -> MetricValue:
    """The value of metric ``spec`` for ``run``."""
    return _REDUCERS[spec.kind](spec, run)


def signals_used(spec: MetricSpec) -> list[str]:
    """The trace names metric ``spec`` reads (so the run records them)."""
    signal = spec.options.get("signal")
    return [signal] if isinstance(signal, str) else []


# --- helpers ------------------------------------------------------------------------------

def _require_recorded(spec: MetricSpec, run: RunRecord) -> str:
    """The metric's signal name; TestbenchError names the metric if nothing recorded it."""
    name: str = spec.options["signal"]
    if name not in run.trace:
        raise TestbenchError(f"{run.testbench.path.name}: [metrics.{spec.name}] signal: "
                             f"{name!r} was not recorded")
    return name


class _Series:
    """A channel's samples as (seconds, values), cut to a window."""

    def __init__(self, spec: MetricSpec, run: RunRecord) -> None:
        channel = run.trace.get(_require_recorded(spec, run))
        self.unit = channel.spec.unit
        self.ticks = channel.ticks()
        self.time_s = run.trace.seconds(self.ticks)
        self.values = channel.values().astype(float)
        self.end_s = run.simulation.time_s
        self.spec = spec

    def level(self, key: str) -> float:
        """Option ``key`` as a number in the signal's unit."""
        return convert(self.spec.options[key], self.unit)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        after = self.spec.options.get("after")
        before = self.spec.options.get("before")
        keep = np.ones(len(self.time_s), dtype=bool)
        if after is not None:
            keep &= self.time_s >= after
        if before is not None:
            keep &= self.time_s <= before
        time_s, values = self.time_s[keep], self.values[keep]
        if after is not None and len(self.time_s) and self.time_s[0] < after:
            # The sample held at the window's start belongs to it too.
            held = int(np.searchsorted(self.time_s, after, side="right")) - 1
            time_s = np.concatenate(([after], time_s))
            values = np.concatenate(([self.values[held]], values))
        return time_s, values

    def since(self, instant_s: float | None) -> float | None:
        if instant_s is None:
            return None
        after = self.spec.options.get("after") or 0.0
        return instant_s - after if self.spec.options.get("relative") else instant_s


def _statistic(spec: MetricSpec, run: RunRecord, reduce: Callable[[np.ndarray], float]
               ) -> MetricValue:
    _, values = _Series(spec, run).window()
    return float(reduce(values)) if len(values) else None


def _reducer_of(reduce: Callable[[np.ndarray], Any]) -> _Reducer:
    return lambda spec, run: _statistic(spec, run, reduce)


def _value_at(spec: MetricSpec, run: RunRecord) -> MetricValue:
    series = _Series(spec, run)
    held = int(np.searchsorted(series.time_s, spec.options["at"], side="right")) - 1
    return float(series.values[held]) if held >= 0 else None


def _first_time(spec: MetricSpec, run: RunRecord) -> MetricValue:
    series = _Series(spec, run)
    time_s, values = series.window()
    if "above" in spec.options:
        hits = np.nonzero(values > series.level("above"))[0]
    elif "below" in spec.options:
        hits = np.nonzero(values < series.level("below"))[0]
    else:
        raise TestbenchError(f"{run.testbench.path.name}: [metrics.{spec.name}]: first_time "
                             "needs above or below")
    return series.since(float(time_s[hits[0]])) if len(hits) else None


def _edge_mask(series: _Series, edge: str) -> np.ndarray:
    """Which samples start a rising or falling edge (the level before the first is 0)."""
    previous = np.concatenate(([0.0], series.values[:-1]))
    if edge == "falling":
        return (series.values == 0) & (previous != 0)
    if edge == "rising":
        return (series.values != 0) & (previous == 0)
    raise TestbenchError(f"{series.spec.name}: edge must be 'rising' or 'falling', "
                         f"not {edge!r}")


def _edge_times(series: _Series, edge: str) -> np.ndarray:
    return series.time_s[_edge_mask(series, edge)]


def _first_edge(spec: MetricSpec, run: RunRecord) -> MetricValue:
    series = _Series(spec, run)
    times = _edge_times(series, spec.options.get("edge", "rising"))
    times = times[times >= (spec.options.get("after") or 0.0)]
    return series.since(float(times[0])) if len(times) else None


def _edges(spec: MetricSpec, run: RunRecord) -> MetricValue:
    series = _Series(spec, run)
    times = _edge_times(series, spec.options.get("edge", "rising"))
    return int(np.count_nonzero(times >= (spec.options.get("after") or 0.0)))


def _settle_time(spec: MetricSpec, run: RunRecord) -> MetricValue:
    series = _Series(spec, run)
    time_s, values = series.window()
    inside = np.abs(values - series.level("target")) <= series.level("band")
    hold_s = spec.options.get("hold")
    # Each run of samples inside the band starts after an outside sample (or at the start).
    starts = np.nonzero(inside & ~np.concatenate(([False], inside[:-1])))[0]
    for start in starts:
        outside_after = np.nonzero(~inside[start:])[0]
        leaves_s = float(time_s[start + outside_after[0]]) if len(outside_after) else None
        stay_end_s = leaves_s if leaves_s is not None else series.end_s
        if (hold_s is None and leaves_s is None) or (hold_s is not None and \
                stay_end_s - float(time_s[start]) >= hold_s):
            return series.since(float(time_s[start]))
    return None


def _overshoot(spec: MetricSpec, run: RunRecord) -> MetricValue:
    series = _Series(spec, run)
    _, values = series.window()
    if not len(values):
        return None
    direction = 1.0 if float(spec.options.get("direction", 1)) >= 0 else -1.0
    excursion = float(np.max(direction * (values - series.level("target"))))
    return max(0.0, excursion)


def _irq_edges(spec: MetricSpec, run: RunRecord) -> tuple[list[int], list[int]]:
    """(entry cycles, exit cycles) of the metric's ``irq.<name>`` signal."""
    name = _require_recorded(spec, run)
    return edges_from_trace(run.trace, name.removeprefix("irq."))


_STATS: dict[str, Callable[[np.ndarray], float]] = {
    "min": np.min, "max": np.max, "mean": np.mean,
    "jitter": lambda values: float(np.max(values) - np.min(values)),
}


def _stat(spec: MetricSpec, cycles: np.ndarray, allowed: tuple[str, ...]) -> MetricValue:
    """A statistic of integer cycle counts: exact integers except the mean."""
    stat = spec.options.get("stat", "mean")
    if stat not in allowed:
        raise TestbenchError(f"[metrics.{spec.name}] stat: expected one of "
                             f"{', '.join(allowed)}, not {stat!r}")
    if stat == "count":
        return len(cycles)
    if not len(cycles):
        return None
    value = _STATS[stat](cycles)
    return float(value) if stat == "mean" else int(value)


def _irq_cycles(spec: MetricSpec, run: RunRecord) -> MetricValue:
    durations = execution_cycles(*_irq_edges(spec, run))
    return _stat(spec, np.asarray(durations, dtype=np.int64), ("min", "mean", "max", "count"))


def _period(spec: MetricSpec, run: RunRecord) -> MetricValue:
    # Differences are taken in integer cycles, so a jitter-free loop reads exactly 0.
    if spec.options["signal"].startswith("irq."):
        entries = np.asarray(_irq_edges(spec, run)[0], dtype=np.int64)
    else:
        series = _Series(spec, run)
        entries = series.ticks[_edge_mask(series, "rising")]
    cycles = _stat(spec, np.diff(entries), ("min", "mean", "max", "jitter"))
    return None if cycles is None else float(cycles) / run.trace.tick_hz


def _python(spec: MetricSpec, run: RunRecord) -> MetricValue:
    function = load_function(run.testbench.folder, spec.options["function"],
                             f"{run.testbench.path.name}: [metrics.{spec.name}] function")
    value = function(run)
    if value is not None and not isinstance(value, int | float | bool):
        raise TestbenchError(f"{run.testbench.path.name}: [metrics.{spec.name}]: "
                             f"{spec.options['function']} returned {value!r}, not a number")
    return value if isinstance(value, bool | None) else float(value)


_MODULES: dict[tuple[Path, int, int], ModuleType] = {}  # (path, mtime, size) -> module


def _loaded(path: Path) -> ModuleType:
    # Compiling and executing the file again for every metric of every run cost a
    # 20 ms disk seek more than its run (1.4 ms each, seven metrics); an edited file is
    # loaded afresh.
    status = path.stat()
    key = (path, status.st_mtime_ns, status.st_size)
    module = _MODULES.get(key)
    if module is None:
        module_spec = importlib.util.spec_from_file_location(f"_cosim_tb_{path.stem}", path)
        assert module_spec is not None and module_spec.loader is not None
        module = importlib.util.module_from_spec(module_spec)
        module_spec.loader.exec_module(module)
        _MODULES[key] = module
    return module


def load_function(folder: Path, reference: str, where: str) -> Callable[..., Any]:
    """``name`` from ``file.py:name``, the file relative to ``folder``."""
    file_name, sep, name = reference.partition(":")
    path = (folder / file_name).resolve()
    if not sep or not path.is_file():
        raise TestbenchError(f"{where}: expected 'file.py:function' with the file next to "
                             f"the testbench, got {reference!r}")
    function = getattr(_loaded(path), name, None)
    if not callable(function):
        raise TestbenchError(f"{where}: {file_name} has no function {name!r}")
    return function


_REDUCERS: dict[str, _Reducer] = {
    "max": _reducer_of(np.max), "min": _reducer_of(np.min),
    "max_abs": _reducer_of(lambda v: np.max(np.abs(v))), "mean": _reducer_of(np.mean),
    "rms": _reducer_of(lambda v: np.sqrt(np.mean(np.square(v)))),
    "final": _reducer_of(lambda v: v[-1]),
    "value_at": _value_at, "first_time": _first_time, "first_edge": _first_edge,
    "settle_time": _settle_time, "overshoot": _overshoot, "irq_cycles": _irq_cycles,
    "period": _period, "edges": _edges, "python": _python,
    "instructions": lambda _spec, run: run.simulation.cpu.instructions,
    "cycles": lambda _spec, run: run.simulation.cycles,
    "sim_time": lambda _spec, run: run.simulation.time_s,
    "wall_time": lambda _spec, run: run.wall_s,
    "real_time_factor": lambda _spec, run: run.simulation.time_s / run.wall_s
    if run.wall_s > 0 else None,
}
