/*
 * Paper 000's controller tick as ONE call: tick_000_pd (derive/schemes/motion_tick.py), the
 * fused contact -> force_loop -> motion law -> decoupled_control on one evaluation of the robot
 * model, for any task that generates it (tasks/panda_rod.toml, tasks/panda_plane.toml). The
 * same loop as rod_loop.c (its three calls), with the same gains, metrics and synthetic sensor.
 *
 * The motion law is inside the tick: theta_dot_prime_u = a_d + K_P e + K_V (v_d - theta)
 * - T_dot_beta on THIS tick's theta and T_dot_beta (tick_000, which takes theta_dot_prime_u as
 * an input, could only be given the previous tick's). rod_loop.c's command -40 theta -
 * T_dot_beta is K_P = 0, K_V = 40, v_d = a_d = 0; the pose reference (p_d, R_d) is the first
 * pose (the task's dynamics function, oMf at the first q), which K_P = 0 leaves unused but
 * which keeps the rotation error far from pi (near pi the tick refuses: SINGULAR). The one
 * input still a tick old is the synthetic wrench N alpha_d, on the previous tick's N (a robot
 * reads its sensor instead), so alpha_meas follows alpha_d to within N's change over one tick.
 *
 * What goes to the drives: tau on a status >= 0, tau_safe on a refusal (status < 0), as in
 * rod_loop.c; static buffers only.
 *
 *   make fused TASK=panda_rod   # builds and runs build/fused_panda_rod
 */
#define _POSIX_C_SOURCE 200809L

#include "task_names.h"

#if U(_TICK_000_PD_AVAILABLE) + 0 == 0 || U(_DYNAMICS_AVAILABLE) + 0 == 0
#error "fused_loop.c (make fused) needs the task's tick_000_pd and dynamics functions (<TASK>_TICK_000_PD_AVAILABLE or <TASK>_DYNAMICS_AVAILABLE is not defined); generate them (e.g. TASK=panda_rod)"
#else

#include <stdlib.h>
#include <string.h>

#include "embed_task.h"

#define R U(_TICK_000_PD_IN_ALPHA_D_LEN)   /* contacts: columns of N */
#define ROWS U(_TICK_000_PD_OUT_N_ROWS)    /* 6: rows of N, wrenches and twists */
#define NDIAG(m) U(EMBED_CAT(m, _ROWS))    /* size of a square metric */
#define LEN(port) U(EMBED_CAT(port, _LEN))

EMBED_ASSERT(z_state, LEN(_TICK_000_PD_IN_Z) == LEN(_TICK_000_PD_OUT_Z_NEXT));
EMBED_ASSERT(gains_len, LEN(_TICK_000_PD_IN_K_V_POSE) == LEN(_TICK_000_PD_OUT_THETA));
EMBED_ASSERT(tau_0_len, LEN(_TICK_000_PD_IN_TAU_0) == NV);
EMBED_ASSERT(pose_len, LEN(_DYNAMICS_OUT_OMF) == 16 && LEN(_TICK_000_PD_IN_R_D) == 9);

static FN(_tick_000_pd_in) in;
static FN(_tick_000_pd_out) out;
static FN(_tick_000_pd_workspace) work;
static FN(_dynamics_in) pose_in;
static FN(_dynamics_out) pose_out;
static FN(_dynamics_workspace) pose_work;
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
    fprintf(stderr, "tick %ld: tick_000_pd degraded, status %d (tau kept)\n", tick, status);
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
  for (i = 0; i < NDIAG(_TICK_000_PD_IN_LAMBDA_0O); ++i)  /* the held object's inertia: a rod */
    in.Lambda_0o[i * (NDIAG(_TICK_000_PD_IN_LAMBDA_0O) + 1)] = i < 3 ? 0.4 : 0.00834;
  for (i = 0; i < NDIAG(_TICK_000_PD_IN_A); ++i) {  /* filter metrics A = B = 1 */
    in.A[i * (NDIAG(_TICK_000_PD_IN_A) + 1)] = 1.0;
    in.B[i * (NDIAG(_TICK_000_PD_IN_B) + 1)] = 1.0;
  }
  for (i = 0; i < ROWS; ++i) in.K_V_pose[i] = 40.0;  /* K_P = 0, v_d = a_d = 0 (static) */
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
    if (k == 0) {  /* the pose reference: the first pose, oMf (4 x 4, column-major) */
      memcpy(pose_in.q, in.q, sizeof pose_in.q);
      status = FN(_dynamics_eval)(&pose_in, &pose_out, &pose_work);
      if (status < 0) {
        fprintf(stderr, "dynamics refused the first pose (status %d)\n", status);
        return 1;
      }
      for (i = 0; i < 3; ++i) {
        in.p_d[i] = pose_out.oMf[12 + i];
        for (j = 0; j < 3; ++j) in.R_d[i + 3 * j] = pose_out.oMf[i + 4 * j];
      }
    }
    for (i = 0; i < ROWS; ++i) {  /* synthetic sensor: N alpha_d on the previous tick's N */
      in.f_meas[i] = 0.0;
      for (j = 0; j < R; ++j) in.f_meas[i] += out.N[i + ROWS * j] * in.alpha_d[j];
    }
    for (i = 0; i < NV; ++i) in.tau_0[i] = -5.0 * in.q_dot[i];  /* joint damping */
    clock_gettime(CLOCK_MONOTONIC, &t0);
    status = FN(_tick_000_pd_eval)(&in, &out, &work);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    if (apply_torque(k, status)) {
      fprintf(stderr, "tick %ld: tick_000_pd refused (status %d), tau_safe applied\n", k,
              status);
      return 1;
    }
    memcpy(in.z, out.z_next, sizeof in.z);  /* the integrator state is explicit */
    total += elapsed_ns(&t0, &t1);
    if (elapsed_ns(&t0, &t1) > worst) worst = elapsed_ns(&t0, &t1);
    checksum += drive[0] + out.alpha_meas[0];
    add_ns(&next, PERIOD_NS);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
  }
  printf("%ld ticks at %ld Hz: fused tick_000_pd mean %.2f us, worst %.2f us; checksum %.9g\n",
         ticks, RATE_HZ, total / 1e3 / ticks, worst / 1e3, checksum);
  printf("alpha_meas:");
  for (j = 0; j < R; ++j) printf(" %.6g", out.alpha_meas[j]);
  printf(" (alpha_d:");
  for (j = 0; j < R; ++j) printf(" %.6g", in.alpha_d[j]);
  printf(")\n");
  return 0;
}

#endif /* the task has tick_000_pd and dynamics */
