"""Wall time and real-time factor of the seed demonstrators, with the seed's figure beside
each, and the disk drive's seek times against the plant's time-optimal bound.

    .venv/bin/python bench/demonstrators.py [--repeat N] [--skip-seeks]

Each testbench runs through the same code as `cosim run`. ``wall`` is the run itself,
from the first instruction to the last, and RTF is simulated seconds per wall second of
it; ``whole`` and its RTF add the simulation's set-up (board, ELF, plant, wiring; the
firmware is built before timing starts) and the metrics, as in every run of a sweep.
The best of ``--repeat`` runs is reported for each.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim.testbench import load_testbench, run_variant  # noqa: E402
from cosim.testbench.assembly import build_firmware, build_plant, resolve_board  # noqa: E402
from cosim.testbench.record import RunRecord  # noqa: E402

TESTBENCHES = ROOT / "testbenches"


@dataclass(frozen=True)
class Demonstrator:
    """One testbench to time, and what the seed reports for it."""

    label: str
    testbench: str
    seed_figure: str
    target_rtf: float | None


DEMONSTRATORS = (
    Demonstrator("damper, 5 cm step", "damper_step.toml",
                 "22 CPU s for the run incl. 3.8 M instructions, SUN Sparc 20 (seed 000 §7.2.4)",
                 None),
    Demonstrator("disk, 20,000-track seek", "disk_seek_long.toml",
                 "80 CPU s for 20 ms simulated = RTF 0.00025, SUN Ultra 60 (seed 000 §7.5.6)",
                 1.0),
    Demonstrator("Arduino motion simulator", "motion_sim.toml", "(no figure in seed 001)", 50.0),
    Demonstrator("Arduino stepper", "stepper.toml", "(no figure in seed 001)", 50.0),
)
SEEK_DISTANCES_TRACKS = (1, 10, 100, 1000)
LONG_SEEK_BOUND_RATIO_TARGET = 1.3


def best_run(path: Path, overrides: list[tuple[str, object]],
             repeat: int) -> tuple[RunRecord, float]:
    """Of ``repeat`` identical runs, the one with the least wall time, and the least
    wall time of a whole run_variant call (set-up, run and metrics), seconds."""
    bench = load_testbench(path, overrides)
    build_firmware(bench, resolve_board(bench))
    runs, whole_s = [], []
    for _ in range(repeat):
        started = time.perf_counter()
        runs.append(run_variant(bench))
        whole_s.append(time.perf_counter() - started)
    return min(runs, key=lambda run: run.wall_s), min(whole_s)


def time_the_demonstrators(repeat: int) -> None:
    """Print one row per demonstrator."""
    print(f"{'demonstrator':<26} {'simulated':>10} {'wall':>9} {'RTF':>9} {'target':>7}  "
          f"{'whole':>8} {'RTF':>9}  instructions  seed")
    for demo in DEMONSTRATORS:
        path = TESTBENCHES / demo.testbench
        if not path.exists():
            print(f"{demo.label:<26} (testbench {demo.testbench} not found)")
            continue
        run, whole_s = best_run(path, [], repeat)
        rtf = run.simulation.time_s / run.wall_s
        target = "-" if demo.target_rtf is None else \
            f"{demo.target_rtf:g}x {'met' if rtf >= demo.target_rtf else 'NOT met'}"
        print(f"{demo.label:<26} {run.simulation.time_s * 1e3:8.1f}ms {run.wall_s:8.3f}s "
              f"{rtf:8.3f}x {target:>7}  {whole_s:7.3f}s "
              f"{run.simulation.time_s / whole_s:8.3f}x  {run.simulation.cpu.instructions:>12}  "
              f"{demo.seed_figure}")


def seek_table(repeat: int) -> None:
    """Seek time to settled against the time-optimal bound, per distance."""
    print("\nseek distance  seek time  time-optimal bound  ratio")
    short = TESTBENCHES / "disk_seek_short.toml"
    cases: list[tuple[int, Path, list[tuple[str, object]]]] = [
        (d, short, [("globals.auto_seek_tracks", d),
                    ("testbench.duration", "12 ms" if d >= 1000 else "6 ms")])
        for d in SEEK_DISTANCES_TRACKS]
    cases.append((20_000, TESTBENCHES / "disk_seek_long.toml", []))
    for distance, path, overrides in cases:
        run, _whole_s = best_run(path, overrides, repeat)
        plant = build_plant(load_testbench(path, overrides))
        bound_s = plant.time_optimal_seek_s(distance)  # type: ignore[union-attr]
        seek_s = run.metrics.get("seek_time_s")
        if seek_s is None:
            print(f"{distance:>13}  not settled  {bound_s * 1e3:15.3f} ms")
            continue
        ratio = seek_s / bound_s
        note = ""
        if distance == 20_000:
            verdict = "met" if ratio <= LONG_SEEK_BOUND_RATIO_TARGET else "NOT met"
            note = f"  (target <= {LONG_SEEK_BOUND_RATIO_TARGET}: {verdict})"
        print(f"{distance:>13}  {seek_s * 1e3:6.3f} ms  {bound_s * 1e3:15.3f} ms  "
              f"{ratio:5.2f}{note}")


def main() -> int:
    """Time every demonstrator, then the seeks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (best wins)")
    parser.add_argument("--skip-seeks", action="store_true", help="only the timing table")
    args = parser.parse_args()
    time_the_demonstrators(args.repeat)
    if not args.skip_seeks and (TESTBENCHES / "disk_seek_short.toml").exists():
        seek_table(1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
