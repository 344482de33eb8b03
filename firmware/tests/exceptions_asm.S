/*
 * Assembly parts of exceptions.c (ARMv7-M): the tail-chaining probe handlers, the
 * SVC entry stub, the PendSV context switch and run_on_psp().
 */
    .syntax unified
    .thumb

    .equ DWT_CYCCNT, 0xE0001004

#include "cosim_asm.h"

/*
 * Tail-chaining: IRQ4 and IRQ5 have the same priority and are pended together, so
 * IRQ4 runs first and IRQ5 is tail-chained. IRQ4 reads CYCCNT as late as possible
 * (just before returning), IRQ5 as early as possible (first two instructions).
 * tc_irq4_done_at_5 records whether IRQ4 had already run when IRQ5 started.
 */
FUNC IRQ4_Handler
    ldr     r2, =tc_irq4_count
    ldr     r3, [r2]
    adds    r3, r3, #1
    str     r3, [r2]
    ldr     r1, =tc_t4
    ldr     r0, =DWT_CYCCNT
    ldr     r0, [r0]
    str     r0, [r1]
    bx      lr
    .ltorg

FUNC IRQ5_Handler
    ldr     r0, =DWT_CYCCNT
    ldr     r0, [r0]
    ldr     r1, =tc_t5
    str     r0, [r1]
    ldr     r2, =tc_irq4_count
    ldr     r3, [r2]
    ldr     r2, =tc_irq4_done_at_5
    str     r3, [r2]
    bx      lr
    .ltorg

/* SVC: pass the exception frame (on MSP or PSP, per EXC_RETURN bit 2) to C. */
FUNC SVC_Handler
    tst     lr, #4
    ite     eq
    mrseq   r0, msp
    mrsne   r0, psp
    b       svc_dispatch            /* tail call: lr still holds EXC_RETURN */

/*
 * PendSV context switch between PSP threads. Saved context, on the thread's own
 * stack below the hardware frame: r4-r11 and EXC_RETURN (plus s16-s31 first when
 * the hardware pushed an FP frame, EXC_RETURN bit 4 == 0). sched_switch() stores
 * the old stack pointer and returns the next thread's.
 */
FUNC PendSV_Handler
    mrs     r0, psp
#if defined(__ARM_FP)
    tst     lr, #0x10
    it      eq
    vstmdbeq r0!, {s16-s31}
#endif
    stmdb   r0!, {r4-r11, lr}
    bl      sched_switch
    ldmia   r0!, {r4-r11, lr}
#if defined(__ARM_FP)
    tst     lr, #0x10
    it      eq
    vldmiaeq r0!, {s16-s31}
#endif
    msr     psp, r0
    bx      lr

/*
 * void run_on_psp(void (*fn)(void), uint32_t *psp_top): call fn in thread mode on
 * the process stack (CONTROL.SPSEL = 1), then return to the main stack.
 */
FUNC run_on_psp
    push    {r4, lr}
    msr     psp, r1
    mrs     r2, control
    orr     r2, r2, #2
    msr     control, r2
    isb
    blx     r0
    mrs     r2, control
    bic     r2, r2, #2
    msr     control, r2
    isb
    pop     {r4, pc}
