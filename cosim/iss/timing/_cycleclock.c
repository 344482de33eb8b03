/*
 * Native cycle clock: a UC_HOOK_BLOCK callback that charges each translated block its
 * precomputed cycle cost, counts instructions and stops the CPU at a cycle deadline.
 *
 * Python never runs per block. Block costs are computed once per (address, size) by the
 * Python cost model through `miss`, then cached here in an open-addressing table.
 * The state layout is mirrored by cosim.iss.timing.clock.ClockState (ctypes); keep both
 * in the same order.
 *
 * This is a plain shared library loaded with ctypes: it links against nothing and gets
 * uc_emu_stop from the Python binding's own libunicorn as a function pointer.
 *
 * Profiling (cc_profile_enable) adds a second array parallel to the cost table: one
 * block_profile per slot, counting the block's executions and the taken-branch penalty
 * cycles charged for its final conditional branch. The counts move with their entries
 * when the table grows, so the hot path only indexes the slot it already computed.
 * Counting has a hook of its own (cc_block_hook_profiled); the caller installs it in
 * place of cc_block_hook while profiling, so a run without profiling pays nothing.
 * pending_profile names the record owed the next taken-branch penalty.
 *
 * Inline mode (cc_inline_attach, on a Unicorn rebuilt by scripts/unicorn_patch.py): the
 * translated code runs cc_block_hook's fast path itself, with the block's cost as a
 * constant in its code (asked through block_cost when it is translated; the caller drops
 * the translation when cc_store changes a cost, and all of them on cc_flush), and calls
 * inline_slow for everything else. A block ending in a conditional branch charges the
 * taken penalty on its taken path, so pending_penalty stays 0 in inline mode. The state
 * then lives in memory Unicorn keeps inside the CPU (uc_cosim_clock_memory), which the
 * code reaches from its env register. Attached with profiling on, each translation
 * counts its executions and taken penalties in a block_record of its own (new_record;
 * records never move), and cc_profile_fold adds the records into the profile array
 * before anyone reads it.
 */
#include <stdint.h>
#include <stdlib.h>
#include <stddef.h>
#include <string.h>

#define STOP_NONE 0u
#define STOP_DEADLINE 1u
#define STOP_FLAGS 2u
#define STOP_MISS_FAILED 3u
#define STOP_REQUESTED 4u

#define FLAG_COND_BRANCH_END 4u

typedef int (*emu_stop_fn)(void *uc);
/* Fills out[0..3] = cycles, instructions, taken-branch penalty, flags; returns 0 on success. */
typedef int (*miss_fn)(uint32_t address, uint32_t size, uint32_t *out);

/* 16 bytes, so a few hundred hot blocks stay in L1: the table load is on every block. */
typedef struct {
    uint32_t address;
    uint16_t size;
    uint16_t instructions;
    uint32_t cycles;
    uint16_t flags;
    uint16_t taken_penalty;
} block_entry;

/* Per-slot counts while profiling; all in executions or core clock cycles. */
typedef struct {
    uint64_t executions;
    uint64_t taken_penalty_cycles;
} block_profile;

typedef struct {
    /* What the fast path touches comes first, in pairs it can store together. */
    uint64_t cycles;
    uint64_t instructions;
    uint64_t deadline_cycles;
    uint32_t block_address;
    uint32_t block_size;
    uint32_t fallthrough_address;
    uint32_t pending_penalty;
    block_entry *table;
    uint32_t table_mask;
    uint32_t attention; /* nonzero while pass_once or stop_flags is set */
    /* Set by another thread (a debugger's interrupt): stop before the next block. A stop
       at a block boundary is safe anywhere, where Unicorn's emu_stop from another thread
       can land inside an MMIO callback and make the access replay, side effects twice. */
    volatile uint32_t stop_requested;
    uint32_t stop_reason;
    /* Everything above is what every block reads or writes: one 64-byte cache line, as
       the Python side allocates the state line-aligned. */
    uint32_t stop_flags;
    uint32_t pass_once;
    uint32_t stop_block_size;
    emu_stop_fn emu_stop;
    miss_fn miss;
    uint32_t table_used;
    uint32_t reserved1;
    block_profile *profile; /* NULL unless profiling; same capacity as table */
    /* The profile record of the block charged last, owner of pending_penalty (while
       profiling; else or when none, a record nobody reads). */
    block_profile *pending_profile;
    void *records;         /* the profile records' chunks (inline mode, profiling) */
    intptr_t records_lost; /* translations that got no record of their own (no memory) */
} clock_state;

/* A translated block's own counts (inline mode, profiling); it starts with a
   block_profile, so pending_profile may point at either. */
typedef struct {
    block_profile counts;
    uint32_t address;
    uint32_t size;
} block_record;

#define RECORDS_PER_CHUNK 1024u
typedef struct record_chunk {
    struct record_chunk *next;
    uint32_t used;
    block_record records[RECORDS_PER_CHUNK];
} record_chunk;

static block_profile no_profile;

/* The profile slot owning the pending penalty, or -1 for none: nobody's record. */
static void point_pending_at(clock_state *s, int64_t slot)
{
    s->pending_profile = s->profile && slot >= 0 ? &s->profile[slot] : &no_profile;
}

static int64_t pending_slot(const clock_state *s)
{
    if (!s->profile || s->pending_profile < s->profile
        || s->pending_profile > &s->profile[s->table_mask])
        return -1;
    return s->pending_profile - s->profile;
}

#define FLAG_LIMIT 0x8000u /* flags fit 15 bits */

static inline uint32_t slot_of(uint32_t address, uint32_t size, uint32_t mask)
{
    /* Thumb code is halfword aligned; blocks at one address rarely differ in size. */
    return ((address >> 1) ^ (size << 7)) & mask;
}

__attribute__((noinline)) static int table_grow(clock_state *s)
{
    uint32_t old_capacity = s->table ? s->table_mask + 1 : 0;
    uint32_t capacity = old_capacity ? old_capacity * 2 : 256;
    block_entry *table = calloc(capacity, sizeof(block_entry));
    if (!table)
        return -1;
    block_profile *profile = NULL;
    if (s->profile) {
        profile = calloc(capacity, sizeof(block_profile));
        if (!profile) {
            free(table);
            return -1;
        }
    }
    int64_t pending = pending_slot(s), moved_pending = -1;
    for (uint32_t i = 0; i < old_capacity; i++) {
        block_entry *e = &s->table[i];
        if (e->size == 0)
            continue;
        uint32_t j = slot_of(e->address, e->size, capacity - 1);
        while (table[j].size != 0)
            j = (j + 1) & (capacity - 1);
        table[j] = *e;
        if (profile) {
            profile[j] = s->profile[i];
            if ((int64_t)i == pending)
                moved_pending = j;
        }
    }
    free(s->table);
    s->table = table;
    s->table_mask = capacity - 1;
    if (profile) {
        free(s->profile);
        s->profile = profile;
        if (pending >= 0) /* else a translation's record or nobody's: it stays */
            point_pending_at(s, moved_pending);
    }
    return 0;
}

/* The entry holding (address, size), or NULL; never calls the cost model. */
static block_entry *find_entry(clock_state *s, uint32_t address, uint32_t size)
{
    if (!s->table)
        return NULL;
    uint32_t j = slot_of(address, size, s->table_mask);
    while (s->table[j].size != 0) {
        if (s->table[j].address == address && s->table[j].size == size)
            return &s->table[j];
        j = (j + 1) & s->table_mask;
    }
    return NULL;
}

__attribute__((noinline)) static block_entry *lookup_slow(clock_state *s, uint32_t address, uint32_t size)
{
    if (!s->table || (s->table_used + 1) * 2 > s->table_mask + 1) {
        if (table_grow(s) != 0)
            return NULL;
    }
    block_entry *found = find_entry(s, address, size);
    if (found)
        return found;
    uint32_t j = slot_of(address, size, s->table_mask);
    while (s->table[j].size != 0)
        j = (j + 1) & s->table_mask;
    uint32_t out[4];
    if (size == 0 || size > 0xFFFF || s->miss(address, size, out) != 0)
        return NULL;
    if (out[1] > 0xFFFF || out[2] > 0xFFFF || out[3] >= FLAG_LIMIT)
        return NULL;
    block_entry *e = &s->table[j];
    e->address = address;
    e->size = (uint16_t)size;
    e->cycles = out[0];
    e->instructions = (uint16_t)out[1];
    e->flags = (uint16_t)out[3];
    /* Zero unless the block ends in a conditional branch: the inline clock takes it as
       the next block's pending penalty without looking at the flags. */
    e->taken_penalty = (out[3] & FLAG_COND_BRANCH_END) ? (uint16_t)out[2] : 0;
    s->table_used++;
    return e;
}

static inline block_entry *lookup(clock_state *s, uint32_t address, uint32_t size)
{
    if (s->table) {
        block_entry *e = &s->table[slot_of(address, size, s->table_mask)];
        if (e->address == address && e->size == size)
            return e;
    }
    return lookup_slow(s, address, size);
}

/* Every case: misses, deadlines, stop flags, pass-once. */
__attribute__((noinline)) static void block_hook_slow(void *uc, uint32_t pc, uint32_t size,
                                                      clock_state *s)
{
    uint64_t cycles = s->cycles;

    /* The previous block ended in a conditional branch: taken unless we fell through. */
    if (s->pending_penalty) {
        if (pc != s->fallthrough_address) {
            cycles += s->pending_penalty;
            if (s->profile) /* before lookup: a miss may grow the table and move slots */
                s->pending_profile->taken_penalty_cycles += s->pending_penalty;
        }
        s->pending_penalty = 0;
    }
    if (__builtin_expect(s->stop_requested, 0)) {
        s->stop_requested = 0;
        s->cycles = cycles;
        s->stop_reason = STOP_REQUESTED;
        s->stop_block_size = size;
        s->emu_stop(uc);
        return;
    }
    block_entry *e = lookup(s, pc, size);
    if (__builtin_expect(!e, 0)) {
        s->cycles = cycles;
        s->stop_reason = STOP_MISS_FAILED;
        s->emu_stop(uc);
        return;
    }
    if (__builtin_expect(s->pass_once, 0)) {
        s->pass_once = 0;
        s->attention = s->stop_flags;
    } else if (__builtin_expect(cycles + e->cycles > s->deadline_cycles
                                || (e->flags & s->stop_flags), 0)) {
        /* Stop before the block: the deadline falls inside it or at its start, or it holds
           an instruction the caller must see. */
        s->cycles = cycles;
        s->stop_reason = cycles + e->cycles > s->deadline_cycles ? STOP_DEADLINE : STOP_FLAGS;
        s->stop_block_size = size;
        s->emu_stop(uc);
        return;
    }
    /* The block's start counts follow from the totals minus its cost: not stored here. */
    s->block_address = pc;
    s->block_size = size;
    s->cycles = cycles + e->cycles;
    s->instructions += e->instructions;
    if (s->profile) {
        block_profile *counts = &s->profile[e - s->table];
        counts->executions++;
        s->pending_profile = counts;
    }
    if (e->flags & FLAG_COND_BRANCH_END) {
        s->pending_penalty = e->taken_penalty;
        s->fallthrough_address = pc + size;
    }
}

/* The hook body. The fast path (a cached block, no deadline inside it, nothing to watch)
   does no branch it can avoid and touches one table entry and one state record; it
   writes only once it knows it will not stop, so the slow path can start over from the
   same state. `profiling` is a constant in each of the two hooks below, so the plain
   hook carries no trace of the counting. */
static inline __attribute__((always_inline)) void block_hook(void *uc, uint64_t address,
                                                             uint32_t size, clock_state *s,
                                                             const int profiling)
{
    uint32_t pc = (uint32_t)address;
    block_entry *table = s->table;
    if (__builtin_expect(table != NULL && (s->attention | s->stop_requested) == 0, 1)) {
        uint32_t slot = slot_of(pc, size, s->table_mask);
        block_entry *e = &table[slot];
        /* Linear probing displaces some blocks from their home slot; a hot one there
           must not take the slow path on every execution. */
        while (__builtin_expect(e->address != pc || e->size != size, 0) && e->size != 0) {
            slot = (slot + 1) & s->table_mask;
            e = &table[slot];
        }
        if (__builtin_expect(e->address == pc && e->size == size, 1)) {
            uint64_t penalty = pc != s->fallthrough_address ? s->pending_penalty : 0;
            uint64_t end = s->cycles + penalty + e->cycles;
            if (__builtin_expect(end <= s->deadline_cycles, 1)) {
                s->cycles = end;
                s->instructions += e->instructions;
                s->block_address = pc;
                s->block_size = size;
                s->pending_penalty = (e->flags & FLAG_COND_BRANCH_END) ? e->taken_penalty : 0;
                s->fallthrough_address = pc + size;
                if (profiling) {
                    /* Branch-free: adding a zero penalty is cheaper than testing it. */
                    s->pending_profile->taken_penalty_cycles += penalty;
                    s->profile[slot].executions++;
                    s->pending_profile = &s->profile[slot];
                }
                return;
            }
        }
    }
    block_hook_slow(uc, pc, size, s);
}

/* The hook while not profiling. */
void cc_block_hook(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    block_hook(uc, address, size, (clock_state *)user_data, 0);
}

/* The hook while profiling: s->profile must be allocated (cc_profile_enable). */
void cc_block_hook_profiled(void *uc, uint64_t address, uint32_t size, void *user_data)
{
    block_hook(uc, address, size, (clock_state *)user_data, 1);
}

/* Insert or replace one block's cost (a block resumed mid-way, costed in context).
   Returns 0, 1 when it replaced a different cost (translated code may carry the old one:
   the baked inline clock), or -1 on bad values or no memory. */
int cc_store(clock_state *s, uint32_t address, uint32_t size, uint32_t cycles,
             uint32_t instructions, uint32_t taken_penalty, uint32_t flags)
{
    if (size == 0 || size > 0xFFFF || instructions > 0xFFFF || taken_penalty > 0xFFFF
        || flags >= FLAG_LIMIT)
        return -1;
    if (!s->table || (s->table_used + 1) * 2 > s->table_mask + 1) {
        if (table_grow(s) != 0)
            return -1;
    }
    uint32_t j = slot_of(address, size, s->table_mask);
    while (s->table[j].size != 0 && !(s->table[j].address == address && s->table[j].size == size))
        j = (j + 1) & s->table_mask;
    block_entry *e = &s->table[j];
    uint16_t kept_penalty = (flags & FLAG_COND_BRANCH_END) ? (uint16_t)taken_penalty : 0;
    int changed = e->size != 0 && (e->cycles != cycles || e->instructions != instructions
                                   || e->taken_penalty != kept_penalty || e->flags != flags);
    if (e->size == 0)
        s->table_used++;
    e->address = address;
    e->size = (uint16_t)size;
    e->cycles = cycles;
    e->instructions = (uint16_t)instructions;
    e->taken_penalty = kept_penalty;
    e->flags = (uint16_t)flags;
    return changed;
}

/* The profile records' chunks, each record given to one translation. */
static void zero_records(clock_state *s)
{
    for (record_chunk *chunk = s->records; chunk; chunk = chunk->next)
        for (uint32_t i = 0; i < chunk->used; i++)
            chunk->records[i].counts = (block_profile){0, 0};
}

/* Forget every cached block cost (the code in memory changed); the counts go with them,
   so the caller reads them first. */
void cc_flush(clock_state *s)
{
    if (s->table)
        memset(s->table, 0, (size_t)(s->table_mask + 1) * sizeof(block_entry));
    if (s->profile)
        memset(s->profile, 0, (size_t)(s->table_mask + 1) * sizeof(block_profile));
    zero_records(s);
    s->table_used = 0;
    point_pending_at(s, -1);
}

/* The slot holding (address, size), or -1. */
int64_t cc_slot(clock_state *s, uint32_t address, uint32_t size)
{
    block_entry *e = find_entry(s, address, size);
    return e ? e - s->table : -1;
}

/* Start counting block executions from zero; the last charged block owns any pending
   penalty. Returns 0, or -1 when out of memory. */
int cc_profile_enable(clock_state *s)
{
    if (!s->table && table_grow(s) != 0)
        return -1;
    free(s->profile);
    s->profile = calloc(s->table_mask + 1, sizeof(block_profile));
    if (!s->profile)
        return -1;
    zero_records(s);
    s->records_lost = 0;
    point_pending_at(s, s->block_size ? cc_slot(s, s->block_address, s->block_size) : -1);
    return 0;
}

/* Zero every count, keeping profiling on. */
void cc_profile_clear(clock_state *s)
{
    if (s->profile)
        memset(s->profile, 0, (size_t)(s->table_mask + 1) * sizeof(block_profile));
    zero_records(s);
}

/* Add what the translations counted in their records into the profile array, and zero
   the records. Returns 0, or -1 when a record's block has no entry (its counts stay). */
int cc_profile_fold(clock_state *s)
{
    int status = 0;
    if (!s->profile)
        return 0;
    for (record_chunk *chunk = s->records; chunk; chunk = chunk->next)
        for (uint32_t i = 0; i < chunk->used; i++) {
            block_record *r = &chunk->records[i];
            if (!r->counts.executions && !r->counts.taken_penalty_cycles)
                continue;
            block_entry *e = find_entry(s, r->address, r->size);
            if (!e) {
                status = -1;
                continue;
            }
            block_profile *into = &s->profile[e - s->table];
            into->executions += r->counts.executions;
            into->taken_penalty_cycles += r->counts.taken_penalty_cycles;
            r->counts = (block_profile){0, 0};
        }
    return status;
}

void cc_profile_disable(clock_state *s)
{
    free(s->profile);
    s->profile = NULL;
    point_pending_at(s, -1);
}

void cc_release(clock_state *s)
{
    cc_profile_disable(s);
    while (s->records) {
        record_chunk *chunk = s->records;
        s->records = chunk->next;
        free(chunk);
    }
    free(s->table);
    s->table = NULL;
    s->table_mask = 0;
    s->table_used = 0;
}

/* --- inline mode ---------------------------------------------------------------------- */

/* Layout description for Unicorn's inline clock (struct uc_cosim_clock in
   scripts/unicorn_patch.py): functions, then offsets in bytes. */
typedef struct {
    void *state;
    int (*block_cost)(void *state, uint64_t address, uint32_t size, uint32_t *out);
    void (*slow)(void *uc, uint64_t address, uint32_t size, void *state,
                 uint32_t charged_cycles);
    void *(*new_record)(void *state, uint64_t address, uint32_t size);
    uint32_t cycles, instructions, deadline, attention, stop_requested;
    uint32_t block_address; /* block_size follows it */
    uint32_t profiling; /* nonzero: count executions and taken penalties too */
    uint32_t profile_executions, profile_taken;
} inline_clock;

typedef int (*set_clock_fn)(void *uc, const inline_clock *clock);

/* The question at translation: the block's cycles, instructions and taken-branch penalty
   (zero unless it ends in a conditional branch) into out[0..2]; 0, or -1 when the cost
   model cannot cost it. */
static int block_cost(void *state, uint64_t address, uint32_t size, uint32_t *out)
{
    block_entry *e = lookup((clock_state *)state, (uint32_t)address, size);
    if (!e)
        return -1;
    out[0] = e->cycles;
    out[1] = e->instructions;
    out[2] = e->taken_penalty;
    return 0;
}

/* Translated code's slow call. It added its constant cost to the cycles before it
   branched here: take that back, then run cc_block_hook's slow path. The inline clock
   charges a taken branch's penalty on the taken path itself, so nothing is ever pending
   while it runs: the penalty the slow path leaves pending for a block it commits would be
   charged twice. */
static void inline_slow(void *uc, uint64_t address, uint32_t size, void *state,
                        uint32_t charged_cycles)
{
    clock_state *s = (clock_state *)state;
    s->cycles -= charged_cycles;
    block_hook_slow(uc, (uint32_t)address, size, s);
    s->pending_penalty = 0;
}

/* A record for a block being translated while profiling; never NULL. Out of memory, such
   blocks share the first chunk's first record, which belongs to no block: their counts
   are lost, and records_lost says so (the profile reader refuses to report). */
static void *new_record(void *state, uint64_t address, uint32_t size)
{
    clock_state *s = (clock_state *)state;
    record_chunk *chunk = s->records; /* cc_inline_attach made the first one */
    if (chunk->used == RECORDS_PER_CHUNK) {
        record_chunk *fresh = malloc(sizeof(record_chunk));
        if (!fresh) {
            while (chunk->next)
                chunk = chunk->next;
            s->records_lost++;
            return &chunk->records[0];
        }
        fresh->used = 0;
        fresh->next = chunk;
        s->records = chunk = fresh;
    }
    block_record *r = &chunk->records[chunk->used++];
    r->counts = (block_profile){0, 0};
    r->address = (uint32_t)address;
    r->size = size;
    return r;
}

/* Attach the inline clock through the rebuilt Unicorn's uc_cosim_set_clock; with
   profiling, s->profile must be allocated (cc_profile_enable). */
int cc_inline_attach(void *uc, clock_state *s, void *set_clock, int profiling)
{
    if (profiling && !s->profile)
        return -2;
    inline_clock desc = {
        .state = s,
        .block_cost = block_cost,
        .slow = inline_slow,
        .new_record = new_record,
        .cycles = offsetof(clock_state, cycles),
        .instructions = offsetof(clock_state, instructions),
        .deadline = offsetof(clock_state, deadline_cycles),
        .attention = offsetof(clock_state, attention),
        .stop_requested = offsetof(clock_state, stop_requested),
        .block_address = offsetof(clock_state, block_address),
        .profiling = profiling != 0,
        .profile_executions = offsetof(block_profile, executions),
        .profile_taken = offsetof(block_profile, taken_penalty_cycles),
    };
    _Static_assert(offsetof(clock_state, stop_flags) == 64,
                   "the fields every block touches must fit one cache line");
    /* One 64-bit store writes block_address and block_size (little-endian host). */
    _Static_assert(offsetof(clock_state, block_size) == offsetof(clock_state, block_address) + 4,
                   "block_size must follow block_address");
    _Static_assert(offsetof(clock_state, stop_requested) == offsetof(clock_state, attention) + 4,
                   "stop_requested must follow attention (one load tests both)");
    _Static_assert(offsetof(block_record, counts) == 0,
                   "a record starts with its block_profile");
    /* The first chunk holds the record new_record hands out when memory runs out. */
    if (!s->records) {
        record_chunk *chunk = malloc(sizeof(record_chunk));
        if (!chunk)
            return -1;
        chunk->used = 1;
        chunk->next = NULL;
        chunk->records[0] = (block_record){{0, 0}, 0, 0};
        s->records = chunk;
    }
    return ((set_clock_fn)set_clock)(uc, &desc);
}

/* Detach: translated code goes back to calling the block hook. */
int cc_inline_detach(void *uc, void *set_clock)
{
    return ((set_clock_fn)set_clock)(uc, NULL);
}
