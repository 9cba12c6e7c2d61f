// Paper 000's decoupled force/motion controller in libfranka's torque-callback shape,
//
//   franka::Torques callback(const franka::RobotState& state, franka::Duration period)
//
// calling the generated task panda_rod_franka (tasks/panda_rod_franka.toml: the Panda holds a
// rod whose ends touch two faces; [robot] gravity_in_torque = false, so every torque is
// libfranka's "desired torque without gravity" and the robot adds g(q)).
//
// NOT linked against libfranka (not installable here): franka_stand_in.h declares the three
// libfranka types the callback uses, with libfranka's names, members, units and layouts. On a
// robot, include <franka/robot.h> instead, configure the rod as the end-effector load
// (Robot::setLoad: 0.4 kg, its com and inertia) so that libfranka's gravity and its external
// wrench estimate account for it, and pass the callback to robot.control(callback).
//
// Per tick, with static buffers only (no allocation, no I/O in the callback), two calls:
//   payload           Lambda_0o(q): the rod's spatial inertia at the TCP, generated
//   tick_000_pd       the fused tick (derive/schemes/motion_tick.py) on one evaluation of the
//                     robot model: N(q), T(q), T_dot_beta, theta (fixed faces: v_e = 0); Fig. 5
//                     (f_meas -> alpha_meas, PI with alpha_d feed-forward, state z); the pose
//                     PD on this tick's theta, holding the first pose: theta_dot_prime_u =
//                     kp e - kd theta - T_dot_beta, e = [p_d - p; log(R_d R^T)]; Eq. (21) -> tau
// f_meas is libfranka's O_F_ext_hat_K unchanged: both are the wrench the robot applies to the
// environment, base-frame axes, about the stiffness frame K's origin, which is the TCP
// (panda_hand_tcp) with Desk's default end effector (docs/integration.md: the sign and the
// moment shift when K is elsewhere). On a status >= 0 the callback returns tau, on a refusal
// tau_safe = -D dq (the robot still adds gravity).
//
// The main() below is a test harness, not a robot program: it reads robot states from stdin
// (one line per tick: q[7] dq[7] O_F_ext_hat_K[6] O_T_EE[16] period_ms), calls the callback and
// writes "tau_J[7] status alpha_meas[2]" per line, so that a Python driver closes the loop
// against the project's Pinocchio plant (examples/libfranka_callback/plant_loop.py).
//
//   make -C examples/libfranka_callback        # c++ -std=c++17, the generated C as C99
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <stdexcept>
#include <string>

#include "franka_stand_in.h"
#include "panda_rod_franka.h"

namespace {

constexpr int kNV = PANDA_ROD_FRANKA_NV;
constexpr int kRank = PANDA_ROD_FRANKA_CONTACT_RANK;
static_assert(kNV == 7, "libfranka's arms have 7 joints");
static_assert(PANDA_ROD_FRANKA_PAYLOAD_OUT_LAMBDA_0O_LEN ==
              PANDA_ROD_FRANKA_TICK_000_PD_IN_LAMBDA_0O_LEN,
              "Lambda_0o goes from payload to the tick");

// The gains of the rod task (runtime/scenarios/contact.py's rod_scenario, held pose).
struct Gains {
  double kp = 400.0;                    // 1/s^2, pose
  double kd = 40.0;                     // 1/s, twist
  std::array<double, kRank> alpha_d{{10.0, 8.0}};  // N, desired contact forces
  double k_p = 0.2;                     // 1, force loop proportional gain
  double k_i = 5.0;                     // 1/s, force loop integral gain
  double joint_damping = 5.0;           // N m s/rad, the null-space torque tau_0 = -d dq
};

class HybridController {
 public:
  explicit HybridController(const Gains& gains) : gains_(gains) {
    // The joint table fixes the order: libfranka's q[i] is joint i + 1 of the Panda.
    for (int i = 0; i < kNV; ++i) {
      const panda_rod_franka_joint_info& j = panda_rod_franka_joints[i];
      if (j.idx_v != i || j.kind != PANDA_ROD_FRANKA_JOINT_REVOLUTE ||
          std::string(j.name) != "panda_joint" + std::to_string(i + 1))
        throw std::runtime_error("joint table order differs from libfranka's q");
    }
    for (int i = 0; i < 6; ++i) in_.A[i * 7] = in_.B[i * 7] = 1.0;  // unit filter metrics
    for (int i = 0; i < 6; ++i) {  // the pose PD's gains (v_d = a_d = 0: hold a pose)
      in_.K_P_pose[i] = gains_.kp;
      in_.K_V_pose[i] = gains_.kd;
    }
    for (int j = 0; j < kRank; ++j) {
      in_.alpha_d[j] = gains_.alpha_d[j];
      in_.k_p[j] = gains_.k_p;
      in_.k_i[j] = gains_.k_i;
    }
  }

  franka::Torques operator()(const franka::RobotState& state, franka::Duration period) {
    const double dt = period.toMSec() == 0 ? 1e-3 : period.toSec();  // 0 on the first call
    if (!holding_) {  // the pose to hold: the first one (O_T_EE: 4 x 4, column-major)
      for (int i = 0; i < 3; ++i) {
        in_.p_d[i] = state.O_T_EE[12 + i];
        for (int j = 0; j < 3; ++j) in_.R_d[i + 3 * j] = state.O_T_EE[i + 4 * j];
      }
      holding_ = true;
    }
    std::memcpy(in_.q, state.q.data(), sizeof in_.q);  // revolute: q = the angles
    std::memcpy(in_.q_dot, state.dq.data(), sizeof in_.q_dot);
    std::memcpy(p_in_.q, in_.q, sizeof p_in_.q);
    int status = panda_rod_franka_payload_eval(&p_in_, &p_out_, &p_work_);
    std::memcpy(in_.Lambda_0o, p_out_.Lambda_0o, sizeof in_.Lambda_0o);

    // Fig. 5 on libfranka's estimate: the same sign and point as f_meas (K = the TCP).
    std::memcpy(in_.f_meas, state.O_F_ext_hat_K.data(), sizeof in_.f_meas);
    in_.dt[0] = dt;
    for (int i = 0; i < kNV; ++i) in_.tau_0[i] = -gains_.joint_damping * state.dq[i];
    const int tick = panda_rod_franka_tick_000_pd_eval(&in_, &out_, &work_);
    if (tick >= 0) std::memcpy(in_.z, out_.z_next, sizeof in_.z);  // a refusal keeps z
    status = worst(status, tick);
    std::memcpy(alpha_meas_.data(), out_.alpha_meas, sizeof out_.alpha_meas);
    last_status_ = status;

    // tau (without gravity) on a status >= 0, else tau_safe = -D dq; the robot adds g(q).
    const double* source = status >= 0 ? out_.tau : out_.tau_safe;
    std::array<double, 7> tau{};
    for (int i = 0; i < kNV; ++i) tau[i] = source[i];
    return franka::Torques(tau);
  }

  int last_status() const { return last_status_; }
  const std::array<double, kRank>& alpha_meas() const { return alpha_meas_; }

 private:
  static int worst(int a, int b) { return (a < 0 || b < 0) ? (a < b ? a : b) : (a > b ? a : b); }

  Gains gains_;
  bool holding_ = false;
  int last_status_ = 0;
  std::array<double, kRank> alpha_meas_{};
  panda_rod_franka_payload_in p_in_{};
  panda_rod_franka_payload_out p_out_{};
  panda_rod_franka_payload_workspace p_work_{};
  panda_rod_franka_tick_000_pd_in in_{};
  panda_rod_franka_tick_000_pd_out out_{};
  panda_rod_franka_tick_000_pd_workspace work_{};
};

template <std::size_t n>
bool read(std::array<double, n>& values) {
  for (double& v : values)
    if (!(std::cin >> v)) return false;
  return true;
}

}  // namespace

int main() {
  HybridController controller{Gains{}};
  franka::RobotState state;
  uint64_t period_ms = 0;
  long ticks = 0;
  double total_us = 0.0, worst_us = 0.0;
  while (read(state.q) && read(state.dq) && read(state.O_F_ext_hat_K) && read(state.O_T_EE) &&
         std::cin >> period_ms) {
    const auto start = std::chrono::steady_clock::now();
    const franka::Torques torques = controller(state, franka::Duration(period_ms));
    const double us = std::chrono::duration<double, std::micro>(
        std::chrono::steady_clock::now() - start).count();
    total_us += us;
    worst_us = us > worst_us ? us : worst_us;
    ++ticks;
    for (double t : torques.tau_J) std::printf("%.17g ", t);
    std::printf("%d", controller.last_status());
    for (double a : controller.alpha_meas()) std::printf(" %.17g", a);
    std::printf("\n");
    std::fflush(stdout);
  }
  if (ticks > 0)  // the callback alone (libfranka's deadline: 1 ms per tick, all included)
    std::fprintf(stderr, "%ld ticks: callback mean %.2f us, worst %.2f us\n", ticks,
                 total_us / ticks, worst_us);
  return 0;
}
