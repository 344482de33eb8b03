/*
 * Basic timers' CNT reads and SR clears, and UARTs' SR and CR reads, served in C
 * (cosim/sync/fastregs.py), on the CPU of the native GPIO path, whose C code times an
 * access (fg_cycle_of_access).
 *
 * The counter is an anchor (BasicTimer.count_at): CNT at a cycle follows from the anchor
 * cycle and count, PSC and ARR, which Python writes into the timer's record whenever it
 * changes them (a counting register write, an overflow, a reset), so a CNT read needs
 * nothing but its exact cycle. A timer's SR write (write one to clear) is untimed: the
 * bits wait in pending_clear until Python folds them in (BasicTimer.flush_native), as
 * _fastio.c's clears do. A UART's SR and CR change only at its events and register
 * writes, which Python handles and mirrors into the UART's record, so their reads need no
 * instant. A UART's DR write while a frame is on the wire and the holding register is
 * empty (Serial's every byte but a burst's first) schedules nothing: it is timed, logged
 * for Python (Uart.tx_writes) and put in the holding register, all in the record. Whatever else comes (another register, a sub-word access, a replay, an access
 * the registers cannot time, the native wake holding a timer's overflows) goes to the
 * Python callback unchanged. Integer cycles throughout.
 */
#include <stddef.h>
#include <stdint.h>

#include "../iss/_wake_source.h"

#define FR_SLOTS_PER_PAGE 4         /* 0x400-byte windows on a 4 KiB page */
#define FR_TIMER_CNT 0x0Cu
#define FR_TIMER_SR 0x10u
#define FR_TIMER_CCR1 0x18u
#define FR_NONE UINT64_MAX
#define FR_TIMER_CC1IF 0x2u
#define FR_UART_SR 0x04u
#define FR_UART_CR 0x08u
#define FR_UART_DR 0x00u
#define FR_UART_LOG 32
#define FR_UART_TE 0x1u
#define FR_UART_TXE 0x1u
#define FR_UART_TC 0x2u
#define FR_UART_TXEIE 0x4u
#define FR_UART_TCIE 0x8u
#define FR_UART_TX_LOG 256

typedef uint64_t (*fr_py_read_fn)(void *uc, uint64_t offset, unsigned size, void *user);
typedef void (*fr_py_write_fn)(void *uc, uint64_t offset, unsigned size, uint64_t value,
                               void *user);
typedef int64_t (*fr_locate_fn)(void *cpu, uint32_t address, uint32_t is_write,
                                uint32_t value);

/* Mirrored by TimerMirror in fastregs.py; pending_clear first, as in fio_w1c. */
typedef struct {
    uint32_t pending_clear;
    uint32_t count_ok;              /* the fields below are BasicTimer's own */
    uint32_t enabled, psc, arr, anchor_count;
    uint64_t anchor_cycle;
    /* The compare alarm (CCR1 word writes), served while alarm_ok (Python's to set) */
    uint32_t alarm_ok, cc1ie;
    uint64_t overflow_cycle;        /* the next overflow event's cycle; FR_NONE: none */
    uint32_t ccr1, match_new;       /* the last CCR1 written here; not yet adopted */
    uint32_t match_live, reserved;  /* that write scheduled a match at match_cycle */
    uint64_t match_cycle, match_sequence;
    uint64_t *sequence_counter;     /* the scheduler's: a match draws one as schedule() */
    uint64_t *deadline;             /* the clock's deadline, lowered to a nearer match */
    uint32_t *adopt_flag;           /* the scheduler's: set while a match waits adoption */
    /* Lent to the native wake (a source of cosim/iss/_wake.c): it fires the match */
    uint32_t wake_held, sr;         /* SR lives here while held */
    int32_t wake_irq;               /* the exception a match pends, -1: none */
    uint32_t reserved2;
    uint64_t wake_cycle;            /* match_cycle while a match is live, else FR_NONE */
    uint64_t draws;                 /* sequences the CCR1 writes drew */
    uint64_t *match_log;            /* the matches' cycles (BasicTimer.matches) */
    uint64_t match_log_len, match_log_cap;
} fr_timer;

/* Mirrored by UartMirror in fastregs.py. */
typedef struct {
    uint32_t sr, cr;
    uint32_t shifter_busy, holding_full, holding, log_len;
    uint64_t log_cycles[FR_UART_LOG];   /* DR writes served here: (cycle, byte) */
    uint32_t log_bytes[FR_UART_LOG];
    /* The transmit frame's end, lent to the native wake (a source of _wake.c) */
    uint32_t wake_held, shifter;        /* the byte on the wire while shifter_busy */
    int32_t wake_irq;                   /* the exception a TXE or TC pends, -1: none */
    uint32_t reserved;
    uint64_t tx_cycle, tx_sequence;     /* the frame's end event; FR_NONE: none */
    uint64_t frame_cycles;              /* a frame at the present BRR */
    uint64_t draws;                     /* (none while code runs) */
    uint64_t tx_log_len;                /* frames completed here: (cycle, byte) */
    uint64_t tx_log_cycles[FR_UART_TX_LOG];
    uint32_t tx_log_bytes[FR_UART_TX_LOG];
} fr_uart;

/* Mirrored by RegisterRegion in fastregs.py. */
typedef struct {
    void *cpu;                      /* the fg_cpu record fg_cycle_of_access takes */
    fr_locate_fn locate;
    uint32_t *replay_flag;          /* set while a stopped access waits to be replayed */
    uint64_t page;
    fr_py_read_fn py_read;          /* set by RawCallbacks.map_mmio */
    fr_py_write_fn py_write;
    fr_timer *timers[FR_SLOTS_PER_PAGE];
    fr_uart *uarts[FR_SLOTS_PER_PAGE];
    uint64_t native_accesses, python_accesses;
} fr_region;

uint64_t fr_sizeof_timer(void) { return sizeof(fr_timer); }
uint64_t fr_sizeof_uart(void) { return sizeof(fr_uart); }
uint64_t fr_sizeof_region(void) { return sizeof(fr_region); }

/* CNT at the read's exact cycle, as BasicTimer.count_at; -1: Python's to serve. */
static int64_t timer_count(fr_region *region, fr_timer *timer, uint64_t offset)
{
    if (!timer->count_ok || *region->replay_flag)
        return -1;
    int64_t cycle = region->locate(region->cpu, (uint32_t)(region->page + offset), 0, 0);
    if (cycle < 0 || (uint64_t)cycle < timer->anchor_cycle)
        return -1;
    uint64_t count = timer->anchor_count;
    if (timer->enabled) {
        uint64_t ticks = ((uint64_t)cycle - timer->anchor_cycle) / ((uint64_t)timer->psc + 1u);
        count = (count + ticks) % ((uint64_t)timer->arr + 1u);
    }
    return (int64_t)count;
}

uint64_t fr_mmio_read(void *uc, uint64_t offset, unsigned size, void *user)
{
    fr_region *region = user;
    unsigned slot = (unsigned)(offset >> 10) & (FR_SLOTS_PER_PAGE - 1);
    uint32_t register_offset = (uint32_t)offset & 0x3FFu;
    if (size == 4) {
        fr_timer *timer = region->timers[slot];
        fr_uart *uart = region->uarts[slot];
        if (timer != NULL && register_offset == FR_TIMER_CNT) {
            int64_t count = timer_count(region, timer, offset);
            if (count >= 0) {
                region->native_accesses++;
                return (uint64_t)count;
            }
        } else if (uart != NULL && (register_offset == FR_UART_SR ||
                                    register_offset == FR_UART_CR)) {
            region->native_accesses++;
            return register_offset == FR_UART_SR ? uart->sr : uart->cr;
        }
    }
    region->python_accesses++;
    return region->py_read(uc, offset, size, NULL);
}

/* Uart._write_dr for a byte that goes to the empty holding register: 1 when served. */
static int uart_write_dr(fr_region *region, fr_uart *uart, uint64_t offset, uint32_t value)
{
    if (!(uart->cr & FR_UART_TE) || !uart->shifter_busy || uart->holding_full ||
        uart->log_len >= FR_UART_LOG || *region->replay_flag)
        return 0;
    int64_t cycle = region->locate(region->cpu, (uint32_t)(region->page + offset), 1, value);
    if (cycle < 0)
        return 0;
    uart->log_cycles[uart->log_len] = (uint64_t)cycle;
    uart->log_bytes[uart->log_len++] = value & 0xFFu;
    uart->holding = value & 0xFFu;
    uart->holding_full = 1;
    uart->sr &= ~(FR_UART_TC | FR_UART_TXE);
    return 1;
}

/* BasicTimer's CCR1 word write and _schedule_match at the write's exact cycle: 1 when
   served. The match (or none) waits in the record for Python to adopt; the sequence is
   drawn here, as the scheduler would draw it at the write. */
static int timer_write_ccr1(fr_region *region, fr_timer *timer, uint64_t offset,
                            uint32_t value)
{
    if (!timer->alarm_ok || !timer->count_ok || *region->replay_flag)
        return 0;
    int64_t located = region->locate(region->cpu, (uint32_t)(region->page + offset), 1, value);
    if (located < 0 || (uint64_t)located < timer->anchor_cycle)
        return 0;
    uint64_t now = (uint64_t)located;
    timer->ccr1 = value;
    timer->match_new = 1;
    timer->match_live = 0;
    timer->wake_cycle = FR_NONE;
    *timer->adopt_flag = 1;
    uint64_t target = value, top = timer->arr;
    if (!timer->cc1ie || target == 0 || !timer->enabled || target > top)
        return 1;
    uint64_t prescale = (uint64_t)timer->psc + 1u, period = top + 1u;
    uint64_t elapsed = now - timer->anchor_cycle;
    uint64_t count = ((uint64_t)timer->anchor_count + elapsed / prescale) % period;
    uint64_t counts = (target + period - count) % period;
    uint64_t cycle = now - elapsed % prescale + (counts ? counts : period) * prescale;
    if (cycle >= timer->overflow_cycle)
        return 1;  /* planned at that overflow */
    timer->match_live = 1;
    timer->match_cycle = timer->wake_cycle = cycle;
    timer->match_sequence = (*timer->sequence_counter)++;
    timer->draws++;
    if (cycle < *timer->deadline)
        *timer->deadline = cycle;  /* MmioAccesses._stop_for_new_events */
    return 1;
}

/* BasicTimer._on_match, for the native wake (a source's fire): the match logged, the
   waiting SR clears applied, CC1IF set; the exception to pend, or -1. The match stays to
   be adopted (none live), so Python's timer drops the one it lent. */
int32_t fr_alarm_fire(void *record, uint64_t cycle, uint64_t *sequence_counter,
                      uint64_t horizon)
{
    fr_timer *timer = record;
    (void)sequence_counter, (void)horizon;
    if (timer->match_log_len == timer->match_log_cap)
        return SOURCE_NOT_FIRED;
    timer->match_log[timer->match_log_len++] = cycle;
    timer->sr &= ~timer->pending_clear;
    timer->pending_clear = 0;
    timer->sr |= FR_TIMER_CC1IF;
    timer->match_live = 0;
    timer->wake_cycle = FR_NONE;
    timer->match_new = 1;
    return timer->wake_irq;
}

/* Uart._tx_done, for the native wake (a source's fire): the frame logged for Python's
   sinks, the held byte started back to back (its end drawn as the scheduler would) with
   TXE set, else TC set; the exception to pend (TXEIE, TCIE), or -1. */
int32_t fr_uart_tx_fire(void *record, uint64_t cycle, uint64_t *sequence_counter,
                        uint64_t horizon)
{
    fr_uart *uart = record;
    (void)horizon;
    if (uart->tx_log_len == FR_UART_TX_LOG)
        return SOURCE_NOT_FIRED;
    uart->tx_log_cycles[uart->tx_log_len] = cycle;
    uart->tx_log_bytes[uart->tx_log_len++] = uart->shifter;
    uint32_t enable;
    if (uart->holding_full) {
        uart->shifter = uart->holding;
        uart->holding_full = 0;
        uart->tx_cycle = cycle + uart->frame_cycles;
        uart->tx_sequence = (*sequence_counter)++;
        uart->sr |= FR_UART_TXE;
        enable = uart->cr & FR_UART_TXEIE;
    } else {
        uart->shifter_busy = 0;
        uart->tx_cycle = FR_NONE;
        uart->sr |= FR_UART_TC;
        enable = uart->cr & FR_UART_TCIE;
    }
    return enable ? uart->wake_irq : -1;
}

void fr_mmio_write(void *uc, uint64_t offset, unsigned size, uint64_t value, void *user)
{
    fr_region *region = user;
    unsigned slot = (unsigned)(offset >> 10) & (FR_SLOTS_PER_PAGE - 1);
    fr_timer *timer = region->timers[slot];
    fr_uart *uart = region->uarts[slot];
    if (timer != NULL && size == 4 && (offset & 0x3FFu) == FR_TIMER_SR) {
        timer->pending_clear |= (uint32_t)value;
        region->native_accesses++;
        return;
    }
    if (timer != NULL && size == 4 && (offset & 0x3FFu) == FR_TIMER_CCR1 &&
        timer_write_ccr1(region, timer, offset, (uint32_t)value)) {
        region->native_accesses++;
        return;
    }
    if (uart != NULL && size == 4 && (offset & 0x3FFu) == FR_UART_DR &&
        uart_write_dr(region, uart, offset, (uint32_t)value)) {
        region->native_accesses++;
        return;
    }
    region->python_accesses++;
    region->py_write(uc, offset, size, value, NULL);
}
