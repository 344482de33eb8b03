# cosim firmware: test programs and examples for the generic Cortex-M boards.
#
#   make [BUILD=<dir>]        build every ELF: $(BUILD)/<board>/<group>/<prog>.elf (+ .map)
#   make list                 print the ELF paths, one per line
#   make host-semantics       host build of tests/semantics.c -> $(BUILD)/host/semantics
#   make host-fpu             host build of tests/fpu.c       -> $(BUILD)/host/fpu
#   make check-qemu           run the generic-m3 sanity programs on qemu-system-arm
#   make clean
#
# BUILD defaults to ../build/firmware (relative to this directory); relative values are
# taken relative to this directory too.

BUILD   ?= ../build/firmware
# Made absolute, so that `make list` prints paths usable from any directory.
override BUILD := $(abspath $(BUILD))
CROSS   ?= arm-none-eabi-
ARM_CC  := $(CROSS)gcc
HOST_CC ?= cc
QEMU    ?= qemu-system-arm

MAKEFLAGS += --no-builtin-rules
.SUFFIXES:

BOARDS := generic-m3 generic-m4f generic-m0

CPU.generic-m3  := -mcpu=cortex-m3 -mthumb
CPU.generic-m4f := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
CPU.generic-m0  := -mcpu=cortex-m0 -mthumb

# ---- programs (group/name); sources default to <group>/<name>.c ----
FAULTS := fault_read_unmapped fault_write_unmapped fault_fetch_unmapped \
          fault_undefined fault_unaligned fault_exc_return \
          fault_stack_overflow fault_with_handler
TESTS    := semantics fpu cycles branch_exits systick wfi exceptions exc_frames lockstep debug_target pwm_rc uart_echo encoder profile_target $(FAULTS)
EXAMPLES := demo compute alu_bound control_loop mmio_bench
PROGS    := $(addprefix tests/,$(TESTS)) $(addprefix examples/,$(EXAMPLES))

SRCS.tests/cycles     := tests/cycles.c tests/cycles.S
SRCS.tests/branch_exits := tests/branch_exits.c tests/branch_exits.S
SRCS.tests/exceptions := tests/exceptions.c tests/exceptions_asm.S
srcs_of = $(or $(SRCS.$(1)),$(1).c)

# Per-source extra compiler flags (stem = source path without extension).
# fpu: no contraction of a*b+c into FMA and sqrtf as a plain instruction, so the
# target and the host compute bit-identical results.
FPU_FLAGS        := -ffp-contract=off -fno-math-errno
CFLAGS.tests/fpu := $(FPU_FLAGS)
# debug_target: every local in memory, so a debugger can print it at any line.
CFLAGS.tests/debug_target := -O0

# ---- which programs go on which board ----
# Every program builds for generic-m3 and generic-m4f, except those needing the FPU.
FLOAT_ONLY := tests/fpu
# generic-m0 (ARMv6-M, Thumb-1): only programs that need no Thumb-2 instruction and
# no ARMv7-M-only system feature (BASEPRI, DWT, UDIV, CFSR/HFSR).
THUMB1_OK  := tests/semantics tests/systick tests/wfi \
              tests/fault_read_unmapped tests/fault_write_unmapped \
              tests/fault_fetch_unmapped tests/fault_undefined tests/fault_unaligned \
              tests/fault_exc_return tests/fault_stack_overflow \
              examples/demo examples/compute examples/alu_bound

PROGS.generic-m3  := $(filter-out $(FLOAT_ONLY),$(PROGS))
PROGS.generic-m4f := $(PROGS)
PROGS.generic-m0  := $(filter $(THUMB1_OK),$(PROGS))

# ---- feature fragments ----
# Each feature folder may add boards and programs in its own build.mk (for example
# `PROGS.generic-m4f += demos/damper`, `BOARDS += cosim-uno`), so features never edit
# this file's lists. Fragments are read in a fixed (sorted) order.
include $(sort $(wildcard */build.mk))

# ---- flags ----
COMMON_SRCS := common/startup.c common/semihost.c
WARN     := -Wall -Wextra
CFLAGS   := -g -O2 -ffunction-sections -fdata-sections $(WARN)
CPPFLAGS  = -Iinclude -Icommon -Iboards/$(1)
ASFLAGS  := -g
LDFLAGS  := --specs=nano.specs --specs=nosys.specs -nostartfiles -Wl,--gc-sections -Lcommon

objs_of = $(patsubst %,$(BUILD)/$(1)/obj/%.o,$(call srcs_of,$(2)) $(COMMON_SRCS))

ELFS := $(foreach b,$(BOARDS),$(foreach p,$(PROGS.$(b)),$(BUILD)/$(b)/$(p).elf))

.PHONY: all list host host-semantics host-fpu check-qemu clean
.DELETE_ON_ERROR:
.DEFAULT_GOAL := all

all: $(ELFS)

list:
	@$(foreach e,$(ELFS),echo '$(e)';)

# Compile rules for one board ($(1)). Objects are <src>.o (cycles.c.o, cycles.S.o).
define board_rules
$(BUILD)/$(1)/obj/%.c.o: %.c Makefile
	@mkdir -p $$(@D)
	$(ARM_CC) $(CPU.$(1)) $(call CPPFLAGS,$(1)) $(CFLAGS) $$(CFLAGS.$$*) -MMD -MP -c $$< -o $$@

$(BUILD)/$(1)/obj/%.S.o: %.S Makefile
	@mkdir -p $$(@D)
	$(ARM_CC) $(CPU.$(1)) $(call CPPFLAGS,$(1)) $(ASFLAGS) -MMD -MP -c $$< -o $$@
endef

# Link rule for one program ($(2)) on one board ($(1)); the map file sits next to the ELF.
define prog_rule
$(BUILD)/$(1)/$(2).elf: $(call objs_of,$(1),$(2)) boards/$(1)/board.ld common/sections.ld
	@mkdir -p $$(@D)
	$(ARM_CC) $(CPU.$(1)) $(LDFLAGS) -Tboards/$(1)/board.ld -Wl,-Map=$$(@:.elf=.map) \
		-o $$@ $(call objs_of,$(1),$(2))
endef

$(foreach b,$(BOARDS),$(eval $(call board_rules,$(b))))
$(foreach b,$(BOARDS),$(foreach p,$(PROGS.$(b)),$(eval $(call prog_rule,$(b),$(p)))))

# ---- host reference builds (same sources, plain C, printf) ----
HOST_CFLAGS := -O2 $(WARN)

host: host-semantics host-fpu
host-semantics: $(BUILD)/host/semantics
host-fpu: $(BUILD)/host/fpu

$(BUILD)/host/semantics: tests/semantics.c Makefile
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) -MMD -MP -o $@ $<

$(BUILD)/host/fpu: tests/fpu.c Makefile
	@mkdir -p $(@D)
	$(HOST_CC) $(HOST_CFLAGS) $(FPU_FLAGS) -MMD -MP -o $@ $< -lm

# ---- QEMU sanity run (lm3s6965evb has the generic-m3 memory map) ----
# Semihosting output goes to stdout through a chardev (by default QEMU prints it on
# stderr). -icount with sleep=off makes SysTick waits and WFI take no wall time.
# QEMU's DWT reads as zero, so cycle counts print as 0 there.
QEMU_PROGS := tests/semantics tests/cycles tests/systick tests/wfi tests/exceptions \
              examples/demo examples/compute examples/alu_bound
QEMU_RUN   := $(QEMU) -M lm3s6965evb -nographic -serial null -monitor none \
              -chardev stdio,id=semi -semihosting-config enable=on,target=native,chardev=semi \
              -icount shift=0,sleep=off -kernel

check-qemu: $(foreach p,$(QEMU_PROGS),$(BUILD)/generic-m3/$(p).elf) $(BUILD)/host/semantics
	@set -e; for p in $(QEMU_PROGS); do \
		echo "== generic-m3/$$p"; \
		timeout 120 $(QEMU_RUN) $(BUILD)/generic-m3/$$p.elf 2>/dev/null || \
			{ echo "$$p: exit code $$?"; exit 1; }; \
	done
	@timeout 60 $(QEMU_RUN) $(BUILD)/generic-m3/tests/semantics.elf 2>/dev/null \
		> $(BUILD)/host/semantics.qemu.txt
	@$(BUILD)/host/semantics > $(BUILD)/host/semantics.host.txt
	@cmp $(BUILD)/host/semantics.qemu.txt $(BUILD)/host/semantics.host.txt && \
		echo "semantics: generic-m3 on QEMU == host build"

clean:
	rm -rf $(addprefix $(BUILD)/,$(BOARDS) host)

ALL_OBJS := $(sort $(foreach b,$(BOARDS),$(foreach p,$(PROGS.$(b)),$(call objs_of,$(b),$(p)))))
-include $(ALL_OBJS:.o=.d) $(BUILD)/host/semantics.d $(BUILD)/host/fpu.d
