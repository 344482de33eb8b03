"""What a Cpu answers about its firmware's memory and symbols (split from cpu.py)."""

from __future__ import annotations

from typing import Any

from cosim.iss.elf import ElfImage


class FirmwareInspection:
    """Reading firmware globals and naming code addresses; mixed into :class:`Cpu`."""

    image: ElfImage | None
    uc: Any

    def read_words(self, symbol: str, count: int = 1) -> list[int]:
        """``count`` 32-bit words of the firmware global ``symbol`` (KeyError if absent)."""
        if self.image is None:
            raise KeyError(f"no firmware loaded, so no symbol {symbol!r}")
        raw = bytes(self.uc.mem_read(self.image.address_of(symbol), 4 * count))
        return [int.from_bytes(raw[4 * i : 4 * i + 4], "little") for i in range(count)]

    def describe(self, address: int) -> str:
        """``function (file:line)`` for an address, or its hex form without symbols."""
        if self.image is None:
            return f"0x{address:08x}"
        return str(self.image.locate(address))
