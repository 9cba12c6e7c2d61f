// A minimal local STAND-IN for the three libfranka types a torque callback uses. It is NOT
// libfranka and this example is NOT linked against libfranka (libfranka is not installable
// here): the names, member names, units and layouts below follow libfranka's public headers
// (franka/robot_state.h, franka/duration.h, franka/control_types.h) for the members this
// example reads, so that the callback in main.cpp compiles unchanged against the real
// library once these includes are replaced by <franka/robot.h>.
//
// Conventions (libfranka's, restated; docs/integration.md):
//   q, dq          measured joint positions (rad) and velocities (rad/s), joints 1..7 in order
//   O_T_EE         end-effector pose in the base frame O, 4 x 4, column-major
//   O_F_ext_hat_K  estimated external wrench [F; M] (N, N m) acting on the stiffness frame K,
//                  base-frame axes, moment about K's origin; forces the robot applies to the
//                  environment are positive
//   Torques::tau_J desired joint torques WITHOUT gravity (N m): the robot adds g(q) itself
#ifndef HYBRIDGEN_FRANKA_STAND_IN_H
#define HYBRIDGEN_FRANKA_STAND_IN_H

#include <array>
#include <cstdint>

namespace franka {

// The members of franka::RobotState that the callback reads (libfranka has many more).
struct RobotState {
  std::array<double, 16> O_T_EE{};
  std::array<double, 7> q{};
  std::array<double, 7> dq{};
  std::array<double, 6> O_F_ext_hat_K{};
};

// franka::Duration: the time since the previous callback (0 on the first one), milliseconds.
class Duration {
 public:
  Duration() = default;
  explicit Duration(uint64_t milliseconds) : ms_(milliseconds) {}
  double toSec() const { return static_cast<double>(ms_) / 1000.0; }
  uint64_t toMSec() const { return ms_; }

 private:
  uint64_t ms_ = 0;
};

// franka::Torques: the callback's return value.
struct Torques {
  explicit Torques(const std::array<double, 7>& torques) : tau_J(torques) {}
  std::array<double, 7> tau_J{};
  bool motion_finished = false;
};

}  // namespace franka

#endif  // HYBRIDGEN_FRANKA_STAND_IN_H
