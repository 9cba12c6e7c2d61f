/* Reset and vector table for a bare Cortex-M7 (ARMv7-M): enable the FPU, copy .data, zero
   .bss, paint the stack (main.c measures the tick's stack from it), run main, exit through
   semihosting with its status. Any fault ends the run with status 3. */
#include "semihost.h"

#define STACK_PAINT 0xA5A5A5A5ul

extern unsigned long _sidata[], _sdata[], _edata[], _sbss[], _ebss[];
extern unsigned long _stack_bottom[], _stack_top[];
int main(void);
void Reset_Handler(void);
void hg_start(void);
void hg_fault(void);

typedef void (*hg_handler)(void);

/* Initial stack pointer, then reset, NMI, HardFault, MemManage, BusFault, UsageFault. */
__attribute__((section(".vectors"), used)) const hg_handler hg_vectors[16] = {
  (hg_handler)(unsigned long)_stack_top, Reset_Handler, hg_fault, hg_fault, hg_fault, hg_fault,
  hg_fault, 0, 0, 0, 0, hg_fault, hg_fault, 0, hg_fault, hg_fault};

/* CPACR (0xE000ED88): full access to CP10 and CP11, the FPU, before any floating-point
   instruction runs (ARMv7-M ARM, B3.2.20); in assembly so that no compiled code precedes it. */
__attribute__((naked)) void Reset_Handler(void) {
  __asm__ volatile(
      "ldr r0, =0xE000ED88\n"
      "ldr r1, [r0]\n"
      "orr r1, r1, #(0xF << 20)\n"
      "str r1, [r0]\n"
      "dsb\n"
      "isb\n"
      "b hg_start\n");
}

void hg_start(void) {
  unsigned long *src = _sidata, *dst = _sdata, *p;
  unsigned long sp;
  while (dst < _edata) *dst++ = *src++;
  for (dst = _sbss; dst < _ebss; ++dst) *dst = 0;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  for (p = _stack_bottom; (unsigned long)p < sp - 64; ++p) *p = STACK_PAINT;
  semihost_exit(main());
}

/* The lowest address of the stack written since reset (its paint disturbed). */
unsigned long hg_stack_low_water(void) {
  const unsigned long* p = _stack_bottom;
  while (p < _stack_top && *p == STACK_PAINT) ++p;
  return (unsigned long)p;
}

void hg_fault(void) {
  semihost_write0("fault\n");
  semihost_exit(3);
}
