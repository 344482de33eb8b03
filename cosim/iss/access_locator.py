"""Which instruction of a block made a memory-mapped access, from the registers.

Unicorn reports a block's start as the PC inside an MMIO callback, and it cannot stop
inside an IT block, so stop-and-replay cannot time an access there. The registers are
current at the callback, though: decoding the block's loads and stores and evaluating
their addresses finds the instruction, and with it the exact cycle, without stopping.
The registers can leave two candidates (an earlier store whose base register was loaded
again since, and now happens to hold the same address): only the candidate whose own
direction matches, and for a store whose source register holds the value written, is
kept. Still ambiguous, the locator gives up and the CPU stops and replays the access.
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass
from typing import Any

import capstone
from unicorn.arm_const import UC_ARM_REG_LR, UC_ARM_REG_R0, UC_ARM_REG_SP

from cosim.iss.register_batch import RegisterBatch
from cosim.iss.timing.cost_model import BlockCost

_OPERAND = re.compile(
    r"\[(?P<base>r\d+|sp|ip|fp|sb|sl|lr)"
    r"(?:, #(?P<imm>-?(?:0x)?[0-9a-f]+))?"
    r"(?:, (?P<index>r\d+|ip|fp|sb|sl|lr)(?:, lsl #(?P<shift>\d+))?)?\]"
)
_ALIASES = {"sb": "r9", "sl": "r10", "fp": "r11", "ip": "r12"}
_NAMES = [f"r{i}" for i in range(13)] + ["sp", "lr"]


# Stores with one source register whose value the callback can check, by width.
_STORE_WIDTH_MASKS = {"str": 0xFFFFFFFF, "strb": 0xFF, "strh": 0xFFFF}


# Decoded blocks by (address, code bytes), shared by every locator of the process: a
# testbench run makes a new CPU, and capstone's decoding of each block that touches a
# peripheral cost the 20 ms disk seek about 4 % of its first 2 ms. Keyed by content, so
# changed code is decoded again.
_DECODED_KEPT = 4096
_decoded: dict[tuple[int, bytes], list[_MemoryOperand]] = {}
_decoded_lock = threading.Lock()  # simulations run from several threads share the table

_REGISTER_IDS = {name: UC_ARM_REG_R0 + i for i, name in enumerate(_NAMES[:13])}
_REGISTER_IDS.update(sp=UC_ARM_REG_SP, lr=UC_ARM_REG_LR)


def register_id(name: str) -> int:
    """Unicorn's id of a core register named as the locator names them (r0..r12, sp, lr)."""
    return _REGISTER_IDS[name]


@dataclass(frozen=True)
class _MemoryOperand:
    """A load or store of a block: where it is and how its address is formed."""

    address: int
    base: str
    imm: int
    index: str
    shift: int
    is_store: bool
    source: str  # the stored register when its value can be checked, else ""
    width_mask: int


class AccessLocator:
    """Finds the load/store instruction of a block that accessed an address."""

    def __init__(self, uc: Any) -> None:
        self._uc = uc
        self._md = capstone.Cs(capstone.CS_ARCH_ARM,
                               capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS)
        self._registers = RegisterBatch(uc, [*(UC_ARM_REG_R0 + i for i in range(13)),
                                             UC_ARM_REG_SP, UC_ARM_REG_LR])
        self._operands: dict[tuple[int, int], list[_MemoryOperand]] = {}
        # The loads (False) and stores (True) of a block, by (address, size, is_store).
        self._by_direction: dict[tuple[int, int, bool], list[_MemoryOperand]] = {}
        # A batch of just the base and index registers, per sole candidate.
        self._address_registers: dict[int, RegisterBatch] = {}

    def forget(self) -> None:
        """Drop every decoded block (the code in memory changed)."""
        self._operands.clear()
        self._by_direction.clear()
        self._address_registers.clear()

    def _memory_operands(self, block: BlockCost) -> list[_MemoryOperand]:
        key = (block.address, block.size_bytes)
        cached = self._operands.get(key)
        if cached is None:
            code = bytes(self._uc.mem_read(block.address, block.size_bytes))
            with _decoded_lock:
                cached = _decoded.get((block.address, code))
                if cached is None:
                    cached = self._decode(block.address, code)
                    if len(_decoded) >= _DECODED_KEPT:
                        _decoded.pop(next(iter(_decoded)))
                    _decoded[(block.address, code)] = cached
            self._operands[key] = cached
        return cached

    def _decode(self, block_address: int, code: bytes) -> list[_MemoryOperand]:
        """The loads and stores of the Thumb ``code`` at ``block_address``, in order."""
        decoded = []
        for address, _size, mnemonic, ops in self._md.disasm_lite(code, block_address):
            match = _OPERAND.search(ops)
            if match is None or not mnemonic.startswith(("ldr", "str", "ldm", "stm")):
                continue
            base = _ALIASES.get(match["base"], match["base"])
            index = _ALIASES.get(match["index"] or "", match["index"] or "")
            is_store = mnemonic.startswith(("str", "stm"))
            source = ops.split(",")[0].strip()
            source = _ALIASES.get(source, source)
            width = _STORE_WIDTH_MASKS.get(mnemonic.split(".")[0][:4])
            checked_source = source if is_store and width and source in _NAMES else ""
            decoded.append(_MemoryOperand(address, base, int(match["imm"] or "0", 0), index,
                                          int(match["shift"] or "0"), is_store,
                                          checked_source, width or 0))
        return decoded

    def candidates(self, block: BlockCost, is_write: bool) -> list[_MemoryOperand]:
        """The block's stores (``is_write``) or loads the locator considers, in order."""
        key = (block.address, block.size_bytes, is_write)
        candidates = self._by_direction.get(key)
        if candidates is None:
            candidates = [op for op in self._memory_operands(block) if op.is_store == is_write]
            self._by_direction[key] = candidates
        return candidates

    def locate(self, block: BlockCost, address: int, is_write: bool,
               value: int | None = None) -> int | None:
        """The address of the one instruction that made this access, else None.

        ``value`` is what a store writes; it rules out a store whose source register
        holds something else.
        """
        key = (block.address, block.size_bytes, is_write)
        candidates = self._by_direction.get(key)
        if candidates is None:
            candidates = [op for op in self._memory_operands(block) if op.is_store == is_write]
            self._by_direction[key] = candidates
        if len(candidates) == 1:
            return self._check_sole_candidate(candidates[0], address, value)
        values = dict(zip(_NAMES, self._registers.read(), strict=True))
        found = []
        for operand in candidates:
            effective = values[operand.base] + operand.imm
            if operand.index:
                effective += values[operand.index] << operand.shift
            if effective & 0xFFFFFFFF != address:
                continue
            if value is not None and operand.source and \
                    values[operand.source] & operand.width_mask != value & operand.width_mask:
                continue
            found.append(operand.address)
        return found[0] if len(found) == 1 else None

    def _check_sole_candidate(self, operand: _MemoryOperand, address: int,
                              value: int | None) -> int | None:
        # The common case (one load or one store of that direction in the block): read
        # only the registers it uses. They must still match, because an access can also
        # come from an instruction the decoder leaves out (LDM, STRD, PUSH).
        batch = self._address_registers.get(operand.address)
        if batch is None:
            names = [operand.base, operand.index or operand.base, operand.source or operand.base]
            batch = RegisterBatch(self._uc, [_REGISTER_IDS[name] for name in names])
            self._address_registers[operand.address] = batch
        base, index, source = batch.read()
        effective = base + operand.imm + ((index << operand.shift) if operand.index else 0)
        if effective & 0xFFFFFFFF != address:
            return None
        if value is not None and operand.source and \
                source & operand.width_mask != value & operand.width_mask:
            return None
        return operand.address
