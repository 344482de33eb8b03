/* cosim: the inline cycle clock's code generator, inserted into Unicorn's
   qemu/accel/tcg/translator.c before translator_loop by scripts/unicorn_patch.py.

   At each block's start, translated code charges the block itself: its cost, instruction
   count and taken-branch penalty are constants in the code, asked of cosim once the
   block's size is known. The new cycle count is stored before the branches to the slow
   call (so nothing is live across them), and the slow call takes back what was charged:
   the constant cost and the pending penalty, which it recomputes from the untouched rest
   of the state. While cosim profiles, each translation also counts its executions in a
   record of its own, and the penalty of a taken branch into the record of the block
   that ended with it (before the branch: the slow call takes that back too). cosim
   drops the translation of a block whose cost changes. */

/* The ops whose constants only the finished translation knows. op[0] cycles, op[1] 1 to
   force the slow call (no cost known), op[2] instructions, op[3] address | size << 32,
   op[4] (address + size) | taken penalty << 32, op[5] size and op[6] cycles again for
   the slow call, op[7] the block's profile record (profiling only). */
struct cosim_clock_patch {
    bool profiling;
    TCGOp *op[8];
};

/* The pending penalty of a taken branch ending the block before, unless we fell through
   to here: into penalty. */
static void cosim_gen_pending_penalty(TCGContext *s, struct uc_cosim_clock *c,
                                      TCGv_ptr state, uint64_t pc, TCGv_i32 penalty)
{
    TCGv_i32 fallthrough = tcg_temp_new_i32(s);
    TCGv_i32 zero = tcg_const_i32(s, 0);
    TCGv_i32 here = tcg_const_i32(s, (int32_t)pc);
    tcg_gen_ld_i32(s, fallthrough, state, c->fallthrough);
    tcg_gen_ld_i32(s, penalty, state, c->pending_penalty);
    tcg_gen_movcond_i32(s, TCG_COND_EQ, penalty, fallthrough, here, zero, penalty);
    tcg_temp_free_i32(s, here);
    tcg_temp_free_i32(s, zero);
    tcg_temp_free_i32(s, fallthrough);
}

/* Add a 64-bit constant, patched in later (*op), to the field at offset of base. */
static void cosim_gen_add_patched(TCGContext *s, TCGv_ptr base, uint32_t offset, TCGOp **op)
{
    TCGv_i64 value = tcg_temp_new_i64(s);
    TCGv_i64 k = tcg_const_i64(s, 0);
    *op = tcg_last_op(s);
    tcg_gen_ld_i64(s, value, base, offset);
    tcg_gen_add_i64(s, value, value, k);
    tcg_gen_st_i64(s, value, base, offset);
    tcg_temp_free_i64(s, k);
    tcg_temp_free_i64(s, value);
}

/* Store a 64-bit constant, patched in later (*op), at offset of base. */
static void cosim_gen_store_patched(TCGContext *s, TCGv_ptr base, uint32_t offset, TCGOp **op)
{
    TCGv_i64 k = tcg_const_i64(s, 0);
    *op = tcg_last_op(s);
    tcg_gen_st_i64(s, k, base, offset);
    tcg_temp_free_i64(s, k);
}

/* Profiling, before the branch: the penalty to the record the state names (the slow
   call takes it back). */
static void cosim_gen_count_penalty(TCGContext *s, struct uc_cosim_clock *c,
                                    TCGv_ptr state, TCGv_i64 penalty)
{
    TCGv_ptr owner = tcg_temp_new_ptr(s);
    TCGv_i64 value = tcg_temp_new_i64(s);
    tcg_gen_ld_ptr(s, owner, state, c->pending_profile);
    tcg_gen_ld_i64(s, value, owner, c->profile_taken);
    tcg_gen_add_i64(s, value, value, penalty);
    tcg_gen_st_i64(s, value, owner, c->profile_taken);
    tcg_temp_free_i64(s, value);
    tcg_temp_free_ptr(s, owner);
}

/* Profiling, once committed: an execution to this block's record, which then owns the
   next penalty. */
static void cosim_gen_count_execution(TCGContext *s, struct uc_cosim_clock *c,
                                      TCGv_ptr state, TCGOp **record_op)
{
    TCGv_i64 value = tcg_temp_new_i64(s);
    TCGv_ptr mine = tcg_const_ptr(s, NULL);
    *record_op = tcg_last_op(s);
    tcg_gen_ld_i64(s, value, mine, c->profile_executions);
    tcg_gen_addi_i64(s, value, value, 1);
    tcg_gen_st_i64(s, value, mine, c->profile_executions);
    tcg_gen_st_ptr(s, mine, state, c->pending_profile);
    tcg_temp_free_ptr(s, mine);
    tcg_temp_free_i64(s, value);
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

static void cosim_gen_clock(TCGContext *s, struct uc_struct *uc, uint64_t pc,
                            const TranslatorOps *ops, DisasContextBase *db, CPUState *cpu,
                            struct cosim_clock_patch *patch)
{
    struct uc_cosim_clock *c = uc->cosim_clock;
    TCGOp **op = patch->op;
    TCGLabel *slow = gen_new_label(s);
    TCGLabel *done = gen_new_label(s);
    TCGv_ptr state = tcg_const_ptr(s, c->state);
    TCGv_i32 penalty = tcg_temp_new_i32(s);
    TCGv_i64 cycles = tcg_temp_new_i64(s);
    TCGv_i64 flags = tcg_temp_new_i64(s);
    TCGv_i64 w = tcg_temp_new_i64(s);
    TCGv_i64 k64;

    patch->profiling = c->profiling != 0;
    cosim_gen_pending_penalty(s, c, state, pc, penalty);
    tcg_gen_ld_i64(s, cycles, state, c->cycles);
    tcg_gen_extu_i32_i64(s, w, penalty);
    tcg_gen_add_i64(s, cycles, cycles, w);
    if (patch->profiling) {
        cosim_gen_count_penalty(s, c, state, w);
    }
    k64 = tcg_const_i64(s, 0);
    op[0] = tcg_last_op(s);
    tcg_gen_add_i64(s, cycles, cycles, k64);
    tcg_temp_free_i64(s, k64);
    tcg_gen_st_i64(s, cycles, state, c->cycles);
    /* Two branches to the slow call, cheaper than joining their conditions: a deadline
       inside the block, then attention or a stop request (side by side: one load tests
       both) or no cost known. Each branch ends a TCG basic block: state again after it. */
    tcg_gen_ld_i64(s, w, state, c->deadline);
    tcg_gen_brcond_i64(s, TCG_COND_GTU, cycles, w, slow);
    tcg_temp_free_ptr(s, state);
    state = tcg_const_ptr(s, c->state);
    tcg_gen_ld_i64(s, flags, state, c->attention);
    k64 = tcg_const_i64(s, 0);
    op[1] = tcg_last_op(s);
    tcg_gen_or_i64(s, flags, flags, k64);
    tcg_temp_free_i64(s, k64);
    tcg_gen_brcondi_i64(s, TCG_COND_NE, flags, 0, slow);
    tcg_temp_free_ptr(s, state);

    /* Commit: a new TCG basic block; only constants and the state from here on. */
    state = tcg_const_ptr(s, c->state);
    cosim_gen_add_patched(s, state, c->instructions, &op[2]);
    cosim_gen_store_patched(s, state, c->block_address, &op[3]);
    if (patch->profiling) {
        cosim_gen_count_execution(s, c, state, &op[7]);
    }
    cosim_gen_store_patched(s, state, c->fallthrough, &op[4]);
    tcg_temp_free_ptr(s, state);
    tcg_gen_br(s, done);

    gen_set_label(s, slow);
    ops->pc_sync(db, cpu); /* the hook may stop the CPU here */
    cosim_gen_slow_call(s, uc, pc, &op[5], &op[6]);
    gen_set_label(s, done);

    tcg_temp_free_i64(s, w);
    tcg_temp_free_i64(s, flags);
    tcg_temp_free_i64(s, cycles);
    tcg_temp_free_i32(s, penalty);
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
    if (unknown) {
        cost[0] = cost[1] = cost[2] = 0;
    }
    op[0]->args[1] = (TCGArg)cost[0];
    op[1]->args[1] = (TCGArg)unknown;
    op[2]->args[1] = (TCGArg)cost[1];
    op[3]->args[1] = (TCGArg)(start | (uint64_t)size << 32);
    op[4]->args[1] = (TCGArg)((uint32_t)(start + size) | (uint64_t)cost[2] << 32);
    op[5]->args[1] = (TCGArg)(int32_t)size;
    op[6]->args[1] = (TCGArg)(int32_t)cost[0];
    if (patch->profiling) {
        op[7]->args[1] = (TCGArg)(uintptr_t)c->new_record(c->state, start, size);
    }
}
