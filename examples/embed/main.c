/*
 * Embedding example: a generated task's `dynamics` in a fixed-rate control loop.
 *
 * Plain C99 plus the POSIX monotonic clock; links the generated files and libm, nothing else
 * (no Python, no Pinocchio, no allocation: every buffer below is static).
 *
 *   make                      # builds build/embed_panda from ../../generated/panda
 *   ./build/embed_panda 500   # 500 ticks at 1 kHz
 *
 * TASK (the task name, the C prefix), TASK_UPPER (the same in capitals, the prefix of the
 * status macros) and TASK_HEADER ("<task>.h") come from the build.
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include TASK_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define DYN(suffix) CAT(TASK, CAT(_dynamics, suffix))
#define STATUS(name) CAT(TASK_UPPER, CAT(_STATUS_, name))

#define RATE_HZ 1000L
#define PERIOD_NS (1000000000L / RATE_HZ)
#define NQ ((int)(sizeof(((DYN(_in)*)0)->q) / sizeof(double)))
#define NV ((int)(sizeof(((DYN(_in)*)0)->q_dot) / sizeof(double)))

static DYN(_in) in;
static DYN(_out) out;
static DYN(_workspace) work;

static long elapsed_ns(const struct timespec* a, const struct timespec* b) {
  return (b->tv_sec - a->tv_sec) * 1000000000L + (b->tv_nsec - a->tv_nsec);
}

static void add_ns(struct timespec* t, long ns) {
  t->tv_nsec += ns;
  while (t->tv_nsec >= 1000000000L) {
    t->tv_nsec -= 1000000000L;
    t->tv_sec += 1;
  }
}

int main(int argc, char** argv) {
  long ticks = argc > 1 ? atol(argv[1]) : 500;
  long k, worst_eval = 0, worst_late = 0, total_eval = 0;
  int i, status;
  struct timespec next, t0, t1;
  double checksum = 0.0;

  if (ticks <= 0) ticks = 500;
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (k = 0; k < ticks; ++k) {
    double t = (double)k / RATE_HZ;
    /* A smooth joint trajectory: q_i = 0.3 sin(pi t + i), q_dot its derivative. */
    for (i = 0; i < NQ; ++i) in.q[i] = 0.3 * sin(3.141592653589793 * t + i);
    for (i = 0; i < NV; ++i) in.q_dot[i] = 0.3 * 3.141592653589793 * cos(3.141592653589793 * t + i);

    clock_gettime(CLOCK_MONOTONIC, &t0);
    if (elapsed_ns(&next, &t0) > worst_late) worst_late = elapsed_ns(&next, &t0);
    status = DYN(_eval)(&in, &out, &work);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    if (status != STATUS(OK)) {
      fprintf(stderr, "tick %ld: status %d\n", k, status);
      return 1;
    }
    total_eval += elapsed_ns(&t0, &t1);
    if (elapsed_ns(&t0, &t1) > worst_eval) worst_eval = elapsed_ns(&t0, &t1);
    checksum += out.M[0] + out.h[0] + out.J[0];

    add_ns(&next, PERIOD_NS);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
  }

  /* A non-finite input is refused: negative status, every output zero. */
  in.q[0] = NAN;
  status = DYN(_eval)(&in, &out, &work);
  if (status != STATUS(NONFINITE_INPUT) || out.M[0] != 0.0 || out.h[0] != 0.0) {
    fprintf(stderr, "non-finite input was not refused (status %d)\n", status);
    return 1;
  }

  printf("%ld ticks at %ld Hz: dynamics mean %.2f us, worst %.2f us; worst wake-up lateness "
         "%.1f us; checksum %.12g; NaN input -> status %d\n",
         ticks, RATE_HZ, total_eval / 1e3 / ticks, worst_eval / 1e3, worst_late / 1e3, checksum,
         status);
  return 0;
}
