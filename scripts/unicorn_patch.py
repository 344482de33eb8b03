"""cosim's changes to Unicorn's C sources, applied to an unpacked Unicorn source release.

Unicorn 2.1.4 emits a helper call after every guest load and store, and another at every
block's start, to see whether an exit was requested (perf shows
``helper_check_exit_request`` as the top symbol on load/store-heavy firmware). QEMU's own
translated code does neither. The changes:

1. No exit check after each load and store in translated code. A RAM access on the fast
   path cannot request an exit (nothing runs during it; a request from another thread is
   seen at the next block's start). An access on the slow path (MMIO
   callbacks, memory hooks, invalid accesses) checks once it has finished and, when an
   exit was requested, leaves with the PC restored to the accessing instruction, so the
   access reruns on resume: the same behaviour as before, which cosim's stop-and-replay
   timing relies on (DESIGN.md).
2. At each block's start, an inline test of the exit-request counter; the helper runs
   only when an exit was requested.
3. ``uc_cosim_patch_level()``, exported, so cosim can tell this build from the stock one.
4. An inline cycle clock (``uc_cosim_set_clock``): translated code charges each block its
   cost itself and calls cosim's C hook only when a deadline falls in the block or
   something asks for attention. The block's cost, instruction count and taken-branch
   penalty are constants in its translated code, asked of cosim once the block is
   translated (cosim drops a translation whose cost changes); while profiling, each
   translation also counts itself in a record of its own. The clock's state lives in
   memory inside the CPU (``uc_cosim_clock_memory``), where translated code reaches it
   from the env register. The generator is in
   scripts/unicorn_inline_clock.c. The stock way, a block hook called from every block,
   costs about as much as the block itself on short blocks. The state and record layouts
   arrive as byte offsets (``struct uc_cosim_clock``), filled in by ``cc_inline_attach``
   in cosim/iss/timing/_cycleclock.c.

Only the Arm target is built. Every change asserts that the text it replaces is there
exactly once, so a new Unicorn release fails loudly here rather than half-patched.

    python scripts/unicorn_patch.py UNPACKED_SOURCE_DIR
"""

from __future__ import annotations

import sys
from pathlib import Path

PATCH_LEVEL = 12

_SLOW_PATH_EXIT = '''
/* cosim: an exit requested during a slow-path access (an MMIO callback's emu_stop, an
   invalid access) leaves at the accessing instruction, which reruns on resume. A RAM
   access on the fast path cannot request one, so translated code carries no check. */
static void cosim_exit_after_slow_access(CPUArchState *env, uintptr_t retaddr)
{
    struct uc_struct *uc = env->uc;
    if (retaddr == 0 || !cpu_loop_exit_requested(uc->cpu)) {
        return;
    }
    if (uc->nested_level == 1) {
        tb_exec_unlock(uc);
    }
    uc->cpu->tcg_exit_req = 0;
    if (uc->skip_sync_pc_on_exit) {
        uc->skip_sync_pc_on_exit = false;
        cpu_loop_exit(uc->cpu);
    }
    cpu_loop_exit_restore(uc->cpu, retaddr);
}
'''

_LOAD_SIGNATURE = '''static inline uint64_t
load_helper{suffix}(CPUArchState *env, target_ulong addr, TCGMemOpIdx oi,
            uintptr_t retaddr, MemOp op, bool code_read,
            FullLoadHelper *full_load)'''

_STORE_SIGNATURE = '''static inline void
store_helper{suffix}(CPUArchState *env, target_ulong addr, uint64_t val,
             TCGMemOpIdx oi, uintptr_t retaddr, MemOp op)'''


def _replace_once(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    found = text.count(old)
    if found != 1:
        raise SystemExit(f"{path}: expected the text once, found it {found} times:\n{old}")
    path.write_text(text.replace(old, new))


def _drop_memory_op_checks(tcg_op: Path) -> None:
    """Change 1, translation side: the six qemu_ld/st generators lose their check."""
    text = tcg_op.read_text()
    start = text.index("void tcg_gen_qemu_ld_i32(")
    end = text.index("void tcg_gen_atomic_cmpxchg_i32(", start)
    section = text[start:end]
    if section.count("check_exit_request(tcg_ctx);") != 6:
        raise SystemExit(f"{tcg_op}: expected six exit checks in the qemu_ld/st generators")
    section = section.replace("check_exit_request(tcg_ctx);",
                              "/* cosim: checked on the slow path only */")
    tcg_op.write_text(text[:start] + section + text[end:])


def _check_on_slow_path(cputlb: Path) -> None:
    """Change 1, run-time side: the slow-path load and store check once they are done."""
    load_wrapper = (_SLOW_PATH_EXIT + "\n" + _LOAD_SIGNATURE.format(suffix="_unchecked") + ";\n\n"
                    + _LOAD_SIGNATURE.format(suffix="") + '''
{
    uint64_t value = load_helper_unchecked(env, addr, oi, retaddr, op, code_read, full_load);
    if (!code_read) {
        cosim_exit_after_slow_access(env, retaddr);
    }
    return value;
}

''' + _LOAD_SIGNATURE.format(suffix="_unchecked") + "\n{")
    _replace_once(cputlb, _LOAD_SIGNATURE.format(suffix="") + "\n{", load_wrapper)
    store_wrapper = (_STORE_SIGNATURE.format(suffix="_unchecked") + ";\n\n"
                     + _STORE_SIGNATURE.format(suffix="") + '''
{
    store_helper_unchecked(env, addr, val, oi, retaddr, op);
    cosim_exit_after_slow_access(env, retaddr);
}

''' + _STORE_SIGNATURE.format(suffix="_unchecked") + "\n{")
    _replace_once(cputlb, _STORE_SIGNATURE.format(suffix="") + "\n{", store_wrapper)


_TB_START = ("static inline void gen_tb_start(TCGContext *tcg_ctx, "
             "TranslationBlock *tb)\n{\n")
_TB_START_FIRST_LINE = "    TCGv_ptr puc = tcg_const_ptr(tcg_ctx, tcg_ctx->uc);"
_TB_START_CHECK = """\
    /* cosim: call the helper only when an exit was requested. Nothing is live yet
       at a block's start, so a branch here is safe (MIPS delay slots: the old way). */
    TCGLabel *cosim_no_exit = NULL;
    if (tcg_ctx->delay_slot_flag == NULL) {
        TCGv_i32 request = tcg_temp_new_i32(tcg_ctx);
        cosim_no_exit = gen_new_label(tcg_ctx);
        tcg_gen_ld_i32(tcg_ctx, request, tcg_ctx->cpu_env,
                       offsetof(ArchCPU, neg.icount_decr.u32) - offsetof(ArchCPU, env));
        tcg_gen_brcondi_i32(tcg_ctx, TCG_COND_GE, request, 0, cosim_no_exit);
        tcg_temp_free_i32(tcg_ctx, request);
    }
"""
_TB_START_END = """    gen_helper_check_exit_request(tcg_ctx, puc, tmp);
    tcg_temp_free_i32(tcg_ctx, tmp);
    tcg_temp_free_ptr(tcg_ctx, puc);
"""
_TB_START_LABEL = """    if (cosim_no_exit != NULL) {
        gen_set_label(tcg_ctx, cosim_no_exit);
    }
"""
_NEXT_FUNCTION = "}\n\nstatic inline void gen_tb_end"


def _inline_block_start_check(gen_icount: Path) -> None:
    """Change 2."""
    _replace_once(gen_icount, _TB_START + _TB_START_FIRST_LINE,
                  _TB_START + _TB_START_CHECK + _TB_START_FIRST_LINE)
    _replace_once(gen_icount, _TB_START_END + _NEXT_FUNCTION,
                  _TB_START_END + _TB_START_LABEL + _NEXT_FUNCTION)


_PATCH_LEVEL_FUNCTION = """\
/* cosim: which of cosim's changes this build carries (scripts/unicorn_patch.py). */
UNICORN_EXPORT
int uc_cosim_patch_level(void)
{{
    return {level};
}}

"""
_UC_VERSION = "UNICORN_EXPORT\nunsigned int uc_version("


def _export_patch_level(uc_c: Path) -> None:
    """Change 3."""
    _replace_once(uc_c, _UC_VERSION,
                  _PATCH_LEVEL_FUNCTION.format(level=PATCH_LEVEL) + _UC_VERSION)


_CLOCK_STRUCT = """\
/* cosim: an inline cycle clock (scripts/unicorn_patch.py). Offsets are in bytes, into
   the clock's state and into one profile record; see cosim's _cycleclock.c. */
struct uc_cosim_clock {
    void *state;
    /* A block's cost, asked once it is translated (out: cycles, instructions,
       taken-branch penalty; nonzero: unknown). */
    int (*block_cost)(void *state, uint64_t address, uint32_t size, uint32_t *out);
    /* The slow call, told the cycles the block charged before it. */
    void (*slow)(void *uc, uint64_t address, uint32_t size, void *state,
                 uint32_t charged_cycles);
    /* Profiling: a translated block's own record (never NULL). */
    void *(*new_record)(void *state, uint64_t address, uint32_t size);
    /* stop_requested follows attention, block_size block_address. */
    uint32_t cycles, instructions, deadline, attention, stop_requested, block_address;
    uint32_t profiling; /* nonzero: also count executions and taken-branch penalties */
    uint32_t profile_executions, profile_taken;
};

"""

_CLOCK_API = """\
/* cosim: attach (clock not NULL) or detach the inline cycle clock; translated code is
   dropped, so every block is translated again with or without it. */
UNICORN_EXPORT
uc_err uc_cosim_set_clock(uc_engine *uc, const struct uc_cosim_clock *clock)
{
    UC_INIT(uc);
    free(uc->cosim_clock);
    uc->cosim_clock = NULL;
    if (clock != NULL) {
        /* Translated code reaches the state from the env register (a 32-bit
           displacement): it must lie in uc_cosim_clock_memory or as near. */
        intptr_t reach = (char *)clock->state - (char *)uc->cpu->env_ptr;
        if (reach != (int32_t)reach || reach + 4096 != (int32_t)(reach + 4096)) {
            restore_jit_state(uc);
            return UC_ERR_ARG;
        }
        struct uc_cosim_clock *copy = malloc(sizeof(*copy));
        if (copy == NULL) {
            restore_jit_state(uc);
            return UC_ERR_NOMEM;
        }
        *copy = *clock;
        uc->cosim_register_helper(uc, (void *)copy->slow);
        uc->cosim_clock = copy;
    }
    uc->tb_flush(uc);
    restore_jit_state(uc);
    return UC_ERR_OK;
}

"""

_CLOCK_MEMORY = """\
/* cosim: memory inside the CPU for the inline clock's state, on a 64-byte line, so that
   translated code reaches it from the env register with no pointer to load. It lives as
   long as the engine and is never reset. */
UNICORN_EXPORT
uc_err uc_cosim_clock_memory(uc_engine *uc, void **memory, uint32_t *size_bytes)
{
    UC_INIT(uc);
    uintptr_t start = (uintptr_t)uc->cpu->cosim_clock_memory;
    uintptr_t line = (start + 63) & ~(uintptr_t)63;
    *memory = (void *)line;
    *size_bytes = (uint32_t)(sizeof(uc->cpu->cosim_clock_memory) - (line - start));
    restore_jit_state(uc);
    return UC_ERR_OK;
}

"""

_CPU_STATE_END = "    volatile sig_atomic_t tcg_exit_req;\n};\n"

_REGISTER_HELPER = """\
/* cosim: make the inline clock's slow call known to TCG, as the inline hooks are. */
void uc_cosim_register_helper(uc_engine *uc, void *func)
{
    TCGHelperInfo *info = g_malloc(sizeof(TCGHelperInfo));
    info->func = func;
    info->name = g_strdup("cosim_clock_slow");
    info->flags = 0;
    info->sizemask = dh_sizemask(void, 0) | dh_sizemask(ptr, 1) | dh_sizemask(i64, 2)
                     | dh_sizemask(i32, 3) | dh_sizemask(ptr, 4) | dh_sizemask(i32, 5);
    g_hash_table_insert(uc->tcg_ctx->helper_table, func, info);
    g_hash_table_insert(uc->tcg_ctx->custom_helper_infos, func, info);
}

"""

# The generator, a C fragment of its own (read, not imported).
_GEN_CLOCK = (Path(__file__).resolve().parent / "unicorn_inline_clock.c").read_text()


def _inline_clock(source: Path) -> None:
    """Change 4."""
    _replace_once(source / "include/uc_priv.h", "struct uc_struct {\n",
                  _CLOCK_STRUCT + "struct uc_struct {\n")
    _replace_once(source / "include/uc_priv.h", "    bool skip_sync_pc_on_exit;\n};\n",
                  "    bool skip_sync_pc_on_exit;\n"
                  "    struct uc_cosim_clock *cosim_clock; /* cosim: NULL unless attached */\n"
                  "    void *cosim_patch; /* cosim: the block being generated with the clock */\n"
                  "    void (*cosim_register_helper)(struct uc_struct *uc, void *func);\n};\n")
    _replace_once(source / "uc.c", "UNICORN_EXPORT\nuc_err uc_close(",
                  _CLOCK_API + _CLOCK_MEMORY + "UNICORN_EXPORT\nuc_err uc_close(")
    _replace_once(source / "qemu/include/hw/core/cpu.h", _CPU_STATE_END,
                  "    volatile sig_atomic_t tcg_exit_req;\n"
                  "    /* cosim: the inline cycle clock's state (uc_cosim_clock_memory) */\n"
                  "    uint8_t cosim_clock_memory[320];\n};\n")
    _replace_once(source / "uc.c", "uc_err uc_close(uc_engine *uc)\n{\n    int i;\n"
                  "    MemoryRegion *mr;\n",
                  "uc_err uc_close(uc_engine *uc)\n{\n    int i;\n    MemoryRegion *mr;\n\n"
                  "    free(uc->cosim_clock);\n    uc->cosim_clock = NULL;\n")
    _replace_once(source / "qemu/tcg/tcg.c", "static void uc_free_inline_hook_info(void *p)\n",
                  _REGISTER_HELPER + "static void uc_free_inline_hook_info(void *p)\n")
    _replace_once(source / "qemu/include/tcg/tcg.h",
                  "void uc_del_inline_hook(uc_engine *uc, struct hook *hk);\n",
                  "void uc_del_inline_hook(uc_engine *uc, struct hook *hk);\n"
                  "void uc_cosim_register_helper(uc_engine *uc, void *func);\n")
    _replace_once(source / "qemu/accel/tcg/translate-all.c",
                  "    uc->add_inline_hook = uc_add_inline_hook;\n",
                  "    uc->add_inline_hook = uc_add_inline_hook;\n"
                  "    uc->cosim_register_helper = uc_cosim_register_helper;\n")
    translator = source / "qemu/accel/tcg/translator.c"
    _replace_once(translator, "void translator_loop(", _GEN_CLOCK + "void translator_loop(")
    _replace_once(translator, "    bool block_hook = false;\n",
                  "    bool block_hook = false;\n"
                  "    struct cosim_clock_patch cosim_patch = {0};\n"
                  "    uc->cosim_patch = NULL; /* a translation that faulted left it */\n")
    block_hook_call = ("        gen_uc_tracecode(tcg_ctx, 0xf8f8f8f8, UC_HOOK_BLOCK_IDX, uc, "
                       "db->pc_first);\n    }\n")
    _replace_once(translator, block_hook_call,
                  block_hook_call +
                  "    if (uc->cosim_clock != NULL) {\n"
                  "        cosim_gen_clock(tcg_ctx, uc, &cosim_patch);\n"
                  "        uc->cosim_patch = &cosim_patch;\n"
                  "    }\n")
    _replace_once(translator, "    gen_tb_end(tcg_ctx, db->tb, db->num_insns - bp_insn);\n",
                  "    gen_tb_end(tcg_ctx, db->tb, db->num_insns - bp_insn);\n"
                  "    if (cosim_patch.op[0] != NULL) {\n"
                  "        cosim_gen_slow_path(tcg_ctx, uc, ops, db, cpu, &cosim_patch);\n"
                  "    }\n")
    _replace_once(translator, "    hooked_regions_check(uc, db->tb->pc, db->tb->size);\n",
                  "    hooked_regions_check(uc, db->tb->pc, db->tb->size);\n"
                  "    uc->cosim_patch = NULL;\n"
                  "    if (cosim_patch.op[0] != NULL) {\n"
                  "        cosim_patch_clock(uc, db->tb->pc, db->tb->size, &cosim_patch);\n"
                  "    }\n")
    _taken_exits(source / "qemu/target/arm/translate.c")


_GOTO_TB = """static void gen_goto_tb(DisasContext *s, int n, target_ulong dest)
{
    TCGContext *tcg_ctx = s->uc->tcg_ctx;
"""
_TB_STOP_EXITS = """    gen_set_condexec(dc);
    if (dc->base.is_jmp == DISAS_BX_EXCRET) {
"""


def _taken_exits(translate: Path) -> None:
    """Change 4, the Arm translator's part: a block's final conditional branch charges
    its taken penalty on the taken path; direct branches in gen_goto_tb (exit 0 while a
    condition is pending), indirect ones (BX, POP/LDR to PC, exception return) at the
    block's end against the new PC."""
    _replace_once(translate, "static inline bool use_goto_tb(DisasContext *s, target_ulong dest)",
                  "/* cosim: scripts/unicorn_inline_clock.c */\n"
                  "void cosim_gen_taken_exit(struct uc_struct *uc, TCGv_i32 next_pc, "
                  "uint32_t fallthrough);\n\n"
                  "static inline bool use_goto_tb(DisasContext *s, target_ulong dest)")
    _replace_once(translate, _GOTO_TB,
                  _GOTO_TB + "    if (n == 0 && s->condjmp && dest != s->base.pc_next) {\n"
                  "        cosim_gen_taken_exit(s->uc, NULL, 0);\n    }\n")
    _replace_once(translate, _TB_STOP_EXITS,
                  "    if (dc->condjmp && (dc->base.is_jmp == DISAS_JUMP\n"
                  "                        || dc->base.is_jmp == DISAS_BX_EXCRET)) {\n"
                  "        cosim_gen_taken_exit(uc, tcg_ctx->cpu_R[15], dc->base.pc_next);\n"
                  "    }\n" + _TB_STOP_EXITS)


def _arm_only(cmake_lists: Path) -> None:
    text = cmake_lists.read_text()
    marker = 'set(UNICORN_ARCH "'
    start = text.index(marker) + len(marker)
    end = text.index('"', start)
    cmake_lists.write_text(text[:start] + "arm" + text[end:])


def apply(source: Path) -> None:
    """Apply every change to the Unicorn C sources under ``source`` (the ``src`` folder of
    an unpacked source release)."""
    _drop_memory_op_checks(source / "qemu/tcg/tcg-op.c")
    _check_on_slow_path(source / "qemu/accel/tcg/cputlb.c")
    _inline_block_start_check(source / "qemu/include/exec/gen-icount.h")
    _export_patch_level(source / "uc.c")
    _inline_clock(source)
    _arm_only(source / "CMakeLists.txt")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    apply(Path(sys.argv[1]))
