"""Static cycle cost of translated Thumb blocks (all figures in core clock cycles).

A block hook charges each basic block Unicorn translates the sum of its instructions'
costs, computed once here from the instruction bytes alone. Figures come from the
instruction timing tables of the Technical Reference Manuals:

* Cortex-M0: ARM DDI 0432, §3.3 "Instruction set summary", Table 3-1.
* Cortex-M3: ARM DDI 0337, "Processor instruction timings" (§18.2 Table 18-1 in r1p1;
  §3.3 Table 3-1 in r2p0/r2p1), with the "Load/store timings" notes that follow it.
* Cortex-M4: ARM DDI 0439, §3.3 "Processor instruction timings", Table 3-1; FPU
  instructions from the FPU chapter's instruction table (§7.2.3).

Model choices (each is an approximation of a data- or system-dependent figure):

* P, the pipeline refill after a taken branch, is 1-3 in the M3/M4 TRMs; we use 2. The
  M0 table gives a taken branch as 3 cycles, i.e. P = 2 as well.
* Flash wait states are added to P only: sequential fetches are assumed hidden by the
  prefetch buffer, whereas a taken branch has to wait for the new fetch.
* Data-dependent instructions are charged the TRM's upper figure (UDIV/SDIV 12, UMULL 5,
  UMLAL 7 on the M3), so budgets derived from this model are safe upper bounds.
* M3/M4 load/store pipelining follows the TRM's load/store notes: a single load/store
  right after another costs 1 unless its address uses the register the previous load
  wrote; LDRD/STRD/LDM/STM and LDR PC never pipeline. The M0 does not pipeline.
* Instructions made conditional by IT are charged in full whether or not they execute
  (a skipped one really costs 1). A conditional PC write ending a block (B<cond>, CBZ,
  CBNZ, or e.g. BXEQ/POPEQ under IT) is charged 1, the rest as the taken penalty.
* ISB is charged its TRM minimum 1 + P; DSB/DMB 1 (their B may be 0).
* Bus contention, unaligned accesses, store-buffer stalls, IT folding and branch
  speculation are not modelled.
"""

from __future__ import annotations

import dataclasses
import enum
from bisect import bisect_left
from dataclasses import dataclass
from itertools import product

import capstone

__all__ = [
    "UNKNOWN_MNEMONICS",
    "BlockCost",
    "BlockFlags",
    "CoreTiming",
    "CostModel",
    "core_timing",
]


@dataclass(frozen=True)
class CoreTiming:
    """Per-core cycle costs, from the Cortex-M0/M3/M4 TRMs' instruction timing tables.

    Every ``*_cycles`` field is in core clock cycles. Exception figures are not part of
    any block; the exception engine charges them.
    """

    name: str  # "cortex-m0" | "cortex-m3" | "cortex-m4f"
    branch_refill_cycles: int  # P, including flash_wait_states
    flash_wait_states: int
    load_store_cycles: int  # single LDR/STR (any width) not pipelined
    load_store_pipelining: bool  # M3/M4: a single load/store after another costs 1
    load_store_double_cycles: int  # LDRD/STRD: 1 + N with N = 2
    bl_extra_cycles: int  # M0: BL is 4 = 1 + P + 1 (32-bit, fetched as two halfwords)
    pop_pc_extra_cycles: int  # M0: POP {..., PC} is 4 + N = 1 + N + P + 1
    mul_cycles: int
    mla_cycles: int  # MLA/MLS
    long_mul_cycles: int  # UMULL/SMULL
    long_mla_cycles: int  # UMLAL/SMLAL
    divide_cycles: int  # UDIV/SDIV; TRM 2-12 with early termination
    dsp_cycles: int  # M4 DSP extension (SMLAxy, QADD, SADD16, ...)
    mrs_cycles: int
    msr_cycles: int
    cps_cycles: int
    barrier_cycles: int  # DSB/DMB (and ISB before its refill)
    isb_adds_refill: bool  # M3/M4: ISB is 1 + B with B >= P
    sleep_hint_cycles: int  # WFI/WFE, excluding the time spent asleep (W)
    fp_cycles: int  # VADD/VSUB/VMUL/VNMUL/VABS/VNEG/VCVT/VCMP/VMRS/VMSR/VMOV
    fp_mac_cycles: int  # VMLA/VMLS/VNMLA/VNMLS/VFMA/VFMS/VFNMA/VFNMS
    fp_div_sqrt_cycles: int  # VDIV/VSQRT
    fp_load_store_cycles: int  # VLDR/VSTR single precision (pipelines like LDR)
    fp_load_store_double_cycles: int  # VLDR/VSTR double precision
    exception_entry_cycles: int  # interrupt assertion to first handler instruction
    exception_return_cycles: int  # exception return to first interrupted instruction
    tail_chain_cycles: int
    # Extra cycles when the FP extended frame (S0-S15, FPSCR, reserved word) is really
    # stacked or unstacked. With lazy stacking (the reset default) entry only reserves
    # the space, so the exception engine charges entry + 0 unless it models LSPEN = 0.
    fp_context_extra_cycles: int


# Zero-wait-state figures. Where the TRM gives a range we state which end we took.
_M3 = CoreTiming(
    name="cortex-m3",
    branch_refill_cycles=2,
    flash_wait_states=0,
    load_store_cycles=2,
    load_store_pipelining=True,
    load_store_double_cycles=3,
    bl_extra_cycles=0,
    pop_pc_extra_cycles=0,
    mul_cycles=1,
    mla_cycles=2,
    long_mul_cycles=5,  # 3-5
    long_mla_cycles=7,  # 4-7
    divide_cycles=12,  # 2-12
    dsp_cycles=1,  # no DSP extension on the M3; never executes
    mrs_cycles=1,  # the table says "1 or 2" for MRS/MSR/CPS; the common case is 1
    msr_cycles=1,
    cps_cycles=1,
    barrier_cycles=1,  # 1 + B, B >= 0 for DSB/DMB
    isb_adds_refill=True,  # 1 + B, B >= P for ISB
    sleep_hint_cycles=1,
    fp_cycles=1,  # FP figures are the M4F's; other cores fault before executing them
    fp_mac_cycles=3,
    fp_div_sqrt_cycles=14,
    fp_load_store_cycles=2,
    fp_load_store_double_cycles=3,
    exception_entry_cycles=12,
    # The r2p1 TRM prints 12; ARM's knowledge article 16366 corrects it to 10.
    exception_return_cycles=10,
    tail_chain_cycles=6,
    fp_context_extra_cycles=0,
)
_BASE_TIMINGS: dict[str, CoreTiming] = {
    "cortex-m3": _M3,
    # ARMv7-M-only figures (MLA, divide, LDRD, ...) are inherited but never execute.
    "cortex-m0": dataclasses.replace(
        _M3,
        name="cortex-m0",  # P = 2 too: B, BX and MOV PC are 3 in the M0 table
        load_store_pipelining=False,  # no address/data phase overlap on the M0
        bl_extra_cycles=1,
        pop_pc_extra_cycles=1,
        mul_cycles=1,  # "1 or 32": 1 with the fast-multiplier option, assumed here
        mrs_cycles=4,
        msr_cycles=4,
        barrier_cycles=4,  # DSB/DMB/ISB are all 4
        isb_adds_refill=False,
        sleep_hint_cycles=2,
        exception_entry_cycles=16,
        # Not stated in the M0 TRM: assumed equal to entry (same 8-word frame, one bus).
        exception_return_cycles=16,
        tail_chain_cycles=6,  # not stated in the M0 TRM; the M3/M4 figure is assumed
    ),
    # The M4 differs from the M3 in its single-cycle MAC, the DSP extension and the FPU.
    "cortex-m4f": dataclasses.replace(
        _M3,
        name="cortex-m4f",
        mla_cycles=1,
        long_mul_cycles=1,
        long_mla_cycles=1,
        fp_context_extra_cycles=17,  # M4 TRM: entry and exit "plus 17" with the FP frame
    ),
}
_ALIASES = {"cortex-m4": "cortex-m4f"}  # same integer timings; FP figures simply go unused


def core_timing(core: str, flash_wait_states: int = 0) -> CoreTiming:
    """Timing for ``core``; flash wait states (cycles per fetch) are added to P."""
    key = _ALIASES.get(core.lower(), core.lower())
    if key not in _BASE_TIMINGS:
        raise ValueError(f"unknown core {core!r}; expected one of {sorted(_BASE_TIMINGS)}")
    if flash_wait_states < 0:
        raise ValueError("flash_wait_states must be >= 0")
    base = _BASE_TIMINGS[key]
    return dataclasses.replace(
        base,
        branch_refill_cycles=base.branch_refill_cycles + flash_wait_states,
        flash_wait_states=flash_wait_states,
    )


class BlockFlags(enum.IntFlag):
    """What a block contains that the scheduler must act on."""

    NONE = 0
    MASK_CHANGE = 1  # CPSIE/CPSID or MSR to PRIMASK/BASEPRI/BASEPRI_MAX/FAULTMASK/CONTROL
    SLEEP = 2  # WFI/WFE
    COND_BRANCH_END = 4  # last instruction is a conditional branch, taken cost separate
    BARRIER = 8  # DSB/ISB/DMB
    SVC = 16
    BKPT = 32
    UNDECODABLE = 64  # capstone could not decode some bytes (1 cycle per halfword)
    IT_BLOCK = 128  # a load/store made conditional by IT: Unicorn cannot stop inside it


@dataclass(frozen=True, slots=True)
class BlockCost:
    """Cost of one translated block; cycle figures assume a final conditional branch is
    not taken (add ``taken_branch_penalty_cycles`` when it is)."""

    address: int
    size_bytes: int
    cycles: int
    instructions: int
    taken_branch_penalty_cycles: int
    flags: BlockFlags
    offsets: tuple[int, ...]  # start offset of each instruction within the block
    prefix_cycles: tuple[int, ...]  # cycles charged before each instruction
    mask_change_end_offsets: tuple[int, ...]  # offset just after each MASK_CHANGE/SLEEP

    def _index(self, address: int) -> int:
        off = address - self.address
        if off == self.size_bytes:  # the block's end: everything has been charged
            return self.instructions
        i = bisect_left(self.offsets, off)
        if i == self.instructions or self.offsets[i] != off:
            raise ValueError(f"{address:#x} is not an instruction start in this block")
        return i

    def tail(self, start: int, end: int) -> BlockCost:
        """Instructions ``start`` to ``end`` as a block of their own, costed in this block's
        context: a load that pipelined with the instruction before ``start`` still does.

        Unicorn translates such a block when the CPU resumes inside this one (after a
        stop-and-replay or an exact stop at a deadline).
        """
        i, j = self._index(start), self._index(end)
        shift = start - self.address
        base = self.cycles_before(start)
        whole = end == self.address + self.size_bytes
        masks = tuple(m - shift for m in self.mask_change_end_offsets
                      if shift < m <= end - self.address)
        flags = self.flags if whole else self.flags & ~BlockFlags.COND_BRANCH_END
        if not masks:
            flags &= ~(BlockFlags.MASK_CHANGE | BlockFlags.SLEEP)
        return BlockCost(start, end - start, self.cycles_before(end) - base, j - i,
                         self.taken_branch_penalty_cycles if whole else 0, flags,
                         tuple(o - shift for o in self.offsets[i:j]),
                         tuple(p - base for p in self.prefix_cycles[i:j]), masks)

    def cycles_before(self, address: int) -> int:
        """Cycles charged before the instruction at ``address``; the block's end address
        is accepted (returns ``cycles``) so mask_change_end_offsets can be looked up."""
        i = self._index(address)
        return self.cycles if i == self.instructions else self.prefix_cycles[i]

    def instructions_before(self, address: int) -> int:
        """Instructions before ``address`` (an instruction start or the block's end)."""
        return self._index(address)

    def boundary_at_or_after(self, cycles_into_block: int) -> int | None:
        """Address of the first instruction whose prefix cycles >= ``cycles_into_block``,
        or None when that lies past the last instruction start."""
        i = bisect_left(self.prefix_cycles, cycles_into_block)
        return None if i == self.instructions else self.address + self.offsets[i]


# Instruction classes. Integers rather than an Enum keep the per-instruction loop cheap.
_ALU, _MUL, _MLA, _LMUL, _LMLA, _DIV, _DSP, _LOAD = range(8)
_STORE, _LSD, _LDM, _B, _BL, _BX, _CBZ, _TB = range(8, 16)
_IT, _MRS, _MSR, _CPS, _DMB, _ISB, _SLEEP, _SVC = range(16, 24)
_BKPT, _FP, _FPMAC, _FPDIV, _VLS, _VLDM, _VMOV = range(24, 31)

_CLASSES: dict[int, str] = {
    _ALU: "mov movw movt mvn cpy add addw adc adr sub subw sbc rsb neg cmp cmn tst teq "
    "and orr orn eor bic lsl lsr asr ror rrx ssat usat clz rbit rev rev16 revsh sxtb sxth "
    "uxtb uxth bfi bfc ubfx sbfx clrex nop sev yield dbg pld pli udf",  # PLD/PLI/UDF: 1
    _MUL: "mul",
    _MLA: "mla mls",
    _LMUL: "umull smull",
    _LMLA: "umlal smlal",
    _DIV: "udiv sdiv",
    _DSP: "sxtab sxtah uxtab uxtah sxtb16 uxtb16 sxtab16 uxtab16 ssat16 usat16 pkhbt pkhtb "
    "sel qadd qsub qdadd qdsub usad8 usada8 smlabb smlabt smlatb smlatt smlad smladx smlsd "
    "smlsdx smlawb smlawt smulbb smulbt smultb smultt smulwb smulwt smmul smmulr smmla "
    "smmlar smmls smmlsr smuad smuadx smusd smusdx smlalbb smlalbt smlaltb smlaltt smlald "
    "smlaldx smlsld smlsldx umaal "
    + " ".join(
        p + op
        for p in ("s", "q", "sh", "u", "uq", "uh")
        for op in ("add8", "add16", "sub8", "sub16", "asx", "sax")
    ),
    # STREX writes a status register and the TRM says it pipelines like a load.
    _LOAD: "ldr ldrb ldrh ldrsb ldrsh ldrt ldrbt ldrht ldrsbt ldrsht ldrex ldrexb ldrexh "
    "strex strexb strexh",
    _STORE: "str strb strh strt strbt strht",
    _LSD: "ldrd strd",
    _LDM: "ldm ldmia ldmdb ldmfd ldmea stm stmia stmdb stmea stmfd push pop",
    _B: "b",
    _BL: "bl",
    _BX: "bx blx",
    _CBZ: "cbz cbnz",
    _TB: "tbb tbh",
    _IT: " ".join("it" + "".join(m) for n in range(4) for m in product("te", repeat=n)),
    _MRS: "mrs",
    _MSR: "msr",
    _CPS: "cpsie cpsid",
    _DMB: "dmb dsb",
    _ISB: "isb",
    _SLEEP: "wfi wfe",
    _SVC: "svc",
    _BKPT: "bkpt",
    _FP: "vadd vsub vmul vnmul vabs vneg vcvt vcvtb vcvtt vcvtr vcmp vcmpe vmrs vmsr",
    _FPMAC: "vmla vmls vnmla vnmls vfma vfms vfnma vfnms",
    _FPDIV: "vdiv vsqrt",
    _VLS: "vldr vstr",
    _VLDM: "vldmia vldmdb vstmia vstmdb vldm vstm vpush vpop",
    _VMOV: "vmov",
}
_TABLE: dict[str, int] = {n: c for c, names in _CLASSES.items() for n in names.split()}
_CONDS = frozenset(
    ["eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le"]
)
_MASK_REGS = frozenset(["primask", "basepri", "basepri_max", "faultmask", "control"])

UNKNOWN_MNEMONICS: set[str] = set()
"""Base mnemonics capstone decoded that no timing table covers (charged 1 cycle each)."""

_CLASSIFY_MEMO: dict[str, tuple[int, bool]] = {}
# Plain ints: IntFlag arithmetic in the per-instruction loop costs about a microsecond each.
_F_MASK = int(BlockFlags.MASK_CHANGE)
_F_SLEEP = int(BlockFlags.SLEEP)
_F_COND = int(BlockFlags.COND_BRANCH_END)
_F_BARRIER = int(BlockFlags.BARRIER)
_F_SVC = int(BlockFlags.SVC)
_F_BKPT = int(BlockFlags.BKPT)
_F_UNDECODABLE = int(BlockFlags.UNDECODABLE)
_F_IT = int(BlockFlags.IT_BLOCK)


def _classify(mnemonic: str) -> tuple[int, bool]:
    """(class, made conditional by IT or a B<cond> suffix) for a capstone mnemonic."""
    base = mnemonic.split(".", 1)[0]
    cls = _TABLE.get(base)
    if cls is not None:
        return cls, False
    # Try a condition suffix before a flag-setting "s": "bls" is B+LS, "lsls" is LSL+S.
    # No table name is a stem that would make a flag-setting form parse as conditional.
    if base[-2:] in _CONDS:
        stem = base[:-2]
        cls = _TABLE.get(stem)
        if cls is None and stem.endswith("s"):
            cls = _TABLE.get(stem[:-1])
        if cls is not None:
            return cls, True
    if base.endswith("s"):
        cls = _TABLE.get(base[:-1])
        if cls is not None:
            return cls, False
    UNKNOWN_MNEMONICS.add(base)
    return _ALU, False


def _classify_memo(mnemonic: str) -> tuple[int, bool]:
    hit = _CLASSIFY_MEMO.get(mnemonic)
    if hit is None:
        hit = _CLASSIFY_MEMO[mnemonic] = _classify(mnemonic)
    return hit


def _thumb_length(code: bytes, off: int) -> int:
    """Length of the Thumb instruction at ``off`` from its first halfword alone."""
    if off + 2 > len(code):
        return len(code) - off
    top5 = code[off + 1] >> 3  # little-endian: bits 15..11 are in the second byte
    return 4 if top5 >= 0b11101 and off + 4 <= len(code) else 2


def _reg_count(ops: str) -> int:
    """Registers in a {reglist}; D registers count twice (two words each)."""
    brace = ops.find("{")
    n = ops.count(",", brace) + 1 if brace >= 0 else 1
    return 2 * n if ops[brace + 1 : brace + 2] == "d" else n


# Block costs by (core timing, address, exact bytes), shared by every CostModel of the
# process: a sweep or a testbench's variants run the same firmware again and again, and
# decoding its blocks costs a short run a few percent of its time. BlockCost is frozen.
_SHARED_COSTS: dict[tuple[CoreTiming, int, bytes], BlockCost] = {}
_SHARED_COSTS_KEPT = 1 << 16


class CostModel:
    """Computes BlockCost for blocks of one core; holds its own capstone instance."""

    def __init__(self, timing: CoreTiming) -> None:
        self.timing = timing
        self._md = capstone.Cs(
            capstone.CS_ARCH_ARM, capstone.CS_MODE_THUMB | capstone.CS_MODE_MCLASS
        )
        self._md.detail = False  # disasm_lite is ~10x cheaper than detailed decoding

    def block_cost(self, address: int, code: bytes) -> BlockCost:
        """Cost of the block whose exact bytes are ``code``, loaded at ``address``."""
        key = (self.timing, address, code)
        cost = _SHARED_COSTS.get(key)
        if cost is None:
            cost = self._cost(address, code, 0)
            if len(_SHARED_COSTS) < _SHARED_COSTS_KEPT:
                _SHARED_COSTS[key] = cost
        return cost

    def instruction_cycles(self, address: int, code: bytes) -> int:
        """Cycles of the first instruction in ``code`` alone (not pipelined with any
        predecessor; a conditional branch is charged as not taken)."""
        return self._cost(address, code, 1).cycles

    def _cost(self, address: int, code: bytes, max_instructions: int) -> BlockCost:
        """Shared decoder loop; max_instructions == 0 means the whole of ``code``."""
        limit = max_instructions or len(code)  # never more instructions than bytes
        t = self.timing
        p = t.branch_refill_cycles
        ls_cost = t.load_store_cycles
        pipelining = t.load_store_pipelining
        offsets: list[int] = []
        prefix: list[int] = []
        mask_ends: list[int] = []
        flags = 0
        total = 0
        penalty = 0
        last_cond_pc_write = False
        prev_single_ls = False  # previous instruction was a pipelinable load/store
        prev_dest = ""  # register the previous load wrote, for the dependency check
        it_remaining = 0  # instructions still covered by the last IT
        size = len(code)
        off = 0
        while off < size and len(offsets) < limit:
            chunk = code if off == 0 else code[off:]
            for _addr, isz, mnem, ops in self._md.disasm_lite(
                chunk, address + off, limit - len(offsets)
            ):
                cls, cond = _classify_memo(mnem)
                if it_remaining:
                    it_remaining -= 1
                    if cls in (_LOAD, _STORE, _VLS, _LSD, _LDM):
                        flags |= _F_IT
                cost = 1
                pc_write = False
                single_ls = False
                dest = ""
                if cls == _ALU:
                    if ops.startswith("pc") and mnem[:3] in ("mov", "add"):
                        cost, pc_write = 1 + p, True
                elif cls in (_LOAD, _STORE, _VLS):
                    if cls == _LOAD and ops.startswith("pc"):  # blocking, never pipelined
                        cost, pc_write = ls_cost + p, True
                    elif cls == _VLS and ops.startswith("d"):
                        cost = t.fp_load_store_double_cycles
                    else:
                        single_ls = True
                        cost = ls_cost if cls != _VLS else t.fp_load_store_cycles
                        # TRM load/store notes: the next load/store saves a cycle unless
                        # its address uses the register the previous load wrote.
                        if pipelining and prev_single_ls:
                            lb = ops.find("[")
                            addr_regs = ops[lb + 1 : ops.find("]", lb)].split(", ")
                            if not prev_dest or prev_dest not in addr_regs:
                                cost = 1
                        if cls == _LOAD:
                            dest = ops.split(",", 1)[0]
                elif cls == _B:
                    if not cond:
                        cost, pc_write = 1 + p, True
                    else:
                        pc_write = True  # charged 1 here, P more if taken
                elif cls == _LDM:
                    cost = 1 + _reg_count(ops)
                    if ops.endswith("pc}"):
                        cost += p + t.pop_pc_extra_cycles
                        pc_write = True
                elif cls == _BL:
                    cost, pc_write = 1 + p + t.bl_extra_cycles, True
                elif cls == _BX:
                    cost, pc_write = 1 + p, True
                elif cls == _CBZ:
                    cond = pc_write = True
                elif cls == _TB:
                    cost, pc_write = 2 + p, True
                elif cls == _MUL:
                    cost = t.mul_cycles
                elif cls == _MLA:
                    cost = t.mla_cycles
                elif cls == _LMUL:
                    cost = t.long_mul_cycles
                elif cls == _LMLA:
                    cost = t.long_mla_cycles
                elif cls == _DIV:
                    cost = t.divide_cycles
                elif cls == _DSP:
                    cost = t.dsp_cycles
                elif cls == _LSD:
                    cost = t.load_store_double_cycles  # never pipelined (TRM notes)
                elif cls == _FP:
                    cost = t.fp_cycles
                elif cls == _FPMAC:
                    cost = t.fp_mac_cycles
                elif cls == _FPDIV:
                    cost = t.fp_div_sqrt_cycles
                elif cls == _VLDM:
                    cost = 1 + _reg_count(ops)
                elif cls == _VMOV:
                    cost = 2 if ops.count(",") >= 2 else 1  # two core registers: 2
                elif cls == _MRS:
                    cost = t.mrs_cycles
                elif cls == _MSR:
                    cost = t.msr_cycles
                    if ops.split(",", 1)[0] in _MASK_REGS:
                        flags |= _F_MASK
                        mask_ends.append(off + isz)
                elif cls == _CPS:
                    cost = t.cps_cycles
                    flags |= _F_MASK
                    mask_ends.append(off + isz)
                elif cls == _SLEEP:
                    cost = t.sleep_hint_cycles
                    flags |= _F_SLEEP
                    mask_ends.append(off + isz)
                elif cls in (_DMB, _ISB):
                    cost = t.barrier_cycles + (p if cls == _ISB and t.isb_adds_refill else 0)
                    flags |= _F_BARRIER
                elif cls == _IT:
                    it_remaining = len(mnem) - 1  # "it" covers 1 instruction, "itte" 3
                elif cls == _SVC:
                    flags |= _F_SVC  # entry is charged by the exception engine
                elif cls == _BKPT:
                    flags |= _F_BKPT

                offsets.append(off)
                prefix.append(total)
                if cond and pc_write:
                    # A skipped instruction costs 1; charge the rest only if taken.
                    penalty = cost - 1 if cls not in (_B, _CBZ) else p
                    cost = 1
                    last_cond_pc_write = True
                else:
                    last_cond_pc_write = False
                total += cost
                prev_single_ls, prev_dest = single_ls, dest
                off += isz
            if off < size and len(offsets) < limit:
                # Capstone stopped on bytes it cannot decode: charge one cycle per
                # halfword of that instruction, then resume after it.
                n = _thumb_length(code, off)
                offsets.append(off)
                prefix.append(total)
                total += max(1, n // 2)
                flags |= _F_UNDECODABLE
                prev_single_ls, prev_dest, last_cond_pc_write = False, "", False
                off += n

        if last_cond_pc_write:
            flags |= _F_COND
        else:
            penalty = 0
        return BlockCost(
            address=address,
            size_bytes=size if not max_instructions else off,
            cycles=total,
            instructions=len(offsets),
            taken_branch_penalty_cycles=penalty,
            flags=BlockFlags(flags),
            offsets=tuple(offsets),
            prefix_cycles=tuple(prefix),
            mask_change_end_offsets=tuple(mask_ends),
        )
