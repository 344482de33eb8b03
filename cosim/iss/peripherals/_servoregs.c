/*
 * The servo demodulator's registers served in C (cosim/iss/peripherals/servo_demod.py).
 *
 * The registers change only at servo marks, which Python handles; between marks the
 * firmware's accesses (SR read and clear, TRACK and PES reads: four a mark) need no
 * exact instant and touch nothing but these words. Unicorn calls sv_mmio_read and
 * sv_mmio_write for the device's page: aligned word reads of the eight registers and
 * word writes of SR (write one to clear) are served from the record below, which is
 * the device's state itself (Python reads and writes the same fields), so there is
 * nothing to fold in later. Every other access (a CR write, a sub-word access, an
 * address outside the window, another device on the page) goes to the Python callback
 * unchanged. No time is read or kept here.
 */
#include <stddef.h>
#include <stdint.h>

#define SV_CR 0x00u
#define SV_SR 0x04u
#define SV_WINDOW 0x20u
#define SV_SR_BITS 0x3u             /* MARK, OVR */

typedef uint64_t (*py_read_fn)(void *uc, uint64_t offset, unsigned size, void *user);
typedef void (*py_write_fn)(void *uc, uint64_t offset, unsigned size, uint64_t value,
                            void *user);

/* Mirrored field for field by ServoRegisters in servo_demod.py. */
typedef struct {
    py_read_fn py_read;             /* set by RawCallbacks.map_mmio */
    py_write_fn py_write;
    uint64_t window;                /* the device's base address less its page's */
    uint32_t words[SV_WINDOW / 4];  /* CR SR TRACK PES COUNT PERIOD MARKS STAMP */
    uint64_t native_accesses, python_accesses;
} sv_region;

uint64_t sv_sizeof_region(void) { return sizeof(sv_region); }

uint64_t sv_mmio_read(void *uc, uint64_t offset, unsigned size, void *user)
{
    sv_region *region = user;
    uint64_t at = offset - region->window;  /* wraps past the window when below it */
    if (size == 4 && at < SV_WINDOW && !(at & 3u)) {
        region->native_accesses++;
        return region->words[at >> 2];
    }
    region->python_accesses++;
    return region->py_read(uc, offset, size, NULL);
}

void sv_mmio_write(void *uc, uint64_t offset, unsigned size, uint64_t value, void *user)
{
    sv_region *region = user;
    if (size == 4 && offset - region->window == SV_SR) {
        region->words[SV_SR >> 2] &= ~((uint32_t)value & SV_SR_BITS);
        region->native_accesses++;
        return;
    }
    region->python_accesses++;
    region->py_write(uc, offset, size, value, NULL);
}
