/*
 * Paper 000's controller tick as ONE call: tick_000 (derive/schemes/ticks.py), the fused
 * contact -> force_loop -> decoupled_control on one evaluation of the robot model, for any task
 * that generates it (tasks/panda_rod.toml, tasks/panda_plane.toml). The same loop as
 * rod_loop.c (its three calls), with the same gains, metrics and synthetic sensor.
 *
 * The one input that differs: rod_loop.c forms the motion command from this tick's contact
 * outputs, theta_dot_prime_u = -40 theta - T_dot_beta, between the calls. The fused tick
 * computes theta and T_dot_beta inside, after its inputs are fixed, so this loop uses the
 * previous tick's outputs (zero at the first tick): the damping term acts on a relative
 * velocity one tick (1 ms) old: a pure delay, a phase lag of 40 rad/s x 1 ms = 0.04 rad
 * (2.3 deg) at the damping's crossover; and the synthetic wrench N alpha_d uses the previous
 * tick's N, so alpha_meas follows alpha_d to within N's change over one tick. A controller that
 * must act on this tick's theta keeps the three calls, or computes theta = J q_dot - v_e
 * itself (J from the task's jacobian function) before the tick.
 *
 * What goes to the drives: tau on a status >= 0, tau_safe on a refusal (status < 0), as in
 * rod_loop.c; static buffers only.
 *
 *   make fused TASK=panda_rod   # builds and runs build/fused_panda_rod
 */
#define _POSIX_C_SOURCE 200809L

#include "task_names.h"

#if U(_TICK_000_AVAILABLE) + 0 == 0
#error "fused_loop.c (make fused) needs the task's tick_000 function (<TASK>_TICK_000_AVAILABLE is not defined); generate tick_000 (e.g. TASK=panda_rod)"
#else

#include <stdlib.h>
#include <string.h>

#include "embed_task.h"

#define R U(_TICK_000_IN_ALPHA_D_LEN)      /* contacts: columns of N */
#define ROWS U(_TICK_000_OUT_N_ROWS)       /* 6: rows of N, wrenches and twists */
#define NDIAG(m) U(EMBED_CAT(m, _ROWS))    /* size of a square metric */
#define LEN(port) U(EMBED_CAT(port, _LEN))

EMBED_ASSERT(z_state, LEN(_TICK_000_IN_Z) == LEN(_TICK_000_OUT_Z_NEXT));
EMBED_ASSERT(theta_len, LEN(_TICK_000_IN_THETA_DOT_PRIME_U) == LEN(_TICK_000_OUT_THETA));
EMBED_ASSERT(tau_0_len, LEN(_TICK_000_IN_TAU_0) == NV);

static FN(_tick_000_in) in;
static FN(_tick_000_out) out;
static FN(_tick_000_workspace) work;
static double angles[NJOINTS];
static double drive[NV];  /* the torque sent to the drives this tick */

/* tau on a status >= 0, tau_safe on a refusal; returns 1 on a refusal. */
static int apply_torque(long tick, int status) {
  static int logged[8];
  int i;
  const double* source = status >= 0 ? out.tau : out.tau_safe;
  for (i = 0; i < NV; ++i) drive[i] = source[i];
  if (status > 0 && status < 8 && !logged[status]) {
    logged[status] = 1;
    fprintf(stderr, "tick %ld: tick_000 degraded, status %d (tau kept)\n", tick, status);
  }
  return status < 0;
}

int main(int argc, char** argv) {
  long ticks = argc > 1 ? atol(argv[1]) : 500;
  long k, worst = 0, total = 0;
  int i, j, status;
  struct timespec next, t0, t1;
  double checksum = 0.0, dt = 1.0 / RATE_HZ;

  if (ticks <= 0) ticks = 500;
  print_joint_table();
  printf("contacts: r = %d\n", R);
  for (i = 0; i < NDIAG(_TICK_000_IN_LAMBDA_0O); ++i)  /* the held object's inertia: a rod */
    in.Lambda_0o[i * (NDIAG(_TICK_000_IN_LAMBDA_0O) + 1)] = i < 3 ? 0.4 : 0.00834;
  for (i = 0; i < NDIAG(_TICK_000_IN_A); ++i) {  /* filter metrics A = B = 1 */
    in.A[i * (NDIAG(_TICK_000_IN_A) + 1)] = 1.0;
    in.B[i * (NDIAG(_TICK_000_IN_B) + 1)] = 1.0;
  }
  for (j = 0; j < R; ++j) {  /* per contact: desired force (10 N, 8 N, ...) and PI gains */
    in.alpha_d[j] = 10.0 / (1.0 + 0.25 * j);
    in.k_p[j] = 0.2;
    in.k_i[j] = 5.0;
  }
  in.dt[0] = dt;  /* v_e = 0, Phi_e = 0, b_e = 0: a fixed rigid environment (static zeros) */
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (k = 0; k < ticks; ++k) {
    double t = (double)k / RATE_HZ;
    for (i = 0; i < NJOINTS; ++i) {
      double rate;
      joint_trajectory(i, t, 2.0, 0.01, &angles[i], &rate);
      in.q_dot[JOINTS[i].idx_v] = rate;
    }
    status = FN(_q_from_angles)(angles, in.q);
    if (status != STATUS(OK)) {
      fprintf(stderr, "tick %ld: q_from_angles status %d\n", k, status);
      return 1;
    }
    for (i = 0; i < ROWS; ++i) {  /* synthetic sensor: N alpha_d on the previous tick's N */
      in.f_meas[i] = 0.0;
      for (j = 0; j < R; ++j) in.f_meas[i] += out.N[i + ROWS * j] * in.alpha_d[j];
    }
    for (i = 0; i < LEN(_TICK_000_IN_THETA_DOT_PRIME_U); ++i)  /* the previous tick's theta */
      in.theta_dot_prime_u[i] = -40.0 * out.theta[i] - out.T_dot_beta[i];
    for (i = 0; i < NV; ++i) in.tau_0[i] = -5.0 * in.q_dot[i];  /* joint damping */
    clock_gettime(CLOCK_MONOTONIC, &t0);
    status = FN(_tick_000_eval)(&in, &out, &work);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    if (apply_torque(k, status)) {
      fprintf(stderr, "tick %ld: tick_000 refused (status %d), tau_safe applied\n", k, status);
      return 1;
    }
    memcpy(in.z, out.z_next, sizeof in.z);  /* the integrator state is explicit */
    total += elapsed_ns(&t0, &t1);
    if (elapsed_ns(&t0, &t1) > worst) worst = elapsed_ns(&t0, &t1);
    checksum += drive[0] + out.alpha_meas[0];
    add_ns(&next, PERIOD_NS);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
  }
  printf("%ld ticks at %ld Hz: fused tick_000 mean %.2f us, worst %.2f us; checksum %.9g\n",
         ticks, RATE_HZ, total / 1e3 / ticks, worst / 1e3, checksum);
  printf("alpha_meas:");
  for (j = 0; j < R; ++j) printf(" %.6g", out.alpha_meas[j]);
  printf(" (alpha_d:");
  for (j = 0; j < R; ++j) printf(" %.6g", in.alpha_d[j]);
  printf(")\n");
  return 0;
}

#endif /* the task has tick_000 */
