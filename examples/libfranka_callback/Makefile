# Builds the libfranka-shaped callback example (main.cpp) against the generated task
# panda_rod_franka: the generated C as C99, the callback as C++17. NOT linked against libfranka
# (franka_stand_in.h declares the libfranka types it uses).
#
#   make            build/libfranka_callback
#   make clean
GEN ?= ../../generated/panda_rod_franka
CC ?= cc
CXX ?= c++
CFLAGS ?= -std=c99 -O2 -pedantic -Wall -Wextra -Werror
CXXFLAGS ?= -std=c++17 -O2 -pedantic -Wall -Wextra -Werror
BIN := build/libfranka_callback

all: $(BIN)

build/panda_rod_franka.o: $(GEN)/panda_rod_franka.c $(GEN)/panda_rod_franka.h
	mkdir -p build
	$(CC) $(CFLAGS) -I$(GEN) -c $(GEN)/panda_rod_franka.c -o $@

$(BIN): main.cpp franka_stand_in.h build/panda_rod_franka.o
	$(CXX) $(CXXFLAGS) -I. -I$(GEN) main.cpp build/panda_rod_franka.o -o $@ -lm

clean:
	rm -rf build

.PHONY: all clean
