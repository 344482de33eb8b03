"""Batched access to 32-bit core registers with one call into libunicorn.

The Python binding's ``reg_read_batch`` picks a value class per register and costs about
15 µs for a handful of registers. Each batch here prebuilds its ctypes arrays and calls
libunicorn through :mod:`cosim.iss.unicorn_calls`: about 0.6 µs for one register and
0.9 µs for thirteen. That matters on every exception entry, every timed access and every
run-loop turn.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from typing import Any

from unicorn import UcError

from cosim.iss.unicorn_calls import REG_READ_BATCH, REG_WRITE_BATCH, engine_handle


class RegisterBatch:
    """A fixed list of 32-bit registers, read or written together."""

    def __init__(self, uc: Any, register_ids: Sequence[int]) -> None:
        count = len(register_ids)
        self._count = count
        self._ids = (ctypes.c_int * count)(*register_ids)
        self._values = (ctypes.c_uint32 * count)()
        base = ctypes.addressof(self._values)
        self._pointers = (ctypes.c_void_p * count)(*(base + 4 * i for i in range(count)))
        # Everything a call passes, converted once.
        self._arguments = (engine_handle(uc), self._ids, self._pointers, count)

    def read(self) -> list[int]:
        """The registers' current values, in the order given."""
        status = REG_READ_BATCH(*self._arguments)
        if status != 0:
            raise UcError(status)
        return self._values[:]

    def write(self, values: Sequence[int]) -> None:
        """Set the registers to ``values`` (each taken modulo 2**32), in the order given."""
        for i, value in enumerate(values):
            self._values[i] = value & 0xFFFFFFFF
        status = REG_WRITE_BATCH(*self._arguments)
        if status != 0:
            raise UcError(status)


class CoreRegister(RegisterBatch):
    """One 32-bit register, through the same fast path."""

    def __init__(self, uc: Any, register_id: int) -> None:
        super().__init__(uc, [register_id])

    def get(self) -> int:
        """The current value."""
        status = REG_READ_BATCH(*self._arguments)
        if status != 0:
            raise UcError(status)
        return self._values[0]

    def set(self, value: int) -> None:
        """Write ``value``."""
        self._values[0] = value & 0xFFFFFFFF
        status = REG_WRITE_BATCH(*self._arguments)
        if status != 0:
            raise UcError(status)
