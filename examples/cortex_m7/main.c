/* One fused tick of a generated task on a bare Cortex-M7: evaluates <TASK>_<TICK>_eval on every
   input record of HG_INPUTS (a header bench/cortex_m7.py writes from the bench's valid inputs),
   then prints through semihosting, exactly (the bits of each casadi_real in hex):
     hybridgen-m7 <sizeof casadi_real> <sizeof _in> <sizeof _out> <sizeof _workspace> <stack>
     <status> <out[0]> <out[1]> ...          one line per record, the _out struct flattened
   where <stack> is the most stack, in bytes below main's frame, that the calls used (measured
   on the stack painted at reset). The build defines TASK, TICK and HG_INPUTS. */
#include "semihost.h"

#define HG_STR_(x) #x
#define HG_STR(x) HG_STR_(x)
#define HG_CAT_(a, b) a##b
#define HG_CAT(a, b) HG_CAT_(a, b)
#include HG_STR(TASK.h)
#include HG_INPUTS

/* TK(_eval) -> panda_rod_tick_000_eval */
#define TK(suffix) HG_CAT(HG_CAT(TASK, _), HG_CAT(TICK, suffix))
typedef TK(_in) hg_in;
typedef TK(_out) hg_out;
typedef TK(_workspace) hg_work;
#define HG_OUT_LEN (sizeof(hg_out) / sizeof(casadi_real))

/* The _in struct is HG_IN_LEN casadi_real and nothing else (C99 has no _Static_assert). */
typedef char hg_in_is_flat[sizeof(hg_in) == HG_IN_LEN * sizeof(casadi_real) ? 1 : -1];

unsigned long hg_stack_low_water(void);

static hg_in in;
static hg_out out[HG_RECORDS];
static hg_work work;
static int status[HG_RECORDS];
static char line[24 + 18 * (sizeof(hg_out) / sizeof(casadi_real))];

static char* put_hex(char* p, unsigned long long bits, int digits) {
  int k;
  for (k = digits - 1; k >= 0; --k) *p++ = "0123456789abcdef"[(bits >> (4 * k)) & 0xF];
  return p;
}

static char* put_int(char* p, long v) {
  char digits[24];
  int n = 0;
  unsigned long u = v < 0 ? 0ul - (unsigned long)v : (unsigned long)v;
  if (v < 0) *p++ = '-';
  do digits[n++] = (char)('0' + u % 10); while ((u /= 10) != 0);
  while (n > 0) *p++ = digits[--n];
  return p;
}

static char* put_real(char* p, casadi_real x) {
  unsigned char bytes[sizeof(casadi_real)];
  unsigned long long bits = 0;
  unsigned k;
  const unsigned char* src = (const unsigned char*)&x;
  for (k = 0; k < sizeof(casadi_real); ++k) bytes[k] = src[k];
  for (k = sizeof(casadi_real); k > 0; --k) bits = (bits << 8) | bytes[k - 1];  /* little-endian */
  return put_hex(p, bits, (int)(2 * sizeof(casadi_real)));
}

int main(void) {
  unsigned long sp, used, k, i;
  char* p;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  for (k = 0; k < HG_RECORDS; ++k) {
    casadi_real* dst = (casadi_real*)&in;
    for (i = 0; i < HG_IN_LEN; ++i) dst[i] = hg_inputs[k][i];
    status[k] = TK(_eval)(&in, &out[k], &work);
  }
  used = sp - hg_stack_low_water();  /* before any other call writes below main's frame */
  p = line;
  for (i = 0; i < 4; ++i) {
    const unsigned long field[4] = {sizeof(casadi_real), sizeof(hg_in), sizeof(hg_out),
                                    sizeof(hg_work)};
    if (i == 0) {
      const char* tag = "hybridgen-m7";
      while (*tag) *p++ = *tag++;
    }
    *p++ = ' ';
    p = put_int(p, (long)field[i]);
  }
  *p++ = ' ';
  p = put_int(p, (long)used);
  *p++ = '\n';
  *p = 0;
  semihost_write0(line);
  for (k = 0; k < HG_RECORDS; ++k) {
    const casadi_real* o = (const casadi_real*)&out[k];
    p = put_int(line, status[k]);
    for (i = 0; i < HG_OUT_LEN; ++i) {
      *p++ = ' ';
      p = put_real(p, o[i]);
    }
    *p++ = '\n';
    *p = 0;
    semihost_write0(line);
  }
  return 0;
}
