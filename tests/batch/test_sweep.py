"""Sweeps of the RLC loop testbench: the same rows on the process pool and on dask,
failures recorded without stopping the sweep, resuming without redoing finished runs."""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from cosim.batch.execute import DaskExecutor, ProcessPool
from cosim.batch.results import decode
from cosim.batch.spec import MonteCarlo, SweepError, parse_distribution, parse_param
from cosim.batch.sweep import SweepConfig, make_jobs, prepare, run_sweep
from cosim.batch.worker import configure
from cosim.testbench import firmware_build

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "testbenches" / "control_loop_rlc.toml"
SHORT = (("testbench.duration", "10 ms"),)
# Metrics of the host's speed, not of the run: they differ between any two runs.
WALL_CLOCK = {"wall_s", "cpu_s", "wall_time", "real_time_factor"}
Firmware = Callable[[str, str], Path]


def grid(out_dir: Path, **options: Any) -> SweepConfig:
    options.setdefault("overrides", SHORT)
    return SweepConfig(BENCH, out_dir, axes=(
        parse_param("plant.parameters.inductance_H=5 mH:15 mH:3"),
        parse_param("plant.parameters.resistance_ohm=15,25")), **options)


def monte_carlo(out_dir: Path) -> SweepConfig:
    return SweepConfig(BENCH, out_dir, overrides=(*SHORT, ("peripherals.ADC0.noise_V_rms", 0.02)),
                       monte_carlo=MonteCarlo(3, (parse_distribution(
                           "plant.parameters.capacitance_F=normal(10 uF, 1 uF)"),), seed=5))


def rows(config: SweepConfig) -> dict[str, dict[str, Any]]:
    """run id -> the row's decoded cells, without the wall-clock ones."""
    with config.results_path.open(newline="") as handle:
        return {row["run_id"]: {k: decode(v) for k, v in row.items() if k not in WALL_CLOCK}
                for row in csv.DictReader(handle)}


@pytest.fixture(scope="module")
def dask_local(firmware: Firmware) -> Iterator[DaskExecutor]:
    executor = DaskExecutor("local", 2)
    yield executor
    executor.close()


@pytest.fixture
def pool() -> Iterator[ProcessPool]:
    executor = ProcessPool(2)
    yield executor
    executor.close()


@pytest.mark.parametrize("make_config", [grid, monte_carlo], ids=["grid", "monte_carlo"])
def test_the_process_pool_and_a_dask_cluster_give_the_same_rows(
        make_config: Callable[[Path], SweepConfig], pool: ProcessPool,
        dask_local: DaskExecutor, tmp_path: Path) -> None:
    local, distributed = make_config(tmp_path / "pool"), make_config(tmp_path / "dask")
    run_sweep(local, executor=pool, progress=False)
    run_sweep(distributed, executor=dask_local, progress=False)
    assert rows(local) == rows(distributed)
    found = rows(local)
    assert len(found) == (6 if make_config is grid else 3)
    assert {row["status"] for row in found.values()} <= {"ok", "assertion-failed"}
    assert all(isinstance(row["peak_output"], float) for row in found.values())
    if make_config is monte_carlo:
        # Every sample has its own seed, so its ADC noise (and its metrics) differ.
        assert len({row["final_output"] for row in found.values()}) == 3


def test_no_run_invokes_make(firmware: Firmware, tmp_path: Path,
                             monkeypatch: pytest.MonkeyPatch) -> None:
    config = grid(tmp_path)
    prepared = prepare(config)
    bench = configure(make_jobs(config, prepared, prepared.runs[:1])[0])
    assert bench.firmware is None and bench.elf == tmp_path / "firmware.elf"
    parent = os.getpid()
    real_run = firmware_build.subprocess.run

    def no_make_in_workers(*args: Any, **kwargs: Any) -> Any:
        if os.getpid() != parent:
            raise AssertionError("a worker ran make")
        return real_run(*args, **kwargs)

    # Forked workers inherit the patch: a worker calling make would fail its run.
    monkeypatch.setattr(firmware_build.subprocess, "run", no_make_in_workers)
    summary = run_sweep(config, executor=ProcessPool(1), progress=False)
    assert summary.statuses["error"] == 0 and summary.planned == 6


def test_a_failing_run_is_recorded_and_every_other_row_kept(firmware: Firmware,
                                                            pool: ProcessPool,
                                                            tmp_path: Path) -> None:
    config = SweepConfig(BENCH, tmp_path, overrides=SHORT, axes=(
        parse_param("plant.parameters.inductance_H=5 mH,-1 mH,10 mH,12 kg"),))
    summary = run_sweep(config, executor=pool, progress=False)
    found = {row["plant.parameters.inductance_H"]: row for row in rows(config).values()}
    assert set(found) == {"5 mH", "-1 mH", "10 mH", "12 kg"}
    assert found["-1 mH"]["status"] == "error" and "must be > 0" in found["-1 mH"]["error"]
    assert found["12 kg"]["status"] == "error" and "inductance_H" in found["12 kg"]["error"]
    for good in ("5 mH", "10 mH"):
        assert found[good]["status"] in ("ok", "assertion-failed")
        assert isinstance(found[good]["final_output"], float)
    assert found["-1 mH"]["final_output"] is None
    assert summary.statuses["error"] == 2 and not summary.all_ok


def test_a_firmware_fault_is_a_fault_row(firmware: Firmware, tmp_path: Path) -> None:
    bench = tmp_path / "faulting.toml"
    bench.write_text('[testbench]\nboard = "generic-m3"\nfirmware = "tests/fault_read_unmapped"\n'
                     'duration = "1 ms"\n[metrics.instructions]\nkind = "instructions"\n')
    config = SweepConfig(bench, tmp_path / "out",
                         axes=(parse_param("testbench.duration=1 ms,2 ms"),))
    run_sweep(config, executor=ProcessPool(1), progress=False)
    found = list(rows(config).values())
    assert [row["status"] for row in found] == ["fault", "fault"]
    assert all("CpuFault" in row["error"] for row in found)


def test_an_interrupted_sweep_resumes_without_redoing_finished_runs(
        firmware: Firmware, pool: ProcessPool, tmp_path: Path) -> None:
    config = grid(tmp_path)
    first = run_sweep(config, executor=pool, progress=False)
    assert first.skipped == 0 and len(first.executed) == 6
    finished = rows(config)
    # An interruption: two rows never written, one cut off mid-line by the kill.
    lines = config.results_path.read_text().splitlines(keepends=True)
    kept, lost = lines[:4], [line.split(",")[0] for line in lines[4:]]
    config.results_path.write_text("".join(kept) + lines[4][:20])
    again = run_sweep(config, executor=pool, progress=False)
    assert again.skipped == 3 and sorted(again.executed) == sorted(lost)
    assert rows(config) == finished
    third = run_sweep(config, executor=pool, progress=False)
    assert third.skipped == 6 and third.executed == []
    # Other --set values would make other rows under the same run ids: refused.
    longer = grid(tmp_path, overrides=(("testbench.duration", "12 ms"),))
    with pytest.raises(SweepError, match="other settings"):
        run_sweep(longer, executor=pool, progress=False)


def test_a_timed_out_run_is_recorded_and_retried_on_resume(
        firmware: Firmware, pool: ProcessPool, tmp_path: Path) -> None:
    config = SweepConfig(BENCH, tmp_path, overrides=SHORT, timeout_s=1e-3,
                         axes=(parse_param("plant.parameters.resistance_ohm=15,25"),))
    summary = run_sweep(config, executor=pool, progress=False)
    assert summary.statuses["timeout"] == 2
    assert all("timeout" in row["error"] for row in rows(config).values())
    relaxed = SweepConfig(BENCH, tmp_path, overrides=SHORT, axes=config.axes)
    resumed = run_sweep(relaxed, executor=pool, progress=False)
    assert resumed.skipped == 0 and len(resumed.executed) == 2
    assert {row["status"] for row in rows(relaxed).values()} <= {"ok", "assertion-failed"}


def test_a_dying_or_stuck_worker_costs_only_its_own_run(firmware: Firmware,
                                                        tmp_path: Path) -> None:
    # A python metric that ends its worker process in one run and hangs in another,
    # where the run's own timeout check (between slices) cannot see it.
    (tmp_path / "hostile.py").write_text(
        "import os, time\n"
        "def metric(run):\n"
        "    duration_ms = round(run.testbench.duration_s * 1e3)\n"
        "    if duration_ms == 2:\n"
        "        os._exit(7)\n"
        "    if duration_ms == 3:\n"
        "        time.sleep(600)\n"
        "    return duration_ms\n")
    bench = tmp_path / "hostile.toml"
    bench.write_text('[testbench]\nboard = "generic-m3"\nfirmware = "examples/control_loop"\n'
                     'duration = "1 ms"\n[metrics.duration_ms]\nkind = "python"\n'
                     'function = "hostile.py:metric"\n')
    config = SweepConfig(bench, tmp_path / "out", timeout_s=1.0,
                         axes=(parse_param("testbench.duration=1 ms,2 ms,3 ms,4 ms"),))
    pool = ProcessPool(2, kill_grace_s=0.5)
    try:
        run_sweep(config, executor=pool, progress=False)
    finally:
        pool.close()
    found = {row["testbench.duration"]: row for row in rows(config).values()}
    assert found["2 ms"]["status"] == "error" and "exit code 7" in found["2 ms"]["error"]
    assert found["3 ms"]["status"] == "timeout" and "killed" in found["3 ms"]["error"]
    assert (found["1 ms"]["status"], found["1 ms"]["duration_ms"]) == ("ok", 1)
    assert (found["4 ms"]["status"], found["4 ms"]["duration_ms"]) == ("ok", 4)
