"""ISS speed: cosim (native cycle clock) against qemu-system-arm -icount shift=0.

Both simulators run the same ELF at two iteration counts; the MIPS figure is the extra
instructions over the extra wall time, so process and ELF start-up cancel out. The
instruction count is cosim's (both execute the same instruction stream). Two workloads:
alu_bound.elf (integer arithmetic in registers) and compute.elf (CRC, sieve, matrix
multiply and sort: dominated by loads and stores). Prints each simulator's MIPS and the
ratio, per workload.

A third row runs the ELF on Unicorn alone (the same memory map, no cycle clock, no
peripherals): the ceiling for any clock built on Unicorn hooks. Its ratio to QEMU is
Unicorn's own limit, and cosim's ratio to it is what the cycle clock costs. On
load/store-heavy code the stock Unicorn 2.1.4 is the limit: it emits an exit-request helper
call after every guest load and store (perf shows ``helper_check_exit_request`` as the top
symbol), which QEMU's translated code does not. ``make setup`` rebuilds Unicorn without it
(scripts/unicorn_patch.py); the first line printed says which library ran.

    .venv/bin/python bench/iss_speed.py [--workload alu_bound|compute] [--repeat N]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from unicorn import UC_ARCH_ARM, UC_HOOK_INTR, UC_MODE_THUMB, Uc
from unicorn import arm_const as arm

from cosim.iss.board import load_board
from cosim.iss.cpu import UNICORN_CPU_MODELS, Cpu
from cosim.iss.elf import ElfImage
from cosim.iss.memory_map import MemoryMap
from cosim.iss.unicorn_calls import unicorn_patch_level

sys.path.insert(0, str(Path(__file__).resolve().parent))
from elf_patch import patched_copy

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "build/firmware/generic-m3/examples"
# (short run, long run) iteration counts: the long one takes about a second on QEMU.
WORKLOADS = {"alu_bound": (200, 2200), "compute": (4, 24)}
ITERATIONS_SYMBOL = "bench_iterations"


def run_cosim(elf: Path, board: str, clock: str | None) -> tuple[float, int]:
    """(wall seconds, instructions) of one in-process run."""
    cpu = Cpu(load_board(board), ElfImage.load(elf), console=lambda _text: None, clock_kind=clock)
    started = time.perf_counter()
    result = cpu.run()
    wall_s = time.perf_counter() - started
    if result.exit_code != 0:
        raise SystemExit(f"{elf} exited with {result.exit_code} on cosim")
    return wall_s, result.instructions


_SEMIHOSTING_EXITS = (0x18, 0x20)  # SYS_EXIT, SYS_EXIT_EXTENDED


def run_bare_unicorn(elf: Path, board_name: str) -> float:
    """Wall seconds of one run on Unicorn alone: cosim's memory map, no hooks but one
    interrupt hook that skips semihosting calls and stops at the exit call."""
    board = load_board(board_name)
    image = ElfImage.load(elf)
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.ctl_set_cpu_model(UNICORN_CPU_MODELS[board.core])
    MemoryMap(uc, board)
    for segment in image.segments:
        uc.mem_write(segment.physical_address, segment.data)
        if segment.virtual_address != segment.physical_address:
            uc.mem_write(segment.virtual_address, segment.data)
    stack_pointer, reset = image.vector_table()
    uc.reg_write(arm.UC_ARM_REG_SP, stack_pointer)

    def on_interrupt(uc: Uc, _number: int, _user: object) -> None:
        if uc.reg_read(arm.UC_ARM_REG_R0) in _SEMIHOSTING_EXITS:
            uc.emu_stop()
        else:  # console output: skip the bkpt (rare, so the PC write costs nothing here)
            uc.reg_write(arm.UC_ARM_REG_PC, (uc.reg_read(arm.UC_ARM_REG_PC) + 2) | 1)

    uc.hook_add(UC_HOOK_INTR, on_interrupt)
    started = time.perf_counter()
    uc.emu_start(reset | 1, board.flash.end - 2)
    return time.perf_counter() - started


def run_qemu(qemu: str, elf: Path) -> float:
    """Wall seconds of one qemu-system-arm -icount shift=0 process."""
    command = [qemu, "-M", "lm3s6965evb", "-nographic", "-monitor", "none", "-serial", "none",
               "-semihosting-config", "enable=on,target=native", "-icount", "shift=0",
               "-kernel", str(elf)]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, timeout=600, check=False)
    wall_s = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"qemu exited with {done.returncode}: {done.stderr.decode()[-400:]}")
    return wall_s


def unicorn_build() -> str:
    """Which Unicorn library runs: the stock wheel, or cosim's rebuild and its level."""
    level = unicorn_patch_level()
    return "stock wheel" if level == 0 else f"with cosim changes, level {level}"


def best(samples: list[float]) -> float:
    """The fastest of repeated measurements: the least disturbed by the machine."""
    return min(samples)


def measure(elf: Path, small_n: int, large_n: int, qemu: str, args: argparse.Namespace) -> float:
    """Print both simulators' MIPS on ``elf`` and return the ratio cosim / QEMU.

    The runs interleave, one of each kind per round, so a change in the machine's load
    falls on all of them alike; each figure takes the best of its rounds.
    """
    walls: dict[str, list[float]] = {}
    instructions = 0
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        small = patched_copy(elf, ITERATIONS_SYMBOL, small_n, folder)
        large = patched_copy(elf, ITERATIONS_SYMBOL, large_n, folder)
        for _round in range(args.repeat):
            small_s, small_count = run_cosim(small, args.board, args.clock)
            large_s, large_count = run_cosim(large, args.board, args.clock)
            instructions = large_count - small_count
            for kind, wall_s in (("cosim small", small_s), ("cosim large", large_s),
                                 ("qemu small", run_qemu(qemu, small)),
                                 ("qemu large", run_qemu(qemu, large)),
                                 ("bare small", run_bare_unicorn(small, args.board)),
                                 ("bare large", run_bare_unicorn(large, args.board))):
                walls.setdefault(kind, []).append(wall_s)

    def mips(kind: str) -> float:
        return instructions / (best(walls[f"{kind} large"]) - best(walls[f"{kind} small"])) / 1e6

    cosim_mips, qemu_mips, bare_mips = mips("cosim"), mips("qemu"), mips("bare")
    ratio = cosim_mips / qemu_mips
    print(f"workload {elf.name}: {large_n - small_n} extra iterations, "
          f"{instructions} extra instructions")
    print(f"  cosim ({args.clock} clock):          {cosim_mips:8.1f} MIPS")
    print(f"  qemu-system-arm -icount shift=0:   {qemu_mips:8.1f} MIPS")
    print(f"  ratio cosim / qemu-icount:         {ratio:8.2f}x  (target >= 1.0, aim 1.2)")
    print(f"  Unicorn alone (no clock, ceiling): {bare_mips:8.1f} MIPS = "
          f"{bare_mips / qemu_mips:.2f}x qemu-icount; cosim = {cosim_mips / bare_mips:.2f}x of it")
    return ratio


def main() -> int:
    """Measure and print the MIPS of both simulators and their ratio, per workload."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workload", choices=sorted(WORKLOADS), action="append",
                        help="run only this workload (repeatable); default: all")
    parser.add_argument("--board", default="generic-m3")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--clock", default="native", choices=("native", "python"))
    args = parser.parse_args()
    qemu = shutil.which("qemu-system-arm")
    if qemu is None:
        print("qemu-system-arm is missing: scripts/install-toolchain.sh --qemu installs it")
        return 2
    print(f"Unicorn: {unicorn_build()}")
    for name in args.workload or list(WORKLOADS):
        small_n, large_n = WORKLOADS[name]
        measure(EXAMPLES / f"{name}.elf", small_n, large_n, qemu, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
