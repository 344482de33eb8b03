/*
 * Conditional branches ending blocks, taken and not, in thread and handler mode (the
 * probes are in branch_exits.S). Prints the cycles each part took by DWT CYCCNT and the
 * checksums; exit code 0 when the checksums are right.
 */
#include "cosim_scs.h"
#include "semihost.h"

#define ROUNDS 50u
#define CALLS 20u

uint32_t be_thread(uint32_t rounds);
volatile uint32_t be_handler_sum;

int main(void)
{
    dwt_init();
    uint32_t t0 = DWT_CYCCNT;
    uint32_t thread_sum = be_thread(ROUNDS);
    uint32_t t1 = DWT_CYCCNT;
    for (uint32_t i = 0; i < CALLS; i++)
        __asm volatile ("svc #0" ::: "memory");
    uint32_t t2 = DWT_CYCCNT;
    sh_printf("thread_cycles=%u thread_sum=%u\n", t1 - t0, thread_sum);
    sh_printf("handler_cycles=%u handler_sum=%u\n", t2 - t1, be_handler_sum);
    return thread_sum == 7u * ROUNDS && be_handler_sum == 4u * CALLS ? 0 : 1;
}
