/*
 * Native TLB fill for Unicorn's virtual-TLB mode: decides each page's permissions with no
 * Python on the path. The policy is cosim.iss.memory_map's (its Python fill is the
 * fallback and the reference): flash read/execute, SRAM read/write until code is fetched
 * from a page, which then stays executable (so self-modifying code still invalidates its
 * translations), anything else (peripherals, system space) all permissions so that the
 * access reaches its MMIO callback or the unmapped-access hook.
 *
 * Unicorn refills a peripheral page often (its TLB entry shares an index with SRAM's
 * first page), so this runs about once per interrupt on a control loop; in Python it was
 * one of the larger costs of a control step.
 *
 * Plain shared library loaded with ctypes; uc_reg_read/uc_reg_write arrive as function
 * pointers from the Python binding's own libunicorn. The state layout is mirrored by
 * cosim.iss.memory_map.NativeFillState; keep both in the same order.
 */
#include <stdbool.h>
#include <stdint.h>

#define MEM_FETCH 18      /* UC_MEM_FETCH */
#define PROT_READ 1u
#define PROT_WRITE 2u
#define PROT_EXEC 4u
#define PROT_ALL 7u
#define REG_CPSR 3        /* UC_ARM_REG_CPSR */
#define PAGE_MASK 0xFFFFFC00u  /* QEMU's ARM target page is 1 KiB */
#define IT_STATE_BITS 0x0600FC00u  /* CPSR IT[7:0], split over bits 26:25 and 15:10 */

typedef int (*reg_access_fn)(void *uc, int regid, void *value);

typedef struct {
    uint64_t paddr;
    uint32_t perms;
} tlb_entry;

typedef struct {
    uint32_t flash_base;
    uint32_t flash_end;     /* exclusive */
    uint32_t sram_base;
    uint32_t sram_end;      /* exclusive */
    uint8_t *sram_executable; /* one byte per SRAM page: 1 once code was fetched from it */
    uint64_t fills;
    reg_access_fn reg_read;
    reg_access_fn reg_write;
} fill_state;

bool tf_fill(void *uc, uint64_t address, int access, tlb_entry *entry, void *user_data)
{
    fill_state *s = (fill_state *)user_data;
    uint32_t addr = (uint32_t)address;
    s->fills++;
    if (access != MEM_FETCH) {
        /* 2.1.4 restores CPU state for a data fill and can leak IT bits into the next
           block; a fill happens between instructions, where IT state is zero. */
        uint32_t cpsr = 0;
        if (s->reg_read(uc, REG_CPSR, &cpsr) == 0 && (cpsr & IT_STATE_BITS)) {
            cpsr &= ~IT_STATE_BITS;
            s->reg_write(uc, REG_CPSR, &cpsr);
        }
    }
    uint32_t page = addr & PAGE_MASK;
    entry->paddr = page;
    if (addr >= s->sram_base && addr < s->sram_end) {
        uint8_t *executable = &s->sram_executable[(addr - s->sram_base) >> 10];
        if (access == MEM_FETCH)
            *executable = 1;
        entry->perms = *executable ? PROT_ALL : (PROT_READ | PROT_WRITE);
    } else if (addr >= s->flash_base && addr < s->flash_end) {
        entry->perms = PROT_READ | PROT_EXEC;
    } else {
        entry->perms = PROT_ALL;
    }
    return true;
}
