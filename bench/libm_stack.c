/* The stack of libm's calls that the generated code makes (sin, cos, atan2, sqrt, exp, fabs,
   and their float forms in the single-precision build), on the host's libm: a thread on a
   painted stack calls each over arguments that reach the slow paths (huge arguments of sin and
   cos: the long argument reduction; subnormals; overflow and underflow of exp), and the depth
   reached beyond the same thread with no libm call is printed per function, in bytes.
   derive/stack_usage.py LIBM_STACK_MARGIN must cover the largest (tests/test_header.py).
   Build: cc -std=c99 -O2 libm_stack.c -lm -lpthread -Wl,-z,now (eager binding: a lazily bound
   first call runs the loader's resolver, about 3 kB more on glibc x86-64, on its stack). */
#define _POSIX_C_SOURCE 200112L
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SIZE (64 * 1024)
#define PAINT 0xA5
static volatile double sink;
static volatile float sink_f;
static const double args[] = {0.0, 1e-310, 1e-20, 0.5, 0.7853981633974483, 1.0,
                              3.141592653589793, 10.0, 1e5, 1e8, 1e22, 1e200, 1e300, 1.7e308,
                              -2.5, 700.0, -745.0, 0.6931471805599453};
#define N_ARGS (sizeof args / sizeof args[0])
static const char* names[] = {"sin", "cos", "atan2", "sqrt", "exp", "fabs", "sinf", "cosf",
                              "atan2f", "sqrtf", "expf", "fabsf"};
#define N_FUNCTIONS (sizeof names / sizeof names[0])

static void* calls(void* which_ptr) {
  int which = *(const int*)which_ptr;
  size_t i, j;
  for (i = 0; i < N_ARGS; ++i) {
    for (j = 0; j < N_ARGS; ++j) {
      double x = args[i], y = args[j];
      float xf = (float)x, yf = (float)y;
      switch (which) {
        case 0: sink = sin(x); sink = sin(-x); break;
        case 1: sink = cos(x); sink = cos(-x); break;
        case 2: sink = atan2(x, y); sink = atan2(-x, -y); break;
        case 3: sink = sqrt(x); break;
        case 4: sink = exp(x); sink = exp(-x); break;
        case 5: sink = fabs(-x); break;
        case 6: sink_f = sinf(xf); sink_f = sinf(-xf); break;
        case 7: sink_f = cosf(xf); sink_f = cosf(-xf); break;
        case 8: sink_f = atan2f(xf, yf); sink_f = atan2f(-xf, -yf); break;
        case 9: sink_f = sqrtf(xf); break;
        case 10: sink_f = expf(xf); sink_f = expf(-xf); break;
        case 11: sink_f = fabsf(-xf); break;
        default: break;
      }
    }
  }
  return NULL;
}

static size_t depth(int which) {
  unsigned char* stack = malloc(SIZE);
  pthread_attr_t attr;
  pthread_t thread;
  size_t k;
  if (!stack) exit(1);
  memset(stack, PAINT, SIZE);
  if (pthread_attr_init(&attr) || pthread_attr_setstack(&attr, stack, SIZE) ||
      pthread_create(&thread, &attr, calls, &which) || pthread_join(thread, NULL)) exit(1);
  for (k = 0; k < SIZE && stack[k] == PAINT; ++k) {}
  free(stack);
  return SIZE - k;
}

int main(void) {
  size_t none = depth(-1), f;
  for (f = 0; f < N_FUNCTIONS; ++f) printf("%s %zu\n", names[f], depth((int)f) - none);
  return 0;
}
