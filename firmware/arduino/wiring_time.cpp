/*
 * Time: millis(), micros(), delay(), delayMicroseconds().
 *
 * TIM0 counts microseconds (PSC 15 at 16 MHz) and wraps every 65536 counts; its update
 * interrupt counts the wraps, so the time since start is wraps * 65536 + CNT us, exact
 * to the cycle (CNT is a timed register). micros() is its low 32 bits and millis() that
 * time / 1000: both agree with simulated time exactly, with no drift.
 *
 * TIM1 counts core cycles (PSC 0, all 32 bits) from the start: arduino_cycles(). Its
 * compare channel is the alarm of every sleep: delay() writes the deadline, in cycles,
 * to CCR1 and sleeps in WFI until the match interrupt, so every delay(ms) lasts exactly
 * ms * 16000 cycles plus the same few cycles of wake-up, with one register write.
 *
 * Why it is built this way: every wake-up of the core and every timed register access
 * costs the simulator far more than the instructions it runs. A 1 kHz tick would cap an
 * idle sketch at a few times real time; here the core wakes 15 times a second for the
 * TIM0 wraps, plus once per sleep for its alarm. And the sleep needs no interrupt mask
 * around its WFI (whose release would be one more stop of the simulated core per wake):
 * the check of the alarm flag and the WFI form a window that the alarm handler restarts
 * when it interrupts it (see arduino_wait_for_alarm), so the wake-up cannot be lost.
 *
 * The tick handler writes no TIM0 register: a write re-anchors the simulated counter at
 * a whole count, which would lose the prescaler phase. A wrap not yet serviced is seen
 * as the pending TIM0 interrupt instead of the UIF flag.
 */
#include "Arduino.h"
#include "core_internal.h"

#define COUNTS_PER_WRAP 65536u
#define CYCLES_PER_US (BOARD_CLOCK_HZ / 1000000u)
#define CYCLES_PER_MS (BOARD_CLOCK_HZ / 1000u)
/* An alarm is armed only this far ahead (cycles) or more; a nearer deadline is polled.
   The arming sequence (counter read to CCR1 write, interrupts masked) takes far fewer. */
#define MIN_ALARM_CYCLES 48
#define LOWEST_PRIORITY ((1u << BOARD_PRIO_BITS) - 1u)

static volatile uint32_t wraps;
/* Set by the alarm handler; arduino_wait_for_alarm() returns when it is. Accessed from
   assembly, hence C linkage. */
extern "C" volatile uint32_t arduino_alarm_rang;
volatile uint32_t arduino_alarm_rang;

extern "C" void IRQ0_Handler(void)   /* TIM0 wrapped: 65.536 ms more */
{
    wraps++;
}

/* Sleeps until arduino_alarm_rang is set: load the flag, return if set, else WFI and
   load again. An interrupt between the load and the WFI would leave a stale flag in r0
   and the WFI sleeping past the alarm; the alarm handler therefore moves a return
   address inside [window, window_end) back to the load. (The handler runs at the lowest
   priority, so it never preempts another handler: it interrupts thread code directly
   or tail-chains into its frame, which is the frame it inspects.) */
extern "C" const char arduino_alarm_window[], arduino_alarm_window_end[];
extern "C" __attribute__((naked)) void arduino_wait_for_alarm(void)
{
    __asm volatile (
        "    ldr r1, =arduino_alarm_rang\n"
        "    .global arduino_alarm_window\n"
        "arduino_alarm_window:\n"
        "    ldr r0, [r1]\n"
        "    cbnz r0, 1f\n"
        "    wfi\n"
        "    .global arduino_alarm_window_end\n"
        "arduino_alarm_window_end:\n"
        "    b arduino_alarm_window\n"
        "1:  bx lr\n"
        "    .ltorg\n");
}

/* The alarm (TIM1 compare): clear the flag, tell the sleeper, and restart its window if
   it was interrupted inside it. `frame` is the stacked exception frame (PC at word 6). */
extern "C" void arduino_alarm_interrupt(uint32_t *frame)
{
    TIM1_SR = TIM1_SR_CC1IF;     /* write-one-to-clear */
    arduino_alarm_rang = 1u;
    uint32_t pc = frame[6];
    uint32_t window = (uint32_t)(uintptr_t)arduino_alarm_window & ~1u;
    uint32_t window_end = (uint32_t)(uintptr_t)arduino_alarm_window_end & ~1u;
    if (pc >= window && pc < window_end)
        frame[6] = window;
}

extern "C" __attribute__((naked)) void IRQ1_Handler(void)
{
    /* The frame is on the stack the interrupted code used (EXC_RETURN bit 2). */
    __asm volatile (
        "    tst lr, #4\n"
        "    ite eq\n"
        "    mrseq r0, msp\n"
        "    mrsne r0, psp\n"
        "    b arduino_alarm_interrupt\n");
}

extern "C" void arduino_time_init(void)
{
    TIM1_CR = 0u;
    TIM1_PSC = 0u;
    TIM1_ARR = 0xFFFFFFFFu;
    TIM1_CNT = 0u;
    TIM1_DIER = TIM1_DIER_CC1IE;
    nvic_set_priority(TIM1_IRQn, LOWEST_PRIORITY);
    nvic_enable(TIM1_IRQn);
    TIM1_CR = TIM1_CR_EN;      /* time zero of arduino_cycles() */
    TIM0_CR = 0u;
    TIM0_PSC = CYCLES_PER_US - 1u;
    TIM0_ARR = COUNTS_PER_WRAP - 1u;
    TIM0_CNT = 0u;
    TIM0_DIER = TIM0_DIER_UIE;
    nvic_enable(TIM0_IRQn);
    TIM0_CR = TIM0_CR_EN;      /* time zero of millis() and micros() */
}

/* Microseconds since the core started, 64 bits. */
static uint64_t time_us(void)
{
    uint32_t primask = core_primask();
    __disable_irq();
    uint32_t w = wraps;
    uint32_t count = TIM0_CNT;
    /* A wrap not serviced yet (masked, or pending behind this code): CNT has already
       started again from 0, so the wrap count is one behind. */
    if (count < COUNTS_PER_WRAP / 2u && nvic_is_pending(TIM0_IRQn))
        w++;
    if (!primask)
        __enable_irq();
    return ((uint64_t)w << 16) | count;
}

extern "C" unsigned long micros(void)
{
    return (unsigned long)time_us();
}

extern "C" unsigned long millis(void)
{
    return (unsigned long)(time_us() / 1000u);
}

extern "C" uint32_t arduino_cycles(void)
{
    return TIM1_CNT;
}

extern "C" bool arduino_sleep_until_cycle(uint32_t deadline)
{
    uint32_t masked = core_primask();
    __disable_irq();
    int32_t remaining = (int32_t)(deadline - TIM1_CNT);
    if (remaining <= 0) {
        if (!masked)
            __enable_irq();
        return false;
    }
    if (remaining < MIN_ALARM_CYCLES || get_ipsr() != 0u) {
        /* Too near to arm, or called from a handler, which the lowest-priority alarm
           could not interrupt: poll the counter. */
        while ((int32_t)(deadline - TIM1_CNT) > 0) {
        }
    } else {
        /* Masked from the read to the write, so the deadline is still ahead when armed.
           A caller with interrupts masked gets them back masked; while it sleeps they are
           served (on an AVR, delay() with interrupts off would never return). */
        arduino_alarm_rang = 0u;
        TIM1_CCR1 = deadline;
        __enable_irq();
        arduino_wait_for_alarm();
    }
    if (masked)
        __disable_irq();
    else
        __enable_irq();
    return true;
}

extern "C" void arduino_sleep_until_us(unsigned long deadline_us)
{
    int32_t remaining_us = (int32_t)(deadline_us - micros());
    if (remaining_us > 0)
        arduino_sleep_until_cycle(arduino_cycles() + (uint32_t)remaining_us * CYCLES_PER_US);
}

extern "C" void delay(unsigned long ms)
{
    uint32_t deadline = arduino_cycles();
    /* In steps of at most a minute, so the wrap-safe difference never overflows. */
    while (ms > 0u) {
        uint32_t step = ms > 60000u ? 60000u : ms;
        deadline += step * CYCLES_PER_MS;
        arduino_sleep_until_cycle(deadline);
        ms -= step;
    }
}

/* Busy-waits: 4 cycles a loop (subs 1 + taken bne 3 on this flash), 4 loops a us. */
static inline void spin_loops(uint32_t loops)
{
    __asm volatile ("1: subs %0, %0, #1\n\tbne 1b" : "+r"(loops) : : "cc");
}

extern "C" void delayMicroseconds(unsigned int us)
{
    if (us == 0u)
        return;
    if (us > 50u) {          /* long enough to be worth sleeping */
        arduino_sleep_until_cycle(arduino_cycles() + us * CYCLES_PER_US);
        return;
    }
    spin_loops(us * (CYCLES_PER_US / 4u));
}
