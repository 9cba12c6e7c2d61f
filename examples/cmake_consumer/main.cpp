// The same program in C++ (the header is C with extern "C" guards): hybridgen::panda's
// dynamics at the joint positions on the command line (default all 0.1), at rest.
#include <array>
#include <cstdio>
#include <cstdlib>

#include "panda.h"

int main(int argc, char** argv) {
  panda_dynamics_in in{};
  panda_dynamics_out out{};
  panda_dynamics_workspace work{};
  for (int i = 0; i < PANDA_NV; ++i) {
    in.q[i] = argc > 1 + i ? std::atof(argv[1 + i]) : 0.1;
  }
  const int status = panda_dynamics_eval(&in, &out, &work);
  std::printf("status %d\n", status);
  std::array<double, PANDA_NV> diagonal{};
  for (int i = 0; i < PANDA_NV; ++i) diagonal[i] = out.M[i + PANDA_NV * i];
  for (double g : out.g) std::printf("g %.17g\n", g);
  for (double m : diagonal) std::printf("M %.17g\n", m);
  return status == PANDA_STATUS_OK ? 0 : 1;
}
