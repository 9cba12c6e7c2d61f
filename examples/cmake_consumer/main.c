/* Links hybridgen::panda (find_package) and evaluates the Panda's dynamics at the joint
   positions given on the command line (7 numbers, rad; default all 0.1), at rest:
   prints the status, then g (N m) and the diagonal of M (kg m^2), one value per line. */
#include <stdio.h>
#include <stdlib.h>

#include "panda.h"

int main(int argc, char** argv) {
  panda_dynamics_in in;
  panda_dynamics_out out;
  panda_dynamics_workspace work;
  int i, status;
  for (i = 0; i < PANDA_NV; ++i) {
    in.q[i] = argc > 1 + i ? atof(argv[1 + i]) : 0.1;
    in.q_dot[i] = 0.0;
  }
  status = panda_dynamics_eval(&in, &out, &work);
  printf("status %d\n", status);
  for (i = 0; i < PANDA_NV; ++i) printf("g %.17g\n", out.g[i]);
  for (i = 0; i < PANDA_NV; ++i) printf("M %.17g\n", out.M[i + PANDA_NV * i]);
  return status == PANDA_STATUS_OK ? 0 : 1;
}
