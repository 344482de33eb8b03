"""run_variant sets the heap that exists before a run aside from the cyclic collector
while the run goes (``COSIM_GC_FREEZE``), and gives it back afterwards, also on failure."""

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
