/*
 * Every way a block can end in a conditional branch, taken and not taken, for the
 * clocks' parity tests: the inline clock charges a taken penalty on the branch's taken
 * path in translated code, the block hook at the next block's start, the Python clock in
 * Python; all three must agree. Thread mode: B<cond>, CBZ/CBNZ, a B<cond> and an
 * IT-conditional BX that land on their own fall-through address (not taken, as the clock
 * counts it), an IT-conditional BX LR and BL. Handler mode (the SVC handler), where
 * every indirect branch may be an exception return: an IT-conditional POP {pc} to code,
 * and an IT-conditional BX LR that returns from the exception.
 */
    .syntax unified
    .thumb

#include "cosim_asm.h"

/* uint32_t be_thread(uint32_t rounds): a checksum of what ran, 7 per round. */
FUNC be_thread
    push    {r4, r5, lr}
    mov     r4, r0
    movs    r5, #0
1:  movs    r0, #1
    bl      be_cond_return          /* it ne; bxne lr: taken */
    adds    r5, r5, r0              /* +1 */
    movs    r0, #0
    bl      be_cond_return          /* not taken: returns 2 */
    adds    r5, r5, r0              /* +2 */
    bl      be_to_fallthrough       /* bxeq to its own fall-through: returns 1 */
    adds    r5, r5, r0              /* +1 */
    cmp     r0, r0
    beq.n   2f                      /* to the next instruction: not taken */
2:  movs    r2, #0
    cbz     r2, 3f                  /* taken */
    adds    r5, r5, #100
3:  movs    r2, #1
    cbz     r2, 4f                  /* not taken */
    adds    r5, r5, #1              /* +1 */
4:  cmp     r0, r0
    it      eq
    bleq    be_leaf                 /* taken: +2 */
    adds    r5, r5, r0
    subs    r4, r4, #1
    bne     1b
    mov     r0, r5
    pop     {r4, r5, pc}

FUNC be_cond_return
    cmp     r0, #0
    it      ne
    bxne    lr
    movs    r0, #2
    bx      lr

FUNC be_to_fallthrough
    ldr     r1, =.Lfallthrough + 1
    movs    r0, #1
    cmp     r0, r0
    it      eq
    bxeq    r1
.Lfallthrough:
    bx      lr
    .ltorg

FUNC be_leaf
    movs    r0, #2
    bx      lr

/* svc #0: counts into be_handler_sum (4 per call). */
FUNC SVC_Handler
    push    {r4, lr}
    movs    r0, #1
    bl      be_cond_pop             /* popne {r4, pc}: taken, returns 1 */
    mov     r4, r0
    movs    r0, #0
    bl      be_cond_pop             /* not taken: returns 3 */
    add     r4, r4, r0
    ldr     r1, =be_handler_sum
    ldr     r2, [r1]
    add     r2, r2, r4
    str     r2, [r1]
    pop     {r4, lr}
    tst     lr, #4                  /* EXC_RETURN to MSP: Z set */
    it      eq
    bxeq    lr                      /* taken: the exception returns */
    bx      lr
    .ltorg

FUNC be_cond_pop
    push    {r4, lr}
    cmp     r0, #0
    it      ne
    popne   {r4, pc}
    movs    r0, #3
    pop     {r4, pc}
