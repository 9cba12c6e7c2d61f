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
// Per tick, with static buffers only (no allocation, no I/O in the callback):
//   contact           N(q), T(q), T_dot_beta, theta (fixed faces: v_e = 0)
//   payload           Lambda_0o(q): the rod's spatial inertia at the TCP, generated
//   force_loop        Fig. 5: f_meas -> alpha_meas, PI with alpha_d feed-forward, state z
//   decoupled_control Eq. (21): hold the first pose (PD on O_T_EE) + the force commands -> tau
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
static_assert(PANDA_ROD_FRANKA_CONTACT_OUT_N_LEN == PANDA_ROD_FRANKA_FORCE_LOOP_IN_N_LEN,
              "N goes from contact to force_loop");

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
    for (int i = 0; i < 6; ++i) d_in_.A[i * 7] = d_in_.B[i * 7] = 1.0;  // unit filter metrics
    for (int j = 0; j < kRank; ++j) {
      f_in_.alpha_d[j] = gains_.alpha_d[j];
      f_in_.k_p[j] = gains_.k_p;
      f_in_.k_i[j] = gains_.k_i;
    }
  }

  franka::Torques operator()(const franka::RobotState& state, franka::Duration period) {
    const double dt = period.toMSec() == 0 ? 1e-3 : period.toSec();  // 0 on the first call
    if (!holding_) {  // the pose to hold: the first one
      std::memcpy(T_d_.data(), state.O_T_EE.data(), sizeof T_d_);
      holding_ = true;
    }
    std::memcpy(c_in_.q, state.q.data(), sizeof c_in_.q);  // revolute: q = the angles
    std::memcpy(c_in_.q_dot, state.dq.data(), sizeof c_in_.q_dot);
    int status = panda_rod_franka_contact_eval(&c_in_, &c_out_, &c_work_);
    std::memcpy(p_in_.q, c_in_.q, sizeof p_in_.q);
    status = worst(status, panda_rod_franka_payload_eval(&p_in_, &p_out_, &p_work_));

    // Fig. 5 on libfranka's estimate: the same sign and point as f_meas (K = the TCP).
    std::memcpy(f_in_.f_meas, state.O_F_ext_hat_K.data(), sizeof f_in_.f_meas);
    std::memcpy(f_in_.theta, c_out_.theta, sizeof f_in_.theta);
    std::memcpy(f_in_.N, c_out_.N, sizeof f_in_.N);
    std::memcpy(f_in_.Lambda_0o, p_out_.Lambda_0o, sizeof f_in_.Lambda_0o);
    f_in_.dt[0] = dt;
    const int loop = panda_rod_franka_force_loop_eval(&f_in_, &f_out_, &f_work_);
    if (loop >= 0) std::memcpy(f_in_.z, f_out_.z_next, sizeof f_in_.z);  // a refusal keeps z
    status = worst(status, loop);
    std::memcpy(alpha_meas_.data(), f_out_.alpha_meas, sizeof f_out_.alpha_meas);

    // Motion: hold T_d, thetadot'_u = kp e - kd theta - T_dot_beta, e = [p_d - p; e_R] with
    // e_R = 1/2 sum_i R_i x R_d,i (columns; world axes, = the rotation vector to first order).
    const double* T = state.O_T_EE.data();
    double e[6];
    for (int i = 0; i < 3; ++i) e[i] = T_d_[12 + i] - T[12 + i];
    e[3] = e[4] = e[5] = 0.0;
    for (int c = 0; c < 3; ++c) {
      const double* r = T + 4 * c;
      const double* rd = T_d_.data() + 4 * c;
      e[3] += 0.5 * (r[1] * rd[2] - r[2] * rd[1]);
      e[4] += 0.5 * (r[2] * rd[0] - r[0] * rd[2]);
      e[5] += 0.5 * (r[0] * rd[1] - r[1] * rd[0]);
    }
    for (int i = 0; i < 6; ++i)
      d_in_.theta_dot_prime_u[i] = gains_.kp * e[i] - gains_.kd * c_out_.theta[i] -
                                   c_out_.T_dot_beta[i];
    std::memcpy(d_in_.q, c_in_.q, sizeof d_in_.q);
    std::memcpy(d_in_.q_dot, c_in_.q_dot, sizeof d_in_.q_dot);
    std::memcpy(d_in_.N, c_out_.N, sizeof d_in_.N);  // zero after a refused contact: refused
    std::memcpy(d_in_.T, c_out_.T, sizeof d_in_.T);
    std::memcpy(d_in_.T_dot_beta, c_out_.T_dot_beta, sizeof d_in_.T_dot_beta);
    std::memcpy(d_in_.f_c_u, f_out_.f_c_u, sizeof d_in_.f_c_u);
    for (int i = 0; i < kNV; ++i) d_in_.tau_0[i] = -gains_.joint_damping * state.dq[i];
    status = worst(status, panda_rod_franka_decoupled_control_eval(&d_in_, &d_out_, &d_work_));
    last_status_ = status;

    // tau (without gravity) on a status >= 0, else tau_safe = -D dq; the robot adds g(q).
    const double* source = status >= 0 ? d_out_.tau : d_out_.tau_safe;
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
  std::array<double, 16> T_d_{};
  int last_status_ = 0;
  std::array<double, kRank> alpha_meas_{};
  panda_rod_franka_contact_in c_in_{};
  panda_rod_franka_contact_out c_out_{};
  panda_rod_franka_contact_workspace c_work_{};
  panda_rod_franka_payload_in p_in_{};
  panda_rod_franka_payload_out p_out_{};
  panda_rod_franka_payload_workspace p_work_{};
  panda_rod_franka_force_loop_in f_in_{};
  panda_rod_franka_force_loop_out f_out_{};
  panda_rod_franka_force_loop_workspace f_work_{};
  panda_rod_franka_decoupled_control_in d_in_{};
  panda_rod_franka_decoupled_control_out d_out_{};
  panda_rod_franka_decoupled_control_workspace d_work_{};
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
