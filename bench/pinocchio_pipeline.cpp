// The Pinocchio side of make bench: the quantities of the generated `dynamics`,
// `decoupled_control` and `tick_000` computed with the pin wheel's own headers and library, the
// allocation-free way (preallocated Data, fixed- or bounded-size Eigen objects, in-place
// Cholesky solves), timed like bench/harness.c times the generated code (timing.h: back to
// back, and cold at a 1 kHz cadence where BENCH_COLD names the function).
//
// usage: pinocchio_pipeline MODEL.bin FRAME_ID RANK DYN.in DEC.in TICK.in CONTACT.in CALLS REPS
//                           OUT_DIR
//   MODEL.bin   the task's pinocchio::Model (Model::saveToBinary, written by bench/run.py)
//   RANK        contact rank r of decoupled_control (0: no such function, DEC.in ignored)
//   *.in        input pools laid out as the generated _in structs (doubles, column-major);
//               TICK.in "-": no tick_000
//   CONTACT.in  tick_000's contact vertices: r records (position in TCP coordinates, unit
//               normal in world axes), as the task's [contact] table gives them
//   OUT_DIR     receives dynamics.out, decoupled_control.out and tick_000.out: the outputs
//               for each pool record, laid out as the generated _out structs' compared ports,
//               for bench/run.py to compare.
#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

#include <string>
#include <vector>

#include "timing.h"

using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Vector6 = Eigen::Matrix<double, 6, 1>;
using Matrix6x = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, 6>;  // at most 6 columns
using MatrixSmall = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;
using VectorSmall = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;  // r entries, r <= 6
using Map = Eigen::Map<const Eigen::MatrixXd>;

namespace {

// dynamics(q, q_dot) -> M, h, g, oMf, J, J_dot_q_dot: crba, nonLinearEffects,
// computeGeneralizedGravity, computeJointJacobiansTimeVariation (J and dJ in one pass),
// updateFramePlacement, getFrameJacobian / getFrameJacobianTimeVariation (LOCAL_WORLD_ALIGNED).
struct Dynamics {
  const pinocchio::Model& model;
  pinocchio::Data& data;
  pinocchio::FrameIndex frame;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J, dJ;
  Vector6 J_dot_q_dot;

  Dynamics(const pinocchio::Model& m, pinocchio::Data& d, pinocchio::FrameIndex f)
      : model(m), data(d), frame(f), J(6, m.nv), dJ(6, m.nv) {
    J.setZero();
    dJ.setZero();
  }

  template <typename Q, typename V>
  void run(const Q& q, const V& v) {
    pinocchio::crba(model, data, q, pinocchio::Convention::WORLD);
    pinocchio::nonLinearEffects(model, data, q, v);
    pinocchio::computeGeneralizedGravity(model, data, q);
    pinocchio::computeJointJacobiansTimeVariation(model, data, q, v);
    pinocchio::updateFramePlacement(model, data, frame);
    pinocchio::getFrameJacobian(model, data, frame, pinocchio::LOCAL_WORLD_ALIGNED, J);
    pinocchio::getFrameJacobianTimeVariation(model, data, frame, pinocchio::LOCAL_WORLD_ALIGNED,
                                             dJ);
    J_dot_q_dot.noalias() = dJ * v;
  }

  void write(std::vector<double>& out) const {
    const int n = model.nv;
    for (int j = 0; j < n; ++j)  // crba fills the upper triangle
      for (int i = 0; i < n; ++i) out.push_back(i <= j ? data.M(i, j) : data.M(j, i));
    for (int i = 0; i < n; ++i) out.push_back(data.nle[i]);
    for (int i = 0; i < n; ++i) out.push_back(data.g[i]);
    const Eigen::Matrix4d H = data.oMf[frame].toHomogeneousMatrix();
    for (int k = 0; k < 16; ++k) out.push_back(H.data()[k]);
    for (int k = 0; k < 6 * n; ++k) out.push_back(J.data()[k]);
    for (int k = 0; k < 6; ++k) out.push_back(J_dot_q_dot[k]);
  }
};

// decoupled_control(q, q_dot, N, T, T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u, f_c_u, tau_0)
// -> tau, f, theta_dot_prime_cmd, f_c_cmd (paper 000, Eqs. (21), (24), (25)), as
// derive/schemes/general_contact.py defines them: M, h, J, J_dot_q_dot as in Dynamics (without
// g), Pinocchio's sparse Cholesky of M for M^-1 J^T, M^-1 h and M^-1 tau_0, Eigen LLT for
// Lambda_inv = J M^-1 J^T, N^T B N and T^T A T. model() evaluates the robot model once,
// law() the control law on it (the tick below calls both once).
struct Decoupled {
  Dynamics dyn;
  int r;
  Eigen::MatrixXd MinvJt;
  Eigen::VectorXd Minv_h, Minv_tau0, tau;
  Matrix6 Lambda_inv;
  Eigen::LLT<Matrix6> llt_lambda;
  Matrix6x BN, AT;
  Eigen::LLT<MatrixSmall> llt_n, llt_t;
  Vector6 bias, theta_dot_prime_cmd, f_c_cmd, accel, f;

  Decoupled(const pinocchio::Model& m, pinocchio::Data& d, pinocchio::FrameIndex fr, int rank)
      : dyn(m, d, fr), r(rank), MinvJt(m.nv, 6), Minv_h(m.nv), Minv_tau0(m.nv), tau(m.nv),
        BN(6, rank), AT(6, 6 - rank), llt_n(rank), llt_t(6 - rank) {}

  // M, h, J, J_dot_q_dot, the frame placement, the Cholesky factors of M and Lambda_inv.
  template <typename Q, typename V>
  void model(const Q& q, const V& q_dot) {
    const pinocchio::Model& m = dyn.model;
    pinocchio::Data& data = dyn.data;
    pinocchio::crba(m, data, q, pinocchio::Convention::WORLD);
    pinocchio::nonLinearEffects(m, data, q, q_dot);
    pinocchio::computeJointJacobiansTimeVariation(m, data, q, q_dot);
    pinocchio::updateFramePlacement(m, data, dyn.frame);
    pinocchio::getFrameJacobian(m, data, dyn.frame, pinocchio::LOCAL_WORLD_ALIGNED, dyn.J);
    pinocchio::getFrameJacobianTimeVariation(m, data, dyn.frame, pinocchio::LOCAL_WORLD_ALIGNED,
                                             dyn.dJ);
    dyn.J_dot_q_dot.noalias() = dyn.dJ * q_dot;
    pinocchio::cholesky::decompose(m, data);
    MinvJt = dyn.J.transpose();
    pinocchio::cholesky::solve(m, data, MinvJt);
    Lambda_inv.noalias() = dyn.J * MinvJt;
    llt_lambda.compute(Lambda_inv);
    Minv_h = data.nle;
    pinocchio::cholesky::solve(m, data, Minv_h);
    bias.noalias() = dyn.J * Minv_h;
    bias -= dyn.J_dot_q_dot;
  }

  template <typename N_, typename T_, typename V1, typename V2, typename V3, typename VN>
  void law(const N_& N, const T_& T, const V1& T_dot_beta, const Eigen::Map<const Matrix6>& Phi_e,
           const V2& b_e, const Eigen::Map<const Matrix6>& A, const Eigen::Map<const Matrix6>& B,
           const V3& theta_dot_prime_u, const Vector6& f_c_u, const VN& tau_0) {
    BN.noalias() = B * N;  // (24): Omega_m(B) theta_dot_prime_u
    llt_n.compute(N.transpose() * BN);
    theta_dot_prime_cmd = theta_dot_prime_u;
    theta_dot_prime_cmd.noalias() -= BN * llt_n.solve(N.transpose() * theta_dot_prime_u);
    AT.noalias() = A * T;  // (25): Omega_f(A) f_c_u
    llt_t.compute(T.transpose() * AT);
    f_c_cmd = f_c_u;
    f_c_cmd.noalias() -= AT * llt_t.solve(T.transpose() * f_c_u);

    accel = theta_dot_prime_cmd + T_dot_beta + b_e + bias;  // (21)
    accel.noalias() += Phi_e * f_c_cmd;
    f = llt_lambda.solve(accel) + f_c_cmd;
    Minv_tau0 = tau_0;  // null-space torque (1 - J^T Jbar^T) tau_0
    pinocchio::cholesky::solve(dyn.model, dyn.data, Minv_tau0);
    tau = tau_0;
    tau.noalias() += dyn.J.transpose() * (f - llt_lambda.solve(dyn.J * Minv_tau0));
  }

  void run(const double* x) {
    const int nq = dyn.model.nq, nv = dyn.model.nv;
    Eigen::Map<const Eigen::VectorXd> q(x, nq), q_dot(x + nq, nv);
    const double* p = x + nq + nv;
    Eigen::Map<const Matrix6x> N(p, 6, r), T(p + 6 * r, 6, 6 - r);
    p += 36;
    Eigen::Map<const Vector6> T_dot_beta(p), b_e(p + 42);
    Eigen::Map<const Matrix6> Phi_e(p + 6), A(p + 48), B(p + 84);
    Eigen::Map<const Vector6> theta_dot_prime_u(p + 120), f_c_u(p + 126);
    Eigen::Map<const Eigen::VectorXd> tau_0(p + 132, nv);
    model(q, q_dot);
    law(N, T, T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u, Vector6(f_c_u), tau_0);
  }

  void write(std::vector<double>& out) const {
    for (int i = 0; i < dyn.model.nv; ++i) out.push_back(tau[i]);
    for (int i = 0; i < 6; ++i) out.push_back(f[i]);
    for (int i = 0; i < 6; ++i) out.push_back(theta_dot_prime_cmd[i]);
    for (int i = 0; i < 6; ++i) out.push_back(f_c_cmd[i]);
  }
};

// tick_000(q, q_dot, v_e, f_meas, Lambda_0o, alpha_d, z, k_p, k_i, dt, Phi_e, b_e, A, B,
// theta_dot_prime_u, tau_0): paper 000's whole tick on one evaluation of the model, as
// derive/schemes/ticks.py composes it:
// - contact (Sec. 5): N = [n_k; (R p_k) x n_k] per vertex (p_k in TCP coordinates, n_k unit,
//   world), T = the last 6 - r columns of the Householder Q of N (Eigen HouseholderQR; another
//   basis of null(N^T) than the generated one's, which the law and every compared output do not
//   depend on), theta = J q_dot - v_e, T_dot_beta = -N (N^T N)^-1 Ndot^T theta with
//   Ndot_k = [0; (omega x R p_k) x n_k], omega the frame's angular velocity (J q_dot, LWA);
// - force loop (Fig. 5): alpha_meas = (N^T Lambda_0o^-1 N)^-1 N^T Lambda_0o^-1 f_meas,
//   e = alpha_d - alpha_meas, z_next = z + dt e, f_c_u = N (alpha_d + k_p e + k_i z_next),
//   power = theta^T f_meas, power_projected = theta^T N alpha_meas (Eigen LLT);
// - decoupled control (21), (24), (25): Decoupled::law on f_c_u.
struct Tick {
  Decoupled dec;
  int r;
  Eigen::Matrix<double, Eigen::Dynamic, 3, 0, 6, 3> positions, normals;
  Matrix6x N, Ndot, G;
  Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, 6> T;
  Eigen::HouseholderQR<Matrix6x> qr;
  Matrix6 Q;
  Eigen::LLT<Matrix6> llt_object;
  Eigen::LLT<MatrixSmall> llt_gram, llt_k;
  VectorSmall alpha_meas, e, z_next;
  Vector6 theta, T_dot_beta, f_c_u;
  double power = 0, power_projected = 0;

  Tick(const pinocchio::Model& m, pinocchio::Data& d, pinocchio::FrameIndex fr, int rank,
       const double* contact)
      : dec(m, d, fr, rank), r(rank), positions(rank, 3), normals(rank, 3), N(6, rank),
        Ndot(6, rank), G(6, rank), T(6, 6 - rank), qr(6, rank), llt_gram(rank), llt_k(rank),
        alpha_meas(rank), e(rank), z_next(rank) {
    for (int k = 0; k < rank; ++k)
      for (int i = 0; i < 3; ++i) {
        positions(k, i) = contact[6 * k + i];
        normals(k, i) = contact[6 * k + 3 + i];
      }
  }

  void run(const double* x) {
    const pinocchio::Model& model = dec.dyn.model;
    const int nq = model.nq, nv = model.nv;
    Eigen::Map<const Eigen::VectorXd> q(x, nq), q_dot(x + nq, nv);
    const double* p = x + nq + nv;
    Eigen::Map<const Vector6> v_e(p), f_meas(p + 6);
    Eigen::Map<const Matrix6> Lambda_0o(p + 12);
    p += 48;
    // bounded maps: an expression of an unbounded VectorXd map evaluates into a heap temporary
    Eigen::Map<const VectorSmall> alpha_d(p, r), z(p + r, r), k_p(p + 2 * r, r), k_i(p + 3 * r, r);
    p += 4 * r;
    const double dt = p[0];
    Eigen::Map<const Matrix6> Phi_e(p + 1), A(p + 43), B(p + 79);
    Eigen::Map<const Vector6> b_e(p + 37), theta_dot_prime_u(p + 115);
    Eigen::Map<const Eigen::VectorXd> tau_0(p + 121, nv);

    dec.model(q, q_dot);
    const Eigen::Matrix3d& R = dec.dyn.data.oMf[dec.dyn.frame].rotation();
    theta.noalias() = dec.dyn.J * q_dot;  // the frame's twist, LWA
    const Eigen::Vector3d omega = theta.tail<3>();
    theta -= v_e;
    for (int k = 0; k < r; ++k) {  // contact (Sec. 5)
      const Eigen::Vector3d n = normals.row(k).transpose();
      const Eigen::Vector3d arm = R * positions.row(k).transpose();
      N.col(k) << n, arm.cross(n);
      Ndot.col(k) << Eigen::Vector3d::Zero(), omega.cross(arm).cross(n);
    }
    qr.compute(N);
    Q = qr.householderQ();
    T = Q.rightCols(6 - r);
    llt_gram.compute(N.transpose() * N);
    T_dot_beta.noalias() = -N * llt_gram.solve(Ndot.transpose() * theta);

    llt_object.compute(Lambda_0o);  // force loop (Fig. 5)
    G = llt_object.solve(N);
    llt_k.compute(N.transpose() * G);
    alpha_meas = llt_k.solve(G.transpose() * f_meas);
    e = alpha_d - alpha_meas;
    z_next = z + dt * e;
    f_c_u.noalias() = N * (alpha_d + k_p.cwiseProduct(e) + k_i.cwiseProduct(z_next));
    power = theta.dot(f_meas);
    power_projected = theta.dot(N * alpha_meas);

    dec.law(N, T, T_dot_beta, Phi_e, b_e, A, B, theta_dot_prime_u, f_c_u, tau_0);
  }

  // tau_unsaturated, f, theta_dot_prime_cmd, f_c_cmd, z_next, power, power_projected, N, theta,
  // T_dot_beta, alpha_meas: the generated tick_000's outputs in their order.
  void write(std::vector<double>& out) const {
    dec.write(out);
    for (int i = 0; i < r; ++i) out.push_back(z_next[i]);
    out.push_back(power);
    out.push_back(power_projected);
    for (int k = 0; k < 6 * r; ++k) out.push_back(N.data()[k]);
    for (int i = 0; i < 6; ++i) out.push_back(theta[i]);
    for (int i = 0; i < 6; ++i) out.push_back(T_dot_beta[i]);
    for (int i = 0; i < r; ++i) out.push_back(alpha_meas[i]);
  }
};

void save(const std::string& path, const std::vector<double>& values) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f || std::fwrite(values.data(), sizeof(double), values.size(), f) != values.size()) {
    std::fprintf(stderr, "pinocchio_pipeline: cannot write %s\n", path.c_str());
    std::exit(2);
  }
  std::fclose(f);
}

// bench_time_calls (timing.h) on a callable run(k), through a trampoline.
template <typename Run>
void time_calls(const char* name, long records, long calls, int reps, long long overhead,
                Run run) {
  const bench_run trampoline = [](void* ctx, long k) {
    (*static_cast<Run*>(ctx))(k);
    return 0;
  };
  bench_time_calls(name, trampoline, &run, records, calls, reps, overhead);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 11) {
    std::fprintf(stderr, "usage: %s MODEL.bin FRAME_ID RANK DYN.in DEC.in TICK.in CONTACT.in "
                 "CALLS REPS OUT_DIR\n", argv[0]);
    return 2;
  }
  pinocchio::Model model;
  model.loadFromBinary(argv[1]);
  pinocchio::Data data(model);
  const auto frame = static_cast<pinocchio::FrameIndex>(std::atol(argv[2]));
  const int rank = std::atoi(argv[3]);
  const std::string tick_in = argv[6], contact_in = argv[7];
  const long calls = std::atol(argv[8]);
  const int reps = std::atoi(argv[9]);
  const std::string out_dir = argv[10];
  if (calls < 1 || reps < 1 || reps > BENCH_MAX_REPS) {
    std::fprintf(stderr, "need CALLS >= 1 and 1 <= REPS <= %d\n", BENCH_MAX_REPS);
    return 2;
  }
  const int nq = model.nq, nv = model.nv;
  const long long overhead = bench_timer_overhead();
  std::printf("{\"pinned\": %d, \"timer_overhead_ns\": %lld}\n", bench_pin(), overhead);

  double* dyn_pool = nullptr;
  const long dyn_records = bench_read_doubles(argv[4], &dyn_pool) / (nq + nv);
  if (dyn_records < 1) { std::fprintf(stderr, "no inputs in %s\n", argv[4]); return 2; }
  Dynamics dyn(model, data, frame);
  std::vector<double> out;
  for (long k = 0; k < dyn_records; ++k) {
    const double* x = dyn_pool + k * (nq + nv);
    dyn.run(Eigen::Map<const Eigen::VectorXd>(x, nq), Eigen::Map<const Eigen::VectorXd>(x + nq, nv));
    dyn.write(out);
  }
  save(out_dir + "/dynamics.out", out);
  time_calls("dynamics", dyn_records, calls, reps, overhead, [&](long k) {
    const double* x = dyn_pool + k * (nq + nv);
    dyn.run(Eigen::Map<const Eigen::VectorXd>(x, nq), Eigen::Map<const Eigen::VectorXd>(x + nq, nv));
  });

  if (rank > 0) {
    const long width = nq + nv + 36 + 6 * 4 + 36 * 3 + nv;
    double* dec_pool = nullptr;
    const long dec_records = bench_read_doubles(argv[5], &dec_pool) / width;
    if (dec_records < 1) { std::fprintf(stderr, "no inputs in %s\n", argv[5]); return 2; }
    Decoupled dec(model, data, frame, rank);
    out.clear();
    for (long k = 0; k < dec_records; ++k) {
      dec.run(dec_pool + k * width);
      dec.write(out);
    }
    save(out_dir + "/decoupled_control.out", out);
    time_calls("decoupled_control", dec_records, calls, reps, overhead,
               [&](long k) { dec.run(dec_pool + k * width); });
  }

  if (rank > 0 && tick_in != "-") {  // CONTACT.in: r records (position[3], unit normal[3])
    const long width = nq + nv + 6 + 6 + 36 + 4 * rank + 1 + 36 + 6 + 36 + 36 + 6 + nv;
    double *tick_pool = nullptr, *contact = nullptr;
    const long tick_records = bench_read_doubles(tick_in.c_str(), &tick_pool) / width;
    if (tick_records < 1) { std::fprintf(stderr, "no inputs in %s\n", tick_in.c_str()); return 2; }
    if (bench_read_doubles(contact_in.c_str(), &contact) != 6 * rank) {
      std::fprintf(stderr, "%s: need %d vertices (position, normal)\n", contact_in.c_str(), rank);
      return 2;
    }
    Tick tick(model, data, frame, rank, contact);
    out.clear();
    for (long k = 0; k < tick_records; ++k) {
      tick.run(tick_pool + k * width);
      tick.write(out);
    }
    save(out_dir + "/tick_000.out", out);
    time_calls("tick_000", tick_records, calls, reps, overhead,
               [&](long k) { tick.run(tick_pool + k * width); });
  }
  return 0;
}
