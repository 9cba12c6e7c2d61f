#include "semihost.h"

#define SYS_WRITE0 0x04
#define SYS_EXIT_EXTENDED 0x20
#define ADP_STOPPED_APPLICATION_EXIT 0x20026

static int semihost_call(int op, const void* arg) {
  register int r0 __asm__("r0") = op;
  register const void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

void semihost_write0(const char* s) { (void)semihost_call(SYS_WRITE0, s); }

void semihost_exit(int status) {
  const unsigned long block[2] = {ADP_STOPPED_APPLICATION_EXIT, (unsigned long)status};
  (void)semihost_call(SYS_EXIT_EXTENDED, block);
  for (;;) {
  }
}
