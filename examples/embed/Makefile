# Builds the embedding examples against one generated task folder, with nothing but a C99
# compiler and libm. TASK names the folder (generated/$(TASK)) for every target.
#
#   make [TASK=panda] [TICKS=500] run    build/embed_$(TASK): the task's dynamics in a 1 kHz loop
#   make tick TASK=panda_rod [TICKS=500] build/tick_$(TASK): paper 000's controller tick
#                                        (contact + force_loop + decoupled_control; a task
#                                        without them stops the build with an #error)
#   make rod                             the same as make tick TASK=panda_rod
#   make fused TASK=panda_rod [TICKS=500] build/fused_$(TASK): the same tick as one call,
#                                        tick_000_pd (fused_loop.c; needs tick_000_pd)
#   make [TASK=...] all | tick_bin | clean
TASK ?= panda
TICKS ?= 500
GEN ?= ../../generated/$(TASK)
CC ?= cc
CFLAGS ?= -std=c99 -O2 -pedantic -Wall -Wextra -Werror

TASK_UPPER := $(shell echo '$(TASK)' | tr a-z A-Z)
DEFINES := -DTASK=$(TASK) -DTASK_UPPER=$(TASK_UPPER)
EMBED_BIN := build/embed_$(TASK)
TICK_BIN := build/tick_$(TASK)
FUSED_BIN := build/fused_$(TASK)
TASK_FILES := $(GEN)/$(TASK).c $(GEN)/$(TASK).h

all: $(EMBED_BIN)

$(EMBED_BIN): main.c embed_task.h task_names.h $(TASK_FILES)
	mkdir -p build
	$(CC) $(CFLAGS) -I$(GEN) $(DEFINES) main.c $(GEN)/$(TASK).c -o $@ -lm

run: $(EMBED_BIN)
	./$(EMBED_BIN) $(TICKS)

$(TICK_BIN): rod_loop.c embed_task.h task_names.h $(TASK_FILES)
	mkdir -p build
	$(CC) $(CFLAGS) -I$(GEN) $(DEFINES) rod_loop.c $(GEN)/$(TASK).c -o $@ -lm

tick_bin: $(TICK_BIN)

$(FUSED_BIN): fused_loop.c embed_task.h task_names.h $(TASK_FILES)
	mkdir -p build
	$(CC) $(CFLAGS) -I$(GEN) $(DEFINES) fused_loop.c $(GEN)/$(TASK).c -o $@ -lm

fused: $(FUSED_BIN)
	./$(FUSED_BIN) $(TICKS)

tick: $(TICK_BIN)
	./$(TICK_BIN) $(TICKS)

# The command the README gives for paper 000's tick.
rod:
	$(MAKE) tick TASK=panda_rod

# A missing task folder: say what to do instead of "No rule to make target".
$(TASK_FILES):
	@echo "examples/embed: $@ not found; generate the task first (make codegen, or" \
	      "python -m hybridgen codegen tasks/$(TASK).toml)" >&2
	@exit 1

clean:
	rm -rf build

.PHONY: all run tick_bin tick rod fused clean
