/* cosim: the inline cycle clock's code generator, inserted into Unicorn's
   qemu/accel/tcg/translator.c before translator_loop by scripts/unicorn_patch.py.

   At each block's start, translated code charges the block itself: its cost and
   instruction count are constants in the code, asked of cosim once the block's size is
   known. The new cycle count is stored before the branches to the slow call (so nothing
   is live across them), and the slow call takes back the constant cost it charged. A
   block ending in a conditional branch charges the branch's taken penalty on its taken
   exit (the Arm translator calls cosim_gen_taken_exit there), so no block pays at its
   start for asking whether the branch before it was taken. While cosim profiles, each
   translation also counts its executions, and its taken penalties, in a record of its
   own. cosim drops the translation of a block whose cost changes. The clock's state
   lives inside the CPU (uc_cosim_clock_memory): the code addresses it from env. */

/* Taken exits one block can have (the Arm translator emits at most one). */
#define COSIM_TAKEN_EXITS 2

/* The ops whose constants only the finished translation knows. op[0] cycles, op[1] 1 to
   force the slow call (no cost known), op[2] instructions, op[3] address | size << 32,
   op[4] size and op[5] cycles again for the slow call, op[6] the block's profile record
   (profiling only); per taken exit, the penalty and (profiling) the record again. */
struct cosim_clock_patch {
    bool profiling;
    TCGOp *op[7];
    /* The slow call sits after the block's code, out of the way: it branches back. */
    TCGLabel *slow, *done;
    int taken_exits;
    TCGOp *taken_penalty[COSIM_TAKEN_EXITS];
    TCGOp *taken_record[COSIM_TAKEN_EXITS];
};

/* The clock's state lives inside the CPU (uc_cosim_clock_memory), so translated code
   reaches its fields from the env register, with no pointer to load: the displacement
   of a field at offset. */
static intptr_t cosim_field(struct uc_struct *uc, uint32_t offset)
{
    return (char *)uc->cosim_clock->state + offset - (char *)uc->cpu->env_ptr;
}

/* Add a 64-bit constant, patched in later (*op), to the clock's field at offset. */
static void cosim_gen_add_patched(TCGContext *s, struct uc_struct *uc, uint32_t offset,
                                  TCGOp **op)
{
    TCGv_i64 value = tcg_temp_new_i64(s);
    TCGv_i64 k = tcg_const_i64(s, 0);
    *op = tcg_last_op(s);
    tcg_gen_ld_i64(s, value, s->cpu_env, cosim_field(uc, offset));
    tcg_gen_add_i64(s, value, value, k);
    tcg_gen_st_i64(s, value, s->cpu_env, cosim_field(uc, offset));
    tcg_temp_free_i64(s, k);
    tcg_temp_free_i64(s, value);
}

/* Store a 64-bit constant, patched in later (*op), in the clock's field at offset. */
static void cosim_gen_store_patched(TCGContext *s, struct uc_struct *uc, uint32_t offset,
                                    TCGOp **op)
{
    TCGv_i64 k = tcg_const_i64(s, 0);
    *op = tcg_last_op(s);
    tcg_gen_st_i64(s, k, s->cpu_env, cosim_field(uc, offset));
    tcg_temp_free_i64(s, k);
}

/* Add value to the 64-bit field at offset of a profile record, patched in later (*op). */
static void cosim_gen_count(TCGContext *s, uint32_t offset, TCGv_i64 value, TCGOp **op)
{
    TCGv_i64 count = tcg_temp_new_i64(s);
    TCGv_ptr record = tcg_const_ptr(s, NULL);
    *op = tcg_last_op(s);
    tcg_gen_ld_i64(s, count, record, offset);
    tcg_gen_add_i64(s, count, count, value);
    tcg_gen_st_i64(s, count, record, offset);
    tcg_temp_free_ptr(s, record);
    tcg_temp_free_i64(s, count);
}

/* The call to cosim's slow path (uc, pc, size, state, cycles charged before it); the
   size and the cycles are patched in later. */
static void cosim_gen_slow_call(TCGContext *s, struct uc_struct *uc, uint64_t pc,
                                TCGOp **size_op, TCGOp **charged_op)
{
    struct uc_cosim_clock *c = uc->cosim_clock;
    TCGTemp *args[5];
    TCGv_ptr tuc = tcg_const_ptr(s, uc);
    TCGv_i64 tpc = tcg_const_i64(s, pc);
    TCGv_i32 tsize = tcg_const_i32(s, 0);
    TCGv_ptr tstate;
    TCGv_i32 tcharged;
    *size_op = tcg_last_op(s);
    tstate = tcg_const_ptr(s, c->state);
    tcharged = tcg_const_i32(s, 0);
    *charged_op = tcg_last_op(s);
    args[0] = tcgv_ptr_temp(s, tuc);
    args[1] = tcgv_i64_temp(s, tpc);
    args[2] = tcgv_i32_temp(s, tsize);
    args[3] = tcgv_ptr_temp(s, tstate);
    args[4] = tcgv_i32_temp(s, tcharged);
    tcg_gen_callN(s, (void *)c->slow, NULL, 5, args);
    tcg_temp_free_i32(s, tcharged);
    tcg_temp_free_ptr(s, tstate);
    tcg_temp_free_i32(s, tsize);
    tcg_temp_free_i64(s, tpc);
    tcg_temp_free_ptr(s, tuc);
}

static void cosim_gen_clock(TCGContext *s, struct uc_struct *uc,
                            struct cosim_clock_patch *patch)
{
    struct uc_cosim_clock *c = uc->cosim_clock;
    TCGOp **op = patch->op;
    TCGLabel *slow = patch->slow = gen_new_label(s);
    TCGv_i64 cycles = tcg_temp_new_i64(s);
    TCGv_i64 w = tcg_temp_new_i64(s);
    TCGv_i64 k64;

    patch->profiling = c->profiling != 0;
    tcg_gen_ld_i64(s, cycles, s->cpu_env, cosim_field(uc, c->cycles));
    k64 = tcg_const_i64(s, 0);
    op[0] = tcg_last_op(s);
    tcg_gen_add_i64(s, cycles, cycles, k64);
    tcg_temp_free_i64(s, k64);
    tcg_gen_st_i64(s, cycles, s->cpu_env, cosim_field(uc, c->cycles));
    /* Two branches to the slow call, cheaper than joining their conditions: a deadline
       inside the block, then attention or a stop request (side by side: one load tests
       both) or no cost known. */
    tcg_gen_ld_i64(s, w, s->cpu_env, cosim_field(uc, c->deadline));
    tcg_gen_brcond_i64(s, TCG_COND_GTU, cycles, w, slow);
    tcg_gen_ld_i64(s, w, s->cpu_env, cosim_field(uc, c->attention));
    k64 = tcg_const_i64(s, 0);
    op[1] = tcg_last_op(s);
    tcg_gen_or_i64(s, w, w, k64);
    tcg_temp_free_i64(s, k64);
    tcg_gen_brcondi_i64(s, TCG_COND_NE, w, 0, slow);

    /* Commit. */
    cosim_gen_add_patched(s, uc, c->instructions, &op[2]);
    cosim_gen_store_patched(s, uc, c->block_address, &op[3]);
    if (patch->profiling) {
        k64 = tcg_const_i64(s, 1);
        cosim_gen_count(s, c->profile_executions, k64, &op[6]);
        tcg_temp_free_i64(s, k64);
    }
    patch->done = gen_new_label(s);
    gen_set_label(s, patch->done);

    tcg_temp_free_i64(s, w);
    tcg_temp_free_i64(s, cycles);
}

/* After the block's last exit: the slow call, which returns to the block's start (where
   Unicorn's exit check follows it: the hook may stop the CPU). The PC it syncs is the
   block's first. */
static void cosim_gen_slow_path(TCGContext *s, struct uc_struct *uc,
                                const TranslatorOps *ops, DisasContextBase *db,
                                CPUState *cpu, struct cosim_clock_patch *patch)
{
    uint64_t pc_next = db->pc_next;
    gen_set_label(s, patch->slow);
    db->pc_next = db->pc_first;
    ops->pc_sync(db, cpu);
    db->pc_next = pc_next;
    cosim_gen_slow_call(s, uc, db->pc_first, &patch->op[4], &patch->op[5]);
    tcg_gen_br(s, patch->done);
}

/* Called by the Arm translator on the path where a block's final conditional branch is
   taken: charge its taken penalty (patched in later) there. next_pc NULL: a direct
   branch, known not to fall through; else the new PC, and a branch that lands on the
   fall-through address (fallthrough) counts as not taken, as cosim's block hook has it.
   Does nothing unless the inline clock is generating this block. */
void cosim_gen_taken_exit(struct uc_struct *uc, TCGv_i32 next_pc, uint32_t fallthrough)
{
    struct cosim_clock_patch *patch = uc->cosim_patch;
    struct uc_cosim_clock *c = uc->cosim_clock;
    TCGContext *s = uc->tcg_ctx;
    TCGv_i64 penalty, cycles;
    int k;

    if (patch == NULL || patch->op[0] == NULL || patch->taken_exits == COSIM_TAKEN_EXITS) {
        return;
    }
    k = patch->taken_exits++;
    penalty = tcg_const_i64(s, 0);
    patch->taken_penalty[k] = tcg_last_op(s);
    if (next_pc != NULL) {
        TCGv_i64 next = tcg_temp_new_i64(s);
        TCGv_i64 here = tcg_const_i64(s, fallthrough);
        TCGv_i64 zero = tcg_const_i64(s, 0);
        tcg_gen_extu_i32_i64(s, next, next_pc);
        tcg_gen_movcond_i64(s, TCG_COND_EQ, penalty, next, here, zero, penalty);
        tcg_temp_free_i64(s, zero);
        tcg_temp_free_i64(s, here);
        tcg_temp_free_i64(s, next);
    }
    cycles = tcg_temp_new_i64(s);
    tcg_gen_ld_i64(s, cycles, s->cpu_env, cosim_field(uc, c->cycles));
    tcg_gen_add_i64(s, cycles, cycles, penalty);
    tcg_gen_st_i64(s, cycles, s->cpu_env, cosim_field(uc, c->cycles));
    tcg_temp_free_i64(s, cycles);
    if (patch->profiling) {
        cosim_gen_count(s, c->profile_taken, penalty, &patch->taken_record[k]);
    }
    tcg_temp_free_i64(s, penalty);
}

/* Once the block is translated: its size and cost, and its profile record. A block
   cosim cannot cost always takes the slow call, which stops the CPU and says why. */
static void cosim_patch_clock(struct uc_struct *uc, uint64_t pc, uint32_t size,
                              struct cosim_clock_patch *patch)
{
    uint64_t start = (uint32_t)pc;
    TCGOp **op = patch->op;
    uint32_t cost[3] = {0, 0, 0}; /* cycles, instructions, taken-branch penalty */
    struct uc_cosim_clock *c = uc->cosim_clock;
    int unknown = c->block_cost(c->state, start, size, cost) != 0;
    void *record = NULL;
    int k;
    if (unknown) {
        cost[0] = cost[1] = cost[2] = 0;
    }
    op[0]->args[1] = (TCGArg)cost[0];
    op[1]->args[1] = (TCGArg)unknown;
    op[2]->args[1] = (TCGArg)cost[1];
    op[3]->args[1] = (TCGArg)(start | (uint64_t)size << 32);
    op[4]->args[1] = (TCGArg)(int32_t)size;
    op[5]->args[1] = (TCGArg)(int32_t)cost[0];
    if (patch->profiling) {
        record = c->new_record(c->state, start, size);
        op[6]->args[1] = (TCGArg)(uintptr_t)record;
    }
    for (k = 0; k < patch->taken_exits; k++) {
        patch->taken_penalty[k]->args[1] = (TCGArg)cost[2];
        if (patch->profiling) {
            patch->taken_record[k]->args[1] = (TCGArg)(uintptr_t)record;
        }
    }
}
