/*
 * Embedding example: a generated task's `dynamics` in a fixed-rate control loop.
 *
 * Plain C99 plus the POSIX monotonic clock; links the generated files and libm, nothing else
 * (no Python, no Pinocchio, no allocation: every buffer below is static). Generic over the
 * task: sizes, the joint table and the status codes all come from the generated header.
 *
 *   make TASK=panda run        # builds build/embed_panda from ../../generated/panda, 500 ticks
 *   ./build/embed_panda 500    # 500 ticks at 1 kHz
 *
 * The build defines TASK (panda) and TASK_UPPER (PANDA); see embed_task.h.
 */
#define _POSIX_C_SOURCE 200809L

#include <stdlib.h>

#include "embed_task.h"

#define DYN(suffix) FN(EMBED_CAT(_dynamics, suffix))
#define DYN_LEN(port) U(EMBED_CAT(_DYNAMICS_, EMBED_CAT(port, _LEN)))

EMBED_ASSERT(q_len, DYN_LEN(IN_Q) == NQ);
EMBED_ASSERT(q_dot_len, DYN_LEN(IN_Q_DOT) == NV);

static DYN(_in) in;
static DYN(_out) out;
static DYN(_workspace) work;
static double angles[NJOINTS];   /* one angle (rad) or position (m) per joint, table order */
static double angles_back[NJOINTS];

/* 1 if every output of a refused call is zero, as the status contract says. */
static int outputs_zero(void) {
  int k, nonzero = 0;
  for (k = 0; k < DYN_LEN(OUT_M); ++k) nonzero |= out.M[k] != 0.0;
  for (k = 0; k < DYN_LEN(OUT_H); ++k) nonzero |= out.h[k] != 0.0;
  for (k = 0; k < DYN_LEN(OUT_G); ++k) nonzero |= out.g[k] != 0.0;
  for (k = 0; k < DYN_LEN(OUT_OMF); ++k) nonzero |= out.oMf[k] != 0.0;
  for (k = 0; k < DYN_LEN(OUT_J); ++k) nonzero |= out.J[k] != 0.0;
  for (k = 0; k < DYN_LEN(OUT_J_DOT_Q_DOT); ++k) nonzero |= out.J_dot_q_dot[k] != 0.0;
  return !nonzero;
}

int main(int argc, char** argv) {
  long ticks = argc > 1 ? atol(argv[1]) : 500;
  long k, worst_eval = 0, worst_late = 0, total_eval = 0;
  int i, status;
  struct timespec next, t0, t1;
  double checksum = 0.0, round_trip = 0.0;

  if (ticks <= 0) ticks = 500;
  print_joint_table();
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (k = 0; k < ticks; ++k) {
    double t = (double)k / RATE_HZ;
    /* One smooth angle per joint inside its limits; q in Pinocchio's layout from the angles
       (cos, sin for a continuous joint), q_dot at each joint's velocity index. */
    for (i = 0; i < NJOINTS; ++i) {
      double rate;
      joint_trajectory(i, t, 3.141592653589793, 0.3, &angles[i], &rate);
      in.q_dot[JOINTS[i].idx_v] = rate;
    }
    status = FN(_q_from_angles)(angles, in.q);
    if (status != STATUS(OK)) {
      fprintf(stderr, "tick %ld: q_from_angles status %d\n", k, status);
      return 1;
    }
    if (k == 0) {
      printf("q at tick 0:");
      for (i = 0; i < NQ; ++i) printf(" %.17g", in.q[i]);
      printf("\n");
      FN(_angles_from_q)(in.q, angles_back);
      for (i = 0; i < NJOINTS; ++i) round_trip = fmax(round_trip, fabs(angles_back[i] - angles[i]));
    }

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
  if (round_trip > 1e-12) {
    fprintf(stderr, "angles_from_q(q_from_angles(a)) differs from a by %g\n", round_trip);
    return 1;
  }

  /* A non-finite input is refused: negative status, every output zero. */
  in.q[0] = NAN;
  status = DYN(_eval)(&in, &out, &work);
  if (status != STATUS(NONFINITE_INPUT) || !outputs_zero()) {
    fprintf(stderr, "non-finite input was not refused (status %d)\n", status);
    return 1;
  }

  printf("%ld ticks at %ld Hz: dynamics mean %.2f us, worst %.2f us; worst wake-up lateness "
         "%.1f us; checksum %.12g; NaN input -> status %d\n",
         ticks, RATE_HZ, total_eval / 1e3 / ticks, worst_eval / 1e3, worst_late / 1e3, checksum,
         status);
  return 0;
}
