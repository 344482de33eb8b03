/*
 * Native exception stacking and unstacking for Cortex-M on Unicorn (ARMv7-M B1.5.6,
 * B1.5.7 and B1.5.8): the register and memory traffic of an exception entry or return
 * in one call, where Python needed three batched register calls and a memory call.
 *
 * Only the frames live here. Which exception is taken, tail-chaining, priorities and the
 * active list stay in cosim.iss.exception_engine, whose Python entry and return are the
 * fallback and the reference: both must give identical registers and memory.
 *
 * Plain shared library loaded with ctypes. The libunicorn functions and the register ids
 * arrive from Python (frame_config), so nothing here depends on Unicorn's headers; the
 * layout is mirrored by cosim.iss.exception_engine.NativeFrameConfig.
 */
#include <stdint.h>
#include <string.h>

typedef int (*reg_batch_fn)(void *uc, int *ids, void **values, int count);
typedef int (*mem_fn)(void *uc, uint64_t address, void *bytes, uint64_t size);

#define BASIC_FRAME_BYTES 32u
#define EXTENDED_FRAME_BYTES 104u
#define CONTROL_SPSEL 0x2u
#define CONTROL_FPCA 0x4u
#define XPSR_REALIGNED (1u << 9)
#define XPSR_T (1u << 24)
#define XPSR_IPSR_MASK 0x1FFu
#define XPSR_EPSR_IT_MASK 0x0600FC00u
#define NZCV_MASK 0xF0000000u
#define FP_WORDS 17 /* s0-s15, fpscr */

enum { MODE_CONTROL, MODE_XPSR, MODE_MSP, MODE_PSP, MODE_COUNT };

typedef struct {
    reg_batch_fn reg_read_batch;
    reg_batch_fn reg_write_batch;
    mem_fn mem_read;
    mem_fn mem_write;
    uint32_t sram_base;
    uint32_t sram_end; /* exclusive */
    uint32_t has_fpu;
    int mode_ids[MODE_COUNT];  /* CONTROL, XPSR, MSP, PSP */
    int frame_ids[6];          /* r0-r3, r12, lr */
    int fp_ids[FP_WORDS];      /* s0-s15, fpscr */
    int sp_ids[2];             /* MSP, PSP */
    int xpsr_id, control_id, lr_id, pc_id, nzcv_id;
    int mask_ids[3];           /* PRIMASK, BASEPRI, FAULTMASK (fr_take) */
} frame_config;

static int read_regs(void *uc, const frame_config *c, const int *ids, uint32_t *out, int n)
{
    void *ptrs[FP_WORDS];
    for (int i = 0; i < n; i++)
        ptrs[i] = &out[i];
    return c->reg_read_batch(uc, (int *)ids, ptrs, n);
}

static int write_regs(void *uc, const frame_config *c, int *ids, uint32_t *values, int n)
{
    void *ptrs[32];
    for (int i = 0; i < n; i++)
        ptrs[i] = &values[i];
    return c->reg_write_batch(uc, ids, ptrs, n);
}

static int frame_in_sram(const frame_config *c, uint32_t frame, uint32_t bytes)
{
    return frame >= c->sram_base && frame < c->sram_end
           && (uint64_t)frame + bytes <= c->sram_end;
}

/* Stack a frame for exception `number` and branch to `handler`. `stkalign` is CCR bit 9.
   Returns 0, 1 when the frame falls outside SRAM (*frame_out says where), or 2 when
   Unicorn refused an access. */
int fr_enter(void *uc, const frame_config *c, uint32_t number, uint32_t return_address,
             uint32_t handler, uint32_t stkalign, uint32_t *frame_out)
{
    uint32_t mode[MODE_COUNT];
    if (read_regs(uc, c, c->mode_ids, mode, MODE_COUNT) != 0)
        return 2;
    uint32_t control = mode[MODE_CONTROL], xpsr = mode[MODE_XPSR];
    int thread_mode = (xpsr & XPSR_IPSR_MASK) == 0;
    int use_psp = thread_mode && (control & CONTROL_SPSEL);
    int fp_frame = c->has_fpu && (control & CONTROL_FPCA);
    uint32_t bytes = fp_frame ? EXTENDED_FRAME_BYTES : BASIC_FRAME_BYTES;
    uint32_t sp = use_psp ? mode[MODE_PSP] : mode[MODE_MSP];
    int realign = (sp & 4) && stkalign;
    uint32_t frame = (sp - bytes) & ~(realign ? 4u : 0u);
    *frame_out = frame;
    if (!frame_in_sram(c, frame, bytes))
        return 1;

    uint32_t words[26];
    if (read_regs(uc, c, c->frame_ids, words, 6) != 0)
        return 2;
    words[6] = return_address & ~1u;
    words[7] = xpsr | (realign ? XPSR_REALIGNED : 0u);
    if (fp_frame) {
        if (read_regs(uc, c, c->fp_ids, &words[8], FP_WORDS) != 0)
            return 2;
        words[25] = 0; /* reserved word keeping the frame 8-byte aligned */
    }
    if (c->mem_write(uc, frame, words, bytes) != 0)
        return 1;

    uint32_t exc_return = !thread_mode ? 0xFFFFFFF1u : (use_psp ? 0xFFFFFFFDu : 0xFFFFFFF9u);
    if (fp_frame)
        exc_return &= ~0x10u;
    uint32_t new_xpsr = (xpsr & ~XPSR_EPSR_IT_MASK & ~XPSR_IPSR_MASK) | XPSR_T | number;
    /* Stack pointer and CONTROL before the branch; NZCV last, written with its own
       value, rebuilds QEMU's hflags (DESIGN.md). Bit 0 of PC selects Thumb. */
    int ids[6] = {c->sp_ids[use_psp], c->control_id, c->xpsr_id, c->lr_id, c->pc_id,
                  c->nzcv_id};
    uint32_t values[6] = {frame, control & ~(CONTROL_SPSEL | CONTROL_FPCA), new_xpsr,
                          exc_return, handler | 1u, new_xpsr & NZCV_MASK};
    return write_regs(uc, c, ids, values, 6) != 0 ? 2 : 0;
}

/* The preempting part of an 8-bit priority under PRIGROUP (negative ones are fixed). */
static int32_t group_priority(int32_t priority, uint32_t prigroup)
{
    if (priority < 0)
        return priority;
    return priority & ~((2 << prigroup) - 1) & 0xFF;
}

/* Take exception `number` if it preempts now, as ExceptionState.preempting decides:
   `group` is its group priority, `active_priority` the execution priority the active
   exceptions give (256 with none); PRIMASK, BASEPRI and FAULTMASK are read here, and
   with `read_pc` the return address is the current PC, which saves the caller its
   register calls on every wake. Returns 3 when it does not preempt (nothing written),
   else as fr_enter. */
int fr_take(void *uc, const frame_config *c, int32_t group, int32_t active_priority,
            uint32_t priority_mask, uint32_t prigroup, uint32_t number, uint32_t read_pc,
            uint32_t return_address, uint32_t handler, uint32_t stkalign,
            uint32_t *frame_out)
{
    uint32_t masks[3];
    if (read_regs(uc, c, c->mask_ids, masks, 3) != 0)
        return 2;
    int32_t current = active_priority;
    uint32_t basepri = masks[1] & priority_mask;
    if (basepri && group_priority((int32_t)basepri, prigroup) < current)
        current = group_priority((int32_t)basepri, prigroup);
    if ((masks[0] & 1) && current > 0)
        current = 0;
    if ((masks[2] & 1) && current > -1)
        current = -1;
    if (group >= current)
        return 3;
    if (read_pc && read_regs(uc, c, &c->pc_id, &return_address, 1) != 0)
        return 2;
    return fr_enter(uc, c, number, return_address, handler, stkalign, frame_out);
}

/* Pop the frame `exc_return` names and resume where it says. Returns as fr_enter. */
int fr_return(void *uc, const frame_config *c, uint32_t exc_return, uint32_t *frame_out)
{
    int to_thread = (exc_return & 0x8) != 0;
    int use_psp = (exc_return & 0x4) != 0;
    int fp_frame = !(exc_return & 0x10);
    uint32_t mode[MODE_COUNT];
    if (read_regs(uc, c, c->mode_ids, mode, MODE_COUNT) != 0)
        return 2;
    uint32_t frame = use_psp ? mode[MODE_PSP] : mode[MODE_MSP];
    uint32_t bytes = fp_frame ? EXTENDED_FRAME_BYTES : BASIC_FRAME_BYTES;
    *frame_out = frame;
    if (!frame_in_sram(c, frame, bytes))
        return 1;
    uint32_t words[26];
    if (c->mem_read(uc, frame, words, bytes) != 0)
        return 1;
    uint32_t stacked_xpsr = words[7];
    uint32_t new_sp = frame + bytes + ((stacked_xpsr & XPSR_REALIGNED) ? 4u : 0u);
    uint32_t ipsr = to_thread ? 0u : (stacked_xpsr & XPSR_IPSR_MASK);
    uint32_t xpsr = (stacked_xpsr & ~XPSR_IPSR_MASK & ~XPSR_REALIGNED) | ipsr | XPSR_T;
    uint32_t control = mode[MODE_CONTROL] & ~(CONTROL_SPSEL | CONTROL_FPCA);
    if (to_thread && use_psp)
        control |= CONTROL_SPSEL;
    if (fp_frame) {
        control |= CONTROL_FPCA;
        if (write_regs(uc, c, (int *)c->fp_ids, &words[8], FP_WORDS) != 0)
            return 2;
    }
    /* IPSR first: only in thread mode does CONTROL.SPSEL swap the live stack pointer. */
    int ids[12] = {c->xpsr_id, c->control_id, c->sp_ids[use_psp],
                   c->frame_ids[0], c->frame_ids[1], c->frame_ids[2], c->frame_ids[3],
                   c->frame_ids[4], c->frame_ids[5], c->pc_id, c->nzcv_id, 0};
    uint32_t values[12] = {xpsr, control, new_sp, words[0], words[1], words[2], words[3],
                           words[4], words[5], words[6] | 1u, xpsr & NZCV_MASK, 0};
    return write_regs(uc, c, ids, values, 11) != 0 ? 2 : 0;
}
