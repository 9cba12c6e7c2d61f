# Builds the embedding example against one generated task folder, with nothing but a C99
# compiler and libm.   make [TASK=panda] [TICKS=500] run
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

clean:
	rm -rf build

.PHONY: all run clean
