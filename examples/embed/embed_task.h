/*
 * What main.c and rod_loop.c share besides the names (task_names.h): a joint trajectory read
 * off the generated joint table, the joint table's printout, and the clock helpers.
 */
#ifndef EMBED_TASK_H
#define EMBED_TASK_H

#include <math.h>
#include <stdio.h>
#include <time.h>

#include "task_names.h"

#define RATE_HZ 1000L
#define PERIOD_NS (1000000000L / RATE_HZ)

static const char* joint_kind_name(int kind) {
  return kind == U(_JOINT_REVOLUTE)     ? "revolute"
         : kind == U(_JOINT_PRISMATIC)  ? "prismatic"
         : kind == U(_JOINT_CONTINUOUS) ? "continuous"
                                        : "?";
}

/* A usable position range: both limits finite and lower < upper (a URDF joint without limits
   reads [-inf, inf], and some URDFs write lower = upper = 0 for "none"). */
static int joint_has_range(const FN(_joint_info) * j) {
  return j->kind != U(_JOINT_CONTINUOUS) && isfinite(j->lower) && isfinite(j->upper) &&
         j->lower < j->upper;
}

/* One line per joint: what the example drives. */
static void print_joint_table(void) {
  int i;
  printf("%s: nq %d, nv %d, %d joints\n", EMBED_STR(TASK), NQ, NV, NJOINTS);
  for (i = 0; i < NJOINTS; ++i) {
    const FN(_joint_info)* j = &JOINTS[i];
    printf("joint %d %s %s idx_q %d idx_v %d lower %g upper %g velocity %g effort %g%s\n",
           i, j->name, joint_kind_name(j->kind), j->idx_q, j->idx_v, j->lower, j->upper,
           j->velocity, j->effort, joint_has_range(j) ? "" : " (no range: driven around 0)");
  }
}

/* A smooth trajectory for joint i, inside its limits: mid-range plus a sine of amplitude
   min(amplitude, 20 % of the range); a joint without a range moves around 0 by amplitude.
   *angle (rad or m) and *rate (rad/s or m/s) at time t. */
static void joint_trajectory(int i, double t, double omega, double amplitude, double* angle,
                             double* rate) {
  const FN(_joint_info)* j = &JOINTS[i];
  double center = 0.0, a = amplitude;
  if (joint_has_range(j)) {
    center = 0.5 * (j->lower + j->upper);
    a = fmin(amplitude, 0.2 * (j->upper - j->lower));
  }
  *angle = center + a * sin(omega * t + i);
  *rate = a * omega * cos(omega * t + i);
}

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

#endif /* EMBED_TASK_H */
