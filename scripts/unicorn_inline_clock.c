/* cosim: the inline cycle clock's code generators, inserted into Unicorn's
   qemu/accel/tcg/translator.c before translator_loop by scripts/unicorn_patch.py.

   Two generators. While cosim profiles, a block reads its cost from its entry in cosim's
   table through a cell the block owns, and counts itself in the profile arrays beside
   the table (the counting clock). Otherwise its cost, instruction count and taken-branch
   penalty are constants in the translated code, asked of cosim once the block's size is
   known (the baked clock): no loads from the table, and nothing live across the one
   branch to the slow call. cosim drops the translation of a block whose cost changes. */

/* The ops whose constants only the finished translation knows: its size, and in the
   baked clock its cost. */
struct cosim_clock_patch {
    bool baked;
    TCGOp *op[7];
};

/* The call to cosim's slow path: (uc, pc, size, pointer) and, when charged_op is not
   NULL, the cycles charged before it; the size and the cycles are patched in later. */
static void cosim_gen_slow_call(TCGContext *s, struct uc_struct *uc, uint64_t pc, void *func,
                                void *pointer, TCGOp **size_op, TCGOp **charged_op)
{
    TCGTemp *args[5];
    TCGv_ptr tuc = tcg_const_ptr(s, uc);
    TCGv_i64 tpc = tcg_const_i64(s, pc);
    TCGv_i32 tsize = tcg_const_i32(s, 0);
    TCGv_ptr tpointer;
    TCGv_i32 tcharged = NULL;
    *size_op = tcg_last_op(s);
    tpointer = tcg_const_ptr(s, pointer);
    args[0] = tcgv_ptr_temp(s, tuc);
    args[1] = tcgv_i64_temp(s, tpc);
    args[2] = tcgv_i32_temp(s, tsize);
    args[3] = tcgv_ptr_temp(s, tpointer);
    if (charged_op != NULL) {
        tcharged = tcg_const_i32(s, 0);
        *charged_op = tcg_last_op(s);
        args[4] = tcgv_i32_temp(s, tcharged);
    }
    tcg_gen_callN(s, func, NULL, charged_op != NULL ? 5 : 4, args);
    if (tcharged != NULL) {
        tcg_temp_free_i32(s, tcharged);
    }
    tcg_temp_free_ptr(s, tpointer);
    tcg_temp_free_i32(s, tsize);
    tcg_temp_free_i64(s, tpc);
    tcg_temp_free_ptr(s, tuc);
}

/* The counting clock (while profiling) at a block's start: cosim's block hook fast path, with
   one branch to the slow call (a cell not yet pointing at its block's entry, attention,
   a stop request, a deadline inside the block), which finds the state untouched. cosim resets
   every cell whenever entries move, so a cell's entry always belongs to its block. The
   block's size is known only once it is translated: the ops that carry it are patched
   then (ops[0]: address | size << 32, ops[1]: address + size, ops[2]: size). */
static void cosim_gen_clock_counting(TCGContext *s, struct uc_struct *uc, uint64_t pc,
                                     const TranslatorOps *ops, DisasContextBase *db,
                                     CPUState *cpu, TCGOp **patch)
{
    struct uc_cosim_clock *c = uc->cosim_clock;
    void *cell = c->new_cell(c->state);
    TCGLabel *slow = gen_new_label(s);
    TCGLabel *done = gen_new_label(s);
    TCGv_ptr cellp = tcg_const_ptr(s, cell);
    TCGv_ptr entry = tcg_temp_local_new_ptr(s);
    TCGv_i64 cycles = tcg_temp_local_new_i64(s);
    TCGv_i64 penalty = c->profiling ? tcg_temp_local_new_i64(s) : NULL;
    TCGv_ptr state;
    TCGv_i32 bad = tcg_temp_new_i32(s);
    TCGv_i32 t = tcg_temp_new_i32(s);
    TCGv_i32 u = tcg_temp_new_i32(s);
    TCGv_i32 k;
    TCGv_i64 w = tcg_temp_new_i64(s);
    TCGv_i64 v = tcg_temp_new_i64(s);

    tcg_gen_ld_ptr(s, entry, cellp, 0);
    state = tcg_const_ptr(s, c->state);
    tcg_gen_ld_i32(s, bad, state, c->attention);
    tcg_gen_ld_i32(s, t, state, c->stop_requested);
    tcg_gen_or_i32(s, bad, bad, t);
    tcg_gen_ld16u_i32(s, t, entry, c->entry_flags);
    tcg_gen_andi_i32(s, t, t, c->no_entry_flag);
    tcg_gen_or_i32(s, bad, bad, t);
    /* A taken branch at the end of the block before: its penalty, unless we fell
       through to here. */
    tcg_gen_ld_i32(s, t, state, c->fallthrough);
    tcg_gen_ld_i32(s, u, state, c->pending_penalty);
    k = tcg_const_i32(s, 0);
    {
        TCGv_i32 here = tcg_const_i32(s, (int32_t)pc);
        tcg_gen_movcond_i32(s, TCG_COND_EQ, u, t, here, k, u);
        tcg_temp_free_i32(s, here);
    }
    tcg_temp_free_i32(s, k);
    tcg_gen_ld_i64(s, cycles, state, c->cycles);
    tcg_gen_extu_i32_i64(s, w, u);
    tcg_gen_add_i64(s, cycles, cycles, w);
    if (penalty != NULL) {
        tcg_gen_mov_i64(s, penalty, w);
    }
    tcg_gen_ld32u_i64(s, w, entry, c->entry_cycles);
    tcg_gen_add_i64(s, cycles, cycles, w);
    tcg_gen_ld_i64(s, v, state, c->deadline);
    tcg_gen_setcond_i64(s, TCG_COND_GTU, w, cycles, v);
    tcg_gen_extrl_i64_i32(s, t, w);
    tcg_gen_or_i32(s, bad, bad, t);
    tcg_gen_brcondi_i32(s, TCG_COND_NE, bad, 0, slow);
    tcg_temp_free_ptr(s, state);

    /* Commit: a new TCG basic block, where only the local temps survive. */
    state = tcg_const_ptr(s, c->state);
    tcg_gen_st_i64(s, cycles, state, c->cycles);
    tcg_gen_ld_i64(s, v, state, c->instructions);
    tcg_gen_ld16u_i64(s, w, entry, c->entry_instructions);
    tcg_gen_add_i64(s, v, v, w);
    tcg_gen_st_i64(s, v, state, c->instructions);
    {
        TCGv_i64 where = tcg_const_i64(s, 0); /* block_address and block_size */
        patch[0] = tcg_last_op(s);
        tcg_gen_st_i64(s, where, state, c->block_address);
        tcg_temp_free_i64(s, where);
    }
    k = tcg_const_i32(s, 0);
    patch[1] = tcg_last_op(s);
    tcg_gen_st_i32(s, k, state, c->fallthrough);
    tcg_temp_free_i32(s, k);
    tcg_gen_ld16u_i32(s, u, entry, c->entry_taken_penalty);
    tcg_gen_st_i32(s, u, state, c->pending_penalty);
    if (penalty != NULL) {
        /* Profiling: the penalty to the block before, an execution to this one, whose
           record (at a fixed distance from its entry) owns the next penalty. */
        TCGv_ptr record = tcg_temp_new_ptr(s);
        tcg_gen_ld_ptr(s, record, state, c->pending_profile);
        tcg_gen_ld_i64(s, v, record, c->profile_taken);
        tcg_gen_add_i64(s, v, v, penalty);
        tcg_gen_st_i64(s, v, record, c->profile_taken);
        tcg_gen_ld_ptr(s, record, state, c->profile_delta);
        tcg_gen_add_ptr(s, record, entry, record);
        tcg_gen_ld_i64(s, v, record, c->profile_executions);
        tcg_gen_addi_i64(s, v, v, 1);
        tcg_gen_st_i64(s, v, record, c->profile_executions);
        tcg_gen_st_ptr(s, record, state, c->pending_profile);
        tcg_temp_free_ptr(s, record);
    }
    tcg_temp_free_ptr(s, state);
    tcg_gen_br(s, done);

    gen_set_label(s, slow);
    ops->pc_sync(db, cpu); /* the hook may stop the CPU here */
    cosim_gen_slow_call(s, uc, pc, (void *)c->slow, cell, &patch[2], NULL);
    gen_set_label(s, done);

    tcg_temp_free_i64(s, v);
    tcg_temp_free_i64(s, w);
    tcg_temp_free_i32(s, u);
    tcg_temp_free_i32(s, t);
    tcg_temp_free_i32(s, bad);
    if (penalty != NULL) {
        tcg_temp_free_i64(s, penalty);
    }
    tcg_temp_free_i64(s, cycles);
    tcg_temp_free_ptr(s, entry);
    tcg_temp_free_ptr(s, cellp);
}


/* The baked clock at a block's start. The new cycle count is stored before the branch
   (so nothing is live across it), and the slow call takes back what was charged: the
   constant cost and the pending penalty, which it recomputes from the untouched rest of
   the state. Constants patched in later (cosim_patch_clock): op[0] cycles, op[1] 1 to
   force the slow call (no cost known), op[2] instructions, op[3] address | size << 32,
   op[4] (address + size) | taken penalty << 32, op[5] size and op[6] cycles again, for
   the slow call. */
static void cosim_gen_clock_baked(TCGContext *s, struct uc_struct *uc, uint64_t pc,
                                  const TranslatorOps *ops, DisasContextBase *db,
                                  CPUState *cpu, TCGOp **patch)
{
    struct uc_cosim_clock *c = uc->cosim_clock;
    TCGLabel *slow = gen_new_label(s);
    TCGLabel *done = gen_new_label(s);
    TCGv_ptr state = tcg_const_ptr(s, c->state);
    TCGv_i32 t = tcg_temp_new_i32(s);
    TCGv_i32 u = tcg_temp_new_i32(s);
    TCGv_i64 cycles = tcg_temp_new_i64(s);
    TCGv_i64 flags = tcg_temp_new_i64(s);
    TCGv_i64 w = tcg_temp_new_i64(s);
    TCGv_i64 k64;
    TCGv_i32 k, here;

    /* A taken branch at the end of the block before: its penalty, unless we fell
       through to here. */
    tcg_gen_ld_i32(s, t, state, c->fallthrough);
    tcg_gen_ld_i32(s, u, state, c->pending_penalty);
    k = tcg_const_i32(s, 0);
    here = tcg_const_i32(s, (int32_t)pc);
    tcg_gen_movcond_i32(s, TCG_COND_EQ, u, t, here, k, u);
    tcg_temp_free_i32(s, here);
    tcg_temp_free_i32(s, k);
    tcg_gen_ld_i64(s, cycles, state, c->cycles);
    tcg_gen_extu_i32_i64(s, w, u);
    tcg_gen_add_i64(s, cycles, cycles, w);
    k64 = tcg_const_i64(s, 0);
    patch[0] = tcg_last_op(s);
    tcg_gen_add_i64(s, cycles, cycles, k64);
    tcg_temp_free_i64(s, k64);
    tcg_gen_st_i64(s, cycles, state, c->cycles);
    /* attention and stop_requested side by side: one load tests both. */
    tcg_gen_ld_i64(s, flags, state, c->attention);
    k64 = tcg_const_i64(s, 0);
    patch[1] = tcg_last_op(s);
    tcg_gen_or_i64(s, flags, flags, k64);
    tcg_temp_free_i64(s, k64);
    tcg_gen_ld_i64(s, w, state, c->deadline);
    tcg_gen_setcond_i64(s, TCG_COND_GTU, w, cycles, w);
    tcg_gen_or_i64(s, flags, flags, w);
    tcg_gen_brcondi_i64(s, TCG_COND_NE, flags, 0, slow);
    tcg_temp_free_ptr(s, state);

    /* Commit: a new TCG basic block; only constants from here on. */
    state = tcg_const_ptr(s, c->state);
    tcg_gen_ld_i64(s, w, state, c->instructions);
    k64 = tcg_const_i64(s, 0);
    patch[2] = tcg_last_op(s);
    tcg_gen_add_i64(s, w, w, k64);
    tcg_temp_free_i64(s, k64);
    tcg_gen_st_i64(s, w, state, c->instructions);
    k64 = tcg_const_i64(s, 0); /* block_address and block_size */
    patch[3] = tcg_last_op(s);
    tcg_gen_st_i64(s, k64, state, c->block_address);
    tcg_temp_free_i64(s, k64);
    k64 = tcg_const_i64(s, 0); /* fallthrough and pending_penalty */
    patch[4] = tcg_last_op(s);
    tcg_gen_st_i64(s, k64, state, c->fallthrough);
    tcg_temp_free_i64(s, k64);
    tcg_temp_free_ptr(s, state);
    tcg_gen_br(s, done);

    gen_set_label(s, slow);
    ops->pc_sync(db, cpu); /* the hook may stop the CPU here */
    cosim_gen_slow_call(s, uc, pc, (void *)c->slow_baked, c->state, &patch[5], &patch[6]);
    gen_set_label(s, done);

    tcg_temp_free_i64(s, w);
    tcg_temp_free_i64(s, flags);
    tcg_temp_free_i64(s, cycles);
    tcg_temp_free_i32(s, u);
    tcg_temp_free_i32(s, t);
}

static void cosim_gen_clock(TCGContext *s, struct uc_struct *uc, uint64_t pc,
                            const TranslatorOps *ops, DisasContextBase *db, CPUState *cpu,
                            struct cosim_clock_patch *patch)
{
    patch->baked = !uc->cosim_clock->profiling;
    if (patch->baked) {
        cosim_gen_clock_baked(s, uc, pc, ops, db, cpu, patch->op);
    } else {
        cosim_gen_clock_counting(s, uc, pc, ops, db, cpu, patch->op);
    }
}

/* Once the block is translated: its size, and in the baked clock its cost. A block
   cosim cannot cost always takes the slow call, which stops the CPU and says why. */
static void cosim_patch_clock(struct uc_struct *uc, uint64_t pc, uint32_t size,
                              struct cosim_clock_patch *patch)
{
    uint64_t start = (uint32_t)pc;
    TCGOp **op = patch->op;
    if (!patch->baked) {
        op[0]->args[1] = (TCGArg)(start | (uint64_t)size << 32);
        op[1]->args[1] = (TCGArg)(int32_t)(start + size);
        op[2]->args[1] = (TCGArg)(int32_t)size;
        return;
    }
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
}
