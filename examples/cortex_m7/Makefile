# One fused tick of a generated task, cross-compiled for a Cortex-M7 with a double-precision FPU
# (arm-none-eabi-gcc, newlib's libm) and run bare-metal under QEMU's mps2-an500 machine, printing
# its outputs through semihosting. The input records come from bench/cortex_m7.py, which also
# runs the same records on the host and compares (python bench/cortex_m7.py --help):
#
#   python bench/cortex_m7.py --ticks panda_rod [--single]   every fused tick of the task:
#                                             inputs (build/<task>_<real>/<tick>/inputs.h),
#                                             build, run, compare, sizes
#   make TASK=panda_rod TICK=tick_000 run     then this build and run alone (its output on
#                                             stderr: QEMU's semihosting console)
#   make ... REAL=float                       casadi_real = float, for fpv5-sp-d16
#
# Debian packages: gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm.
TASK ?= panda_rod
TICK ?= tick_000
REAL ?= double
BUILD ?= build/$(TASK)_$(REAL)
# The task's object is the same for every tick of the task: ticks share BUILD, each links its
# image in its own TICK_BUILD (bench/cortex_m7.py builds task.o once, then the ticks).
TICK_BUILD ?= $(BUILD)/$(TICK)
INPUTS ?= $(TICK_BUILD)/inputs.h
GEN ?= ../../generated/$(TASK)

CC := arm-none-eabi-gcc
QEMU := qemu-system-arm
ARCH := -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb
# The generated code's own flags (-std=c99 keeps -ffp-contract=off: no fused multiply-adds, so
# the rounding matches the host's), with sections per function for --gc-sections.
CFLAGS := -std=c99 -O2 -pedantic -Wall -Wextra -Werror -ffunction-sections -fdata-sections \
          -fstack-usage
ifeq ($(REAL),float)
# casadi_real = float, the math calls' float forms and single-precision constants, for a
# Cortex-M7 with the single-precision FPU (fpv5-sp-d16; QEMU's M7 runs it): no double
# arithmetic is left in the generated code (bench/cortex_m7.py checks for soft-float calls).
ARCH := -mcpu=cortex-m7 -mfpu=fpv5-sp-d16 -mfloat-abi=hard -mthumb
REAL_FLAGS := -DHYBRIDGEN_SINGLE_PRECISION -fsingle-precision-constant
else ifneq ($(REAL),double)
$(error REAL must be double or float)
endif
LDFLAGS := -T mps2_an500.ld -nostartfiles -Wl,--gc-sections -Wl,-Map=$(TICK_BUILD)/tick.map
LDLIBS := -lm -lc -lgcc
QEMU_FLAGS := -machine mps2-an500 -nographic -monitor none -serial none \
              -semihosting-config enable=on,target=native

.PHONY: all object run clean

all: $(TICK_BUILD)/tick.elf

object: $(BUILD)/task.o

$(BUILD)/task.o: $(GEN)/$(TASK).c $(GEN)/$(TASK).h
	mkdir -p $(BUILD)
	$(CC) $(ARCH) $(CFLAGS) $(REAL_FLAGS) -I$(GEN) -c $< -o $@

$(TICK_BUILD)/tick.elf: main.c startup.c semihost.c semihost.h mps2_an500.ld $(BUILD)/task.o \
                         $(INPUTS)
	mkdir -p $(TICK_BUILD)
	$(CC) $(ARCH) $(CFLAGS) $(REAL_FLAGS) -I$(GEN) -I. -DTASK=$(TASK) -DTICK=$(TICK) \
	  -DHG_INPUTS='"$(abspath $(INPUTS))"' -c main.c -o $(TICK_BUILD)/main.o
	$(CC) $(ARCH) $(CFLAGS) -c startup.c -o $(TICK_BUILD)/startup.o
	$(CC) $(ARCH) $(CFLAGS) -c semihost.c -o $(TICK_BUILD)/semihost.o
	$(CC) $(ARCH) $(LDFLAGS) $(TICK_BUILD)/startup.o $(TICK_BUILD)/semihost.o \
	  $(TICK_BUILD)/main.o $(BUILD)/task.o $(LDLIBS) -o $@

run: $(TICK_BUILD)/tick.elf
	$(QEMU) $(QEMU_FLAGS) -kernel $<

$(INPUTS):
	@echo "examples/cortex_m7: $@ not found; bench/cortex_m7.py writes it (or pass INPUTS=...)" >&2
	@exit 1

clean:
	rm -rf build
