/*
 * Embedding example for a paper scheme: one tick of paper 000's decoupled force/motion
 * controller for the Panda holding a rod on two skew face-vertex contacts (tasks/panda_rod.toml):
 *
 *   contact           N(q), T(q), T_dot_beta, theta from the joint state (fixed environment)
 *   force_loop        Fig. 5: filtered wrench -> alpha_meas, PI with alpha_d feed-forward
 *   decoupled_control Eq. (21) with Omega_m(B), Omega_f(A) -> joint torques tau
 *
 * at 1 kHz, with static buffers only. The joint state and the wrench are synthetic here; on a
 * robot they come from the encoders and the wrist sensor, and tau goes to the drives.
 *
 *   make rod                  # builds and runs build/rod_loop from ../../generated/panda_rod
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "panda_rod.h"

#define RATE_HZ 1000L
#define PERIOD_NS (1000000000L / RATE_HZ)

static panda_rod_contact_in c_in;
static panda_rod_contact_out c_out;
static panda_rod_contact_workspace c_work;
static panda_rod_force_loop_in f_in;
static panda_rod_force_loop_out f_out;
static panda_rod_force_loop_workspace f_work;
static panda_rod_decoupled_control_in d_in;
static panda_rod_decoupled_control_out d_out;
static panda_rod_decoupled_control_workspace d_work;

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

static int check(const char* what, long tick, int status) {
  if (status != PANDA_ROD_STATUS_OK) fprintf(stderr, "tick %ld: %s status %d\n", tick, what, status);
  return status == PANDA_ROD_STATUS_OK;
}

int main(int argc, char** argv) {
  static const double q0[7] = {0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785};
  long ticks = argc > 1 ? atol(argv[1]) : 500;
  long k, worst = 0, total = 0;
  int i;
  struct timespec next, t0, t1;
  double checksum = 0.0, dt = 1.0 / RATE_HZ;

  if (ticks <= 0) ticks = 500;
  for (i = 0; i < 6; ++i) {
    f_in.Lambda_0o[i * 7] = i < 3 ? 0.4 : 0.00834;  /* the rod's inertia, axes approximated */
    d_in.A[i * 7] = 1.0;                            /* filter metrics: any SPD pair decouples */
    d_in.B[i * 7] = 1.0;
  }
  f_in.alpha_d[0] = 10.0;
  f_in.alpha_d[1] = 8.0;
  f_in.k_p[0] = f_in.k_p[1] = 0.2;
  f_in.k_i[0] = f_in.k_i[1] = 5.0;
  f_in.dt[0] = dt;
  clock_gettime(CLOCK_MONOTONIC, &next);
  for (k = 0; k < ticks; ++k) {
    double t = (double)k / RATE_HZ;
    for (i = 0; i < 7; ++i) {
      c_in.q[i] = q0[i] + 0.01 * sin(2.0 * t + i);
      c_in.q_dot[i] = 0.02 * cos(2.0 * t + i);
    }
    clock_gettime(CLOCK_MONOTONIC, &t0);
    if (!check("contact", k, panda_rod_contact_eval(&c_in, &c_out, &c_work))) return 1;
    memcpy(f_in.theta, c_out.theta, sizeof f_in.theta);
    memcpy(f_in.N, c_out.N, sizeof f_in.N);
    for (i = 0; i < 6; ++i)  /* synthetic sensor: the commanded normal forces */
      f_in.f_meas[i] = c_out.N[i] * f_in.alpha_d[0] + c_out.N[6 + i] * f_in.alpha_d[1];
    if (!check("force_loop", k, panda_rod_force_loop_eval(&f_in, &f_out, &f_work))) return 1;
    memcpy(f_in.z, f_out.z_next, sizeof f_in.z);  /* the integrator state is explicit */
    memcpy(d_in.q, c_in.q, sizeof d_in.q);
    memcpy(d_in.q_dot, c_in.q_dot, sizeof d_in.q_dot);
    memcpy(d_in.N, c_out.N, sizeof d_in.N);
    memcpy(d_in.T, c_out.T, sizeof d_in.T);
    memcpy(d_in.T_dot_beta, c_out.T_dot_beta, sizeof d_in.T_dot_beta);
    memcpy(d_in.f_c_u, f_out.f_c_u, sizeof d_in.f_c_u);
    for (i = 0; i < 6; ++i) d_in.theta_dot_prime_u[i] = -40.0 * c_out.theta[i] - c_out.T_dot_beta[i];
    for (i = 0; i < 7; ++i) d_in.tau_0[i] = -5.0 * c_in.q_dot[i];
    if (!check("decoupled_control", k,
               panda_rod_decoupled_control_eval(&d_in, &d_out, &d_work))) return 1;
    clock_gettime(CLOCK_MONOTONIC, &t1);
    total += elapsed_ns(&t0, &t1);
    if (elapsed_ns(&t0, &t1) > worst) worst = elapsed_ns(&t0, &t1);
    checksum += d_out.tau[0] + f_out.alpha_meas[0];
    add_ns(&next, PERIOD_NS);
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
  }
  printf("%ld ticks at %ld Hz: paper-000 tick (contact + force_loop + decoupled_control) mean "
         "%.2f us, worst %.2f us; checksum %.9g\n", ticks, RATE_HZ, total / 1e3 / ticks,
         worst / 1e3, checksum);
  d_in.A[1] = 0.5;  /* an asymmetric metric is refused: negative status, outputs zero */
  printf("asymmetric A -> status %d\n", panda_rod_decoupled_control_eval(&d_in, &d_out, &d_work));
  return 0;
}
