"""How run_variant drives a run: the heap that exists before it is set aside from the
cyclic collector while it goes (``COSIM_GC_FREEZE``) and given back afterwards, also on
failure; and without a progress callback the run is one slice."""

from __future__ import annotations

import gc
from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.iss.cpu import RunResult
from cosim.sync.simulation import Simulation
from cosim.testbench import load_testbench, run_variant
from cosim.testbench.runner import run_in_slices

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "testbenches" / "control_loop_rlc.toml"


def _frozen_while(driver: Callable[[Simulation, int], RunResult], seen: list[int]
                  ) -> Callable[[Simulation, int], RunResult]:
    def drive(sim: Simulation, end_cycles: int) -> RunResult:
        seen.append(gc.get_freeze_count())
        return driver(sim, end_cycles)
    return drive


@pytest.mark.parametrize("setting", ["1", "0"])
def test_the_heap_is_frozen_only_while_the_run_goes(
        setting: str, monkeypatch: pytest.MonkeyPatch,
        firmware: Callable[[str, str], Path]) -> None:
    monkeypatch.setenv("COSIM_GC_FREEZE", setting)
    bench = load_testbench(BENCH, [("testbench.duration", "2 ms")])
    seen: list[int] = []
    run = run_variant(bench, driver=_frozen_while(run_in_slices(None, "default"), seen))
    assert run.simulation.cycles == 2e-3 * 50_000_000
    assert (seen[0] > 0) is (setting == "1")
    assert gc.get_freeze_count() == 0


def test_a_failing_run_unfreezes_the_heap(firmware: Callable[[str, str], Path]) -> None:
    def fail(_sim: Simulation, _end_cycles: int) -> RunResult:
        assert gc.get_freeze_count() > 0
        raise RuntimeError("the driver gave up")

    with pytest.raises(RuntimeError, match="gave up"):
        run_variant(load_testbench(BENCH, [("testbench.duration", "2 ms")]), driver=fail)
    assert gc.get_freeze_count() == 0


class _CountingSim:
    """Just enough of a Simulation for run_in_slices: counts its run() calls."""

    def __init__(self) -> None:
        self.cycles = 0
        self.runs = 0
        self.synced = 0

    def run(self, *, until_cycles: int, sync_plant: bool) -> RunResult:
        from cosim.iss.cpu import StopKind

        assert not sync_plant
        self.runs += 1
        self.cycles = until_cycles
        return RunResult(StopKind.CYCLE_LIMIT, None, until_cycles, 0, 0.0)

    def sync_plant(self) -> None:
        self.synced += 1


def test_without_progress_the_run_is_one_slice() -> None:
    from cosim.testbench.runner import PROGRESS_SLICES

    quiet, watched = _CountingSim(), _CountingSim()
    run_in_slices(None, "default")(quiet, 1000)  # type: ignore[arg-type]
    seen: list[float] = []
    run_in_slices(lambda _v, done: seen.append(done), "default")(watched, 1000)  # type: ignore[arg-type]
    assert (quiet.runs, quiet.synced) == (1, 1)
    assert watched.runs == PROGRESS_SLICES == len(seen) and watched.synced == 1


def test_a_heap_the_caller_froze_stays_frozen(firmware: Callable[[str, str], Path]) -> None:
    gc.freeze()
    try:
        seen: list[int] = []
        run_variant(load_testbench(BENCH, [("testbench.duration", "2 ms")]),
                    driver=_frozen_while(run_in_slices(None, "default"), seen))
        # (The count falls as frozen objects die; the runner's unfreeze would zero it.)
        assert seen[0] > 0 and gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
