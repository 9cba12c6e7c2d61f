# Builds the embedding example against one generated task folder, with nothing but a C99
# compiler and libm.   make [TASK=panda] [TICKS=500] run;   make rod (paper 000's tick)
TASK ?= panda
TICKS ?= 500
GEN ?= ../../generated/$(TASK)
CC ?= cc
CFLAGS ?= -std=c99 -O2 -pedantic -Wall -Wextra -Werror

BIN := build/embed_$(TASK)
TASK_UPPER := $(shell echo $(TASK) | tr a-z A-Z)

all: $(BIN)

$(BIN): main.c $(GEN)/$(TASK).c $(GEN)/$(TASK).h
	mkdir -p build
	$(CC) $(CFLAGS) -I$(GEN) -DTASK=$(TASK) -DTASK_UPPER=$(TASK_UPPER) '-DTASK_HEADER="$(TASK).h"' \
		main.c $(GEN)/$(TASK).c -o $@ -lm

run: $(BIN)
	./$(BIN) $(TICKS)

# Paper 000's controller tick for tasks/panda_rod.toml (contact, force loop, decoupled control).
ROD_GEN ?= ../../generated/panda_rod
build/rod_loop: rod_loop.c $(ROD_GEN)/panda_rod.c $(ROD_GEN)/panda_rod.h
	mkdir -p build
	$(CC) $(CFLAGS) -I$(ROD_GEN) rod_loop.c $(ROD_GEN)/panda_rod.c -o $@ -lm

rod: build/rod_loop
	./build/rod_loop $(TICKS)

clean:
	rm -rf build

.PHONY: all run rod clean
