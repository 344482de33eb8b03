/*
 * For assembly sources (.S): FUNC name opens a global Thumb function in a section of
 * its own, word-aligned, so the linker can drop it and the ELF's symbols name it.
 */
#ifndef COSIM_ASM_H
#define COSIM_ASM_H

    .macro FUNC name
    .section .text.\name, "ax", %progbits
    .balign 4
    .global \name
    .type \name, %function
    .thumb_func
\name:
    .endm

#endif
