"""The outcomes of a CPU run and the reasons it stops, shared by the run loop and its hooks.

``StopKind`` and ``RunResult`` are what :meth:`cosim.iss.cpu.Cpu.run` returns (importable
from ``cosim.iss.cpu`` as well); ``Pause`` and ``Replay`` are the run loop's own.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class StopKind(enum.Enum):
    """Why :meth:`Cpu.run` returned."""

    EXIT = "exit"  # the firmware exited through semihosting
    CYCLE_LIMIT = "cycle_limit"  # the requested cycle count was reached
    IDLE = "idle"  # asleep with nothing scheduled that could wake it
    BREAKPOINT = "breakpoint"  # before the instruction at a breakpoint
    WATCHPOINT = "watchpoint"  # after an access to a watched range
    INTERRUPTED = "interrupted"  # request_stop() from another thread
    HALTED = "halted"  # halt_at(): a simulated instant was reached
    STEPPED = "stepped"  # step() executed one instruction (or entered a handler)


@dataclass(frozen=True)
class RunResult:
    """The outcome of a run: counts are totals since reset."""

    stop: StopKind
    exit_code: int | None
    cycles: int
    instructions: int
    sim_time_s: float


class Replay(enum.Enum):
    """What an emulation step asks of the run loop (besides an exit code or nothing)."""

    NOW = "resume at once to replay a peripheral access"


class Pause(enum.Enum):
    """Why a hook stopped the current run (the run loop acts on it afterwards)."""

    MMIO = "system register access"
    SVC = "svc"
    BKPT = "bkpt"
    EXC_RETURN = "exception return"
    FAULT = "fault"
    SLEEP = "wfe"
    BREAKPOINT = "breakpoint"
    WATCHPOINT = "watchpoint"
