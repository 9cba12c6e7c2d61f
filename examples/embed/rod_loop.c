/*
 * Embedding example for a paper scheme: one tick of paper 000's decoupled force/motion
 * controller, for any task that generates contact, force_loop and decoupled_control
 * (tasks/panda_rod.toml: the Panda holding a rod on two skew face-vertex contacts):
 *
 *   contact           N(q), T(q), T_dot_beta, theta from the joint state (fixed environment)
 *   force_loop        Fig. 5: filtered wrench -> alpha_meas, PI with alpha_d feed-forward
 *   decoupled_control Eq. (21) with Omega_m(B), Omega_f(A) -> joint torques tau
 *
 * What goes to the drives (apply_torque below): tau on a status >= 0 (0 OK; a positive code is
 * degraded and logged: NEAR_SINGULAR, or SATURATED when tau was clipped to the effort limits,
 * the law's value in tau_unsaturated), and on a refusal (status < 0, every other output zero)
 * tau_safe = g(q) - D q_dot, gravity compensation with joint damping, which the generated
 * function fills whenever q and q_dot are valid. A negative status never sends a zero torque
 * to an arm under gravity.
 *
 * at 1 kHz, with static buffers only. The joint state and the wrench are synthetic here; on a
 * robot they come from the encoders and the wrist sensor, and tau goes to the drives. Sizes
 * (nq, nv, the contact rank r) come from the generated header.
 *
 *   make tick TASK=panda_rod   # builds and runs build/tick_panda_rod from ../../generated/panda_rod
 *   make rod                   # the same
 */
#define _POSIX_C_SOURCE 200809L

#include "task_names.h"

/* In #if an unknown name reads 0: these catch a task generated without the tick's functions. */
#if U(_CONTACT_AVAILABLE) + 0 == 0
#error "rod_loop.c (make tick) needs the task's contact function (<TASK>_CONTACT_AVAILABLE is not defined); generate contact, force_loop and decoupled_control (e.g. TASK=panda_rod)"
#elif U(_FORCE_LOOP_AVAILABLE) + 0 == 0
#error "rod_loop.c (make tick) needs the task's force_loop function (<TASK>_FORCE_LOOP_AVAILABLE is not defined); generate contact, force_loop and decoupled_control (e.g. TASK=panda_rod)"
#elif U(_DECOUPLED_CONTROL_AVAILABLE) + 0 == 0
#error "rod_loop.c (make tick) needs the task's decoupled_control function (<TASK>_DECOUPLED_CONTROL_AVAILABLE is not defined); generate contact, force_loop and decoupled_control (e.g. TASK=panda_rod)"
#else

#include <stdlib.h>
#include <string.h>

#include "embed_task.h"

#define R U(_CONTACT_RANK)               /* contacts: columns of N */
#define ROWS U(_CONTACT_OUT_N_ROWS)      /* 6: rows of N, wrenches and twists */
#define NDIAG(m) U(EMBED_CAT(m, _ROWS))  /* size of a square metric */
#define LEN(port) U(EMBED_CAT(port, _LEN))

/* The ports that are copied from one function to the next have the same size. */
EMBED_ASSERT(n_to_force_loop, LEN(_FORCE_LOOP_IN_N) == LEN(_CONTACT_OUT_N));
EMBED_ASSERT(n_to_control, LEN(_DECOUPLED_CONTROL_IN_N) == LEN(_CONTACT_OUT_N));
EMBED_ASSERT(theta_to_force_loop, LEN(_FORCE_LOOP_IN_THETA) == LEN(_CONTACT_OUT_THETA));
EMBED_ASSERT(f_c_u_to_control, LEN(_DECOUPLED_CONTROL_IN_F_C_U) == LEN(_FORCE_LOOP_OUT_F_C_U));
EMBED_ASSERT(z_state, LEN(_FORCE_LOOP_IN_Z) == LEN(_FORCE_LOOP_OUT_Z_NEXT));
EMBED_ASSERT(alpha_d_len, LEN(_FORCE_LOOP_IN_ALPHA_D) == R);
EMBED_ASSERT(tau_0_len, LEN(_DECOUPLED_CONTROL_IN_TAU_0) == NV);

static FN(_contact_in) c_in;
static FN(_contact_out) c_out;
static FN(_contact_workspace) c_work;
static FN(_force_loop_in) f_in;
static FN(_force_loop_out) f_out;
static FN(_force_loop_workspace) f_work;
static FN(_decoupled_control_in) d_in;
static FN(_decoupled_control_out) d_out;
static FN(_decoupled_control_workspace) d_work;
static double angles[NJOINTS];
static double drive[NV];  /* the torque sent to the drives this tick */

/* tau on a status >= 0, tau_safe on a refusal (the header's contract); returns 1 on a
   refusal. A degraded (positive) status keeps tau and is logged once per code. */
static int apply_torque(long tick, int status) {
  static int logged[8];
  int i;
  const double* source = status >= 0 ? d_out.tau : d_out.tau_safe;
  for (i = 0; i < NV; ++i) drive[i] = source[i];
  if (status > 0 && status < 8 && !logged[status]) {
    logged[status] = 1;
    fprintf(stderr, "tick %ld: decoupled_control degraded, status %d (tau kept)\n", tick, status);
  }
  return status < 0;
}

static int check(const char* what, long tick, int status) {
  if (status != STATUS(OK)) fprintf(stderr, "tick %ld: %s status %d\n", tick, what, status);
  return status == STATUS(OK);
}

int main(int argc, char** argv) {
  long ticks = argc > 1 ? atol(argv[1]) : 500;
  long k, worst = 0, total = 0;
  int i, j;
  struct timespec next, t0, t1;
  double checksum = 0.0, dt = 1.0 / RATE_HZ;

  if (ticks <= 0) ticks = 500;
  print_joint_table();
  printf("contacts: r = %d\n", R);
  /* Diagonal metrics (entry (i, i) of a column-major n x n matrix is at i * (n + 1)). */
  for (i = 0; i < NDIAG(_FORCE_LOOP_IN_LAMBDA_0O); ++i)  /* the held object's inertia: */
    f_in.Lambda_0o[i * (NDIAG(_FORCE_LOOP_IN_LAMBDA_0O) + 1)] = i < 3 ? 0.4 : 0.00834;  /* a rod */
  for (i = 0; i < NDIAG(_DECOUPLED_CONTROL_IN_A); ++i)  /* filter metrics: any SPD pair decouples */
    d_in.A[i * (NDIAG(_DECOUPLED_CONTROL_IN_A) + 1)] = 1.0;
  for (i = 0; i < NDIAG(_DECOUPLED_CONTROL_IN_B); ++i)
    d_in.B[i * (NDIAG(_DECOUPLED_CONTROL_IN_B) + 1)] = 1.0;
  for (j = 0; j < R; ++j) {  /* per contact: desired force (10 N, 8 N, ...) and PI gains */
    f_in.alpha_d[j] = 10.0 / (1.0 + 0.25 * j);
    f_in.k_p[j] = 0.2;
    f_in.k_i[j] = 5.0;
  }
  f_in.dt[0] = dt;
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (k = 0; k < ticks; ++k) {
    double t = (double)k / RATE_HZ;
    /* The start configuration is mid-range of each joint (0 for an unbounded one), moving by
       0.01 rad (or m) at most; q from the angles, q_dot at each joint's velocity index. */
    for (i = 0; i < NJOINTS; ++i) {
      double rate;
      joint_trajectory(i, t, 2.0, 0.01, &angles[i], &rate);
      c_in.q_dot[JOINTS[i].idx_v] = rate;
    }
    if (!check("q_from_angles", k, FN(_q_from_angles)(angles, c_in.q))) return 1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if (!check("contact", k, FN(_contact_eval)(&c_in, &c_out, &c_work))) return 1;
    memcpy(f_in.theta, c_out.theta, sizeof f_in.theta);
    memcpy(f_in.N, c_out.N, sizeof f_in.N);
    for (i = 0; i < ROWS; ++i) {  /* synthetic sensor: the commanded normal forces, N alpha_d */
      f_in.f_meas[i] = 0.0;
      for (j = 0; j < R; ++j) f_in.f_meas[i] += c_out.N[i + ROWS * j] * f_in.alpha_d[j];
    }
    if (!check("force_loop", k, FN(_force_loop_eval)(&f_in, &f_out, &f_work))) return 1;
    memcpy(f_in.z, f_out.z_next, sizeof f_in.z);  /* the integrator state is explicit */
    memcpy(d_in.q, c_in.q, sizeof d_in.q);
    memcpy(d_in.q_dot, c_in.q_dot, sizeof d_in.q_dot);
    memcpy(d_in.N, c_out.N, sizeof d_in.N);
    memcpy(d_in.T, c_out.T, sizeof d_in.T);
    memcpy(d_in.T_dot_beta, c_out.T_dot_beta, sizeof d_in.T_dot_beta);
    memcpy(d_in.f_c_u, f_out.f_c_u, sizeof d_in.f_c_u);
    for (i = 0; i < LEN(_DECOUPLED_CONTROL_IN_THETA_DOT_PRIME_U); ++i)
      d_in.theta_dot_prime_u[i] = -40.0 * c_out.theta[i] - c_out.T_dot_beta[i];
    for (i = 0; i < NV; ++i) d_in.tau_0[i] = -5.0 * c_in.q_dot[i];  /* joint damping */
    if (apply_torque(k, FN(_decoupled_control_eval)(&d_in, &d_out, &d_work)))
      fprintf(stderr, "tick %ld: decoupled_control refused, tau_safe applied\n", k);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    total += elapsed_ns(&t0, &t1);
    if (elapsed_ns(&t0, &t1) > worst) worst = elapsed_ns(&t0, &t1);
    checksum += drive[0] + f_out.alpha_meas[0];
    add_ns(&next, PERIOD_NS);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
  }
  printf("%ld ticks at %ld Hz: paper-000 tick (contact + force_loop + decoupled_control) mean "
         "%.2f us, worst %.2f us; checksum %.9g\n", ticks, RATE_HZ, total / 1e3 / ticks,
         worst / 1e3, checksum);
  printf("alpha_meas:");
  for (j = 0; j < R; ++j) printf(" %.6g", f_out.alpha_meas[j]);
  printf(" (alpha_d:");
  for (j = 0; j < R; ++j) printf(" %.6g", f_in.alpha_d[j]);
  printf(")\n");
  d_in.A[1] = 0.5;  /* an asymmetric metric is refused: negative status, outputs zero */
  i = FN(_decoupled_control_eval)(&d_in, &d_out, &d_work);
  printf("asymmetric A -> status %d\n", i);
  apply_torque(ticks, i);  /* ... but tau_safe is filled: gravity compensation, damping */
  {
    double zeroed = 0.0, safe = 0.0;
    for (j = 0; j < NV; ++j) {
      zeroed += fabs(d_out.tau[j]);
      safe += fabs(drive[j]);
    }
    printf("refused: |tau|_1 = %.3g (zeroed), tau_safe applied, |tau_safe|_1 = %.6g N m\n",
           zeroed, safe);
  }
  return 0;
}

#endif /* the task has contact, force_loop and decoupled_control */
