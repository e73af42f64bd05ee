// crane3d: nonlinear model predictive control of the crane from its sensors.
//
// Every dt the controller gets y = (x_M, y_M, beta_x, beta_y), updates an extended Kalman
// filter (ekf.hpp) and solves, from the estimate x_0,
//
//   min_U  sum_{k<N} [ |x_k - r_k|_Q^2 + |u_k - v_k|_R^2 + pen(x_k) ] + |x_N - r_N|_Qf^2 + pen(x_N)
//   s.t.   x_{k+1} = Phi(x_k, u_k, dt)  (step(), the full model),  u_min <= u_k <= u_max,
//
// with r, v the state and control reference (a fixed target, or the rows of a planned
// trajectory from the time of the call), pen the soft bound on the rope angle
//   pen(x) = w (max(0, sin^2 a - sin^2 a_max) / sin^2 a_max)^2,  sin^2 a = s3^2 + s4^2 (5),
// and Qf by default the discrete Riccati solution at the target (the LQR's cost-to-go), so
// that a horizon shorter than the move still sees where the load has to stop.
//
// Method: box-constrained differential dynamic programming (iLQR / Gauss-Newton): a
// backward pass on the step sensitivities A_k = dPhi/dx, B_k = dPhi/du (control/box_ddp.hpp:
// the 2 x 2 box QP of each stage's control Q-function solved exactly, the feedback gains on
// the free directions only), and a backtracking line search on the full nonlinear
// rollout. Why DDP and not SQP with real-time iteration: the crane has 2 controls and 8
// states, so DDP's work per iteration is N small dense factorisations (O(N), no QP of 2N
// variables to build or condense, no QP solver: Debian has no OSQP or qpOASES for C++),
// every trial point is a feasible rollout of the full model (an SQP step is only as good
// as its linearisation; with the Coulomb friction's steep slope at v = 0 that matters),
// and the box bounds hold exactly at every iterate. The price is the sequential rollout
// (N steps with sensitivities, ~1 ms here). No SQP variant was built to race it: the
// choice rests on the argument above and on DDP meeting the target as measured by
// bench/bench_integration.cpp BM_mpc_step (the README example's loop: median 1.7 ms a
// control step and worst 3.2 ms on the 2-core machine at load 1; at load 4 the wall-clock
// worst reached 10 ms, 2.8 ms of it CPU time).
//
// Real-time iteration: with a previous plan, the first iteration's backward pass runs on
// that plan shifted by one interval (its last control repeated) and its sensitivities;
// its forward pass from the new estimate is accepted as it is (the feedback gains absorb
// the estimate's change). Further iterations, up to max_iterations and within
// max_rollouts, are DDP with a line search; they stop when the predicted decrease is
// below tolerance * (1 + J) (converged), and the best iterate, always a feasible rollout,
// is applied.
//
// On any model (MpcOf<M>; Mpc is the crane's): the weights, the bounds and the estimator
// are the model's sizes, MpcDefaults<M> gives its default weights and bounds (NaN, refused
// by name, for a model without them), and MpcStatePenalty<M> its soft state bound (the
// crane's rope angle; none by default). The box QP of a stage is exact for any number of
// inputs (box_qp.hpp); the feedback gains act on its free directions only.
//
// Fallbacks, counted in MpcStats: when the forward passes of the shifted plan leave the
// model's domain the shifted plan is rolled out as it is, then zero controls; if those
// fail too, the first control of the shifted previous plan is applied (fallback = true,
// cost NaN). A trial rollout that fails during the line search only shortens the step
// (failed_trials). Bad input is an error: InvalidMeasurementError for a bad y,
// ControllerSettingError for settings.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <vector>
#if defined(__unix__) || defined(__APPLE__)
#include <time.h>
#endif

#include "crane3d/control/box_ddp.hpp"
#include "crane3d/control/ekf.hpp"
#include "crane3d/control/lqr.hpp"
#include "crane3d/model/errors.hpp"
#include "crane3d/sim/integrate.hpp"

namespace crane3d {

// A model's default MPC weights and input bounds. None for a model that does not
// specialise this: its options are NaN until set, which the controller's constructor
// refuses by name.
template <class Model>
struct MpcDefaults {
  static StateOf<Model> q() { return StateOf<Model>::Constant(std::nan("")); }
  static ControlOf<Model> r() { return ControlOf<Model>::Constant(std::nan("")); }
  static ControlOf<Model> u_min() { return ControlOf<Model>::Constant(std::nan("")); }
  static ControlOf<Model> u_max() { return ControlOf<Model>::Constant(std::nan("")); }
};
template <>
struct MpcDefaults<CraneModel> {
  // stage weights on x - r (diagonal): positions [1/m^2], angles [1/rad^2], rates
  // (tuned on the README example: the mismatched, noisy plant of examples/mpc_transfer.py)
  static State q() { return (State() << 2000, 2000, 1e4, 1e4, 1, 1, 50, 50).finished(); }
  static Control r() { return Control::Constant(1e-3); }  // on u - v [1/N^2]
  static Control u_min() { return Control::Constant(-30.0); }
  static Control u_max() { return Control::Constant(30.0); }
};

// A soft bound on the state, pen(x) in the objective with its gradient and Gauss-Newton
// Hessian: none for a model that does not specialise this. Its options are a base of the
// controller's options (MpcOptionsOf), so the crane's read o.max_rope_angle.
template <class Model>
struct MpcStatePenalty {
  struct Options {};
  static void validate(const Options&) {}
  static double value(const Options&, const StateOf<Model>&, StateOf<Model>*,
                      Eigen::Matrix<double, Model::nx, Model::nx>*) {
    return 0.0;
  }
};
// The crane's: the rope angle, pen(x) = w (max(0, sin^2 a - sin^2 a_max) / sin^2 a_max)^2,
// sin^2 a = s3^2 + s4^2 (5).
template <>
struct MpcStatePenalty<CraneModel> {
  struct Options {
    double max_rope_angle = 0.1745329251994330;  // [rad] soft bound a_max (10 deg)
    double rope_angle_weight = 1e3;              // w of pen(x); 0 turns the bound off
  };
  static void validate(const Options& o) {
    if (!(std::isfinite(o.max_rope_angle) && o.max_rope_angle > 0 &&
          o.max_rope_angle < 1.5707963267948966))
      throw ControllerSettingError("max_rope_angle", o.max_rope_angle,
                                   "must be in (0, pi/2) [rad]");
    if (!(std::isfinite(o.rope_angle_weight) && o.rope_angle_weight >= 0))
      throw ControllerSettingError("rope_angle_weight", o.rope_angle_weight,
                                   "must be finite and >= 0");
  }
  // pen(x) and, if asked, its gradient and Gauss-Newton Hessian (added in place).
  static double value(const Options& o, const State& x, State* g,
                      Eigen::Matrix<double, kNx, kNx>* H) {
    if (!(o.rope_angle_weight > 0)) return 0.0;
    const double s3 = std::sin(x[2]), s4 = std::sin(x[3]);
    const double smax = std::sin(o.max_rope_angle);
    const double s2 = smax * smax;
    const double e = (s3 * s3 + s4 * s4 - s2) / s2;
    if (e <= 0) return 0.0;
    if (g || H) {
      State dphi = State::Zero();
      dphi[2] = std::sin(2 * x[2]) / s2;
      dphi[3] = std::sin(2 * x[3]) / s2;
      if (g) *g += 2 * o.rope_angle_weight * e * dphi;
      if (H) *H += 2 * o.rope_angle_weight * dphi * dphi.transpose();
    }
    return o.rope_angle_weight * e * e;
  }
};

template <class Model>
struct MpcOptionsOf : MpcStatePenalty<Model>::Options {
  int horizon = 25;                              // N intervals
  double dt = 0.05;                              // [s] sampling and interval length
  StateOf<Model> q = MpcDefaults<Model>::q();    // stage weights on x - r (diagonal)
  ControlOf<Model> r = MpcDefaults<Model>::r();  // on u - v
  // terminal weights (diagonal); empty (the default): the Riccati cost-to-go at the target
  Eigen::VectorXd q_terminal;
  ControlOf<Model> u_min = MpcDefaults<Model>::u_min();
  ControlOf<Model> u_max = MpcDefaults<Model>::u_max();
  int max_iterations = 1;  // DDP iterations per control step
  // Rollouts of the full model per control step, all iterations and line searches
  // together: the bound on the work of one step (a rollout is N steps with sensitivities,
  // about 1 ms at N = 25, dt = 50 ms; see BM_mpc_step). Measured on the README example
  // (3 noise seeds), one real-time iteration per step, one rollout, tracks as well as
  // three iterations with line search (time to 1 cm 5.80 vs 5.75 s, residual sway
  // 0.16-0.19 deg both) at a third of the work: the warm start is already nearly optimal.
  // The second rollout is for the first step (no warm start) and a failed trial.
  int max_rollouts = 2;
  double tolerance = 1e-6;  // on the predicted decrease / (1 + J)
  // Statistics kept of the latest control steps (a ring, allocated once at construction,
  // so a loop that runs for hours does no heap work for them): 12,000 is 10 min at
  // dt = 50 ms, about 1 MB. 0 keeps none (lastStats() still holds the latest call's).
  int history_capacity = 12000;
  SolverOptions step = controllerStepOptions();  // the rollouts' step (ekf.hpp says why)
  EkfOptionsOf<Model> estimator;
};
using MpcOptions = MpcOptionsOf<CraneModel>;

struct MpcStats {
  double t = 0;             // the time the controller was called at
  int iterations = 0;       // DDP iterations (backward + accepted forward pass)
  double cost = 0;          // J of the applied plan
  double cost_initial = 0;  // J of the warm start
  double solve_time = 0;    // [s] the whole call: estimator and solve, wall clock
  // [s] the same, CPU time of the calling thread: what the call costs without the time
  // the OS gave to other processes (NaN where the platform has no thread clock)
  double solve_cpu_time = std::numeric_limits<double>::quiet_NaN();
  bool converged = false;
  bool fallback = false;      // the control applied is the shifted previous plan's
  int failed_trials = 0;      // rollouts that left the model's domain (line search, warm start)
  long estimator_resets = 0;  // the EKF restarted from the measurement during this call
  long integrator_steps = 0;  // accepted steps of step(), all rollouts of this call
};

namespace detail {
// CPU time of the calling thread [s], NaN where there is none.
inline double threadCpuTime() {
#if defined(CLOCK_THREAD_CPUTIME_ID)
  timespec ts;
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) == 0)
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
#endif
  return std::numeric_limits<double>::quiet_NaN();
}
}  // namespace detail

template <class Model>
class MpcOf {
  static constexpr int kNx = Model::nx;
  static constexpr int kNu = Model::nu;
  using Penalty = MpcStatePenalty<Model>;

 public:
  using State = StateOf<Model>;
  using Control = ControlOf<Model>;
  using Measurement = SensorOf<Model>;
  using Options = MpcOptionsOf<Model>;
  using Estimator = EkfOf<Model>;
  using StateRows = StateMatrixOf<Model>;      // (N + 1) x nx: a plan's states by rows
  using ControlRows = ControlMatrixOf<Model>;  // N x nu: its controls
  using StageGain = Eigen::Matrix<double, kNu, kNx>;
  using Mat8 = Eigen::Matrix<double, kNx, kNx>;   // nx x nx (8 x 8 for the crane)
  using Mat82 = Eigen::Matrix<double, kNx, kNu>;  // nx x nu
  using Mat2 = Eigen::Matrix<double, kNu, kNu>;   // nu x nu

  MpcOf(const Model& model, const Options& o, const State& target = State::Zero())
      : model_(model), o_(o), ekf_(model, checkedDt(o.dt), o.estimator) {
    validate();
    setTarget(target);
    reset();
  }

  // A fixed target state (the reference rows all equal to it, controls 0).
  void setTarget(const State& target) {
    requireFinite(target, "target");
    StateRows xr(1, kNx);
    xr.row(0) = target.transpose();
    setReference(xr, ControlRows::Zero(1, kNu));
  }

  // A planned trajectory: row k of x_ref (M x 8) and u_ref (M x 2, or 0 rows: zero
  // controls) is the reference at t = k dt; past its end the last row holds.
  void setReference(const StateRows& x_ref, const ControlRows& u_ref = ControlRows()) {
    if (x_ref.rows() < 1)
      throw ControllerSettingError("x_ref rows", 0, "must be >= 1 (one reference state)");
    if (u_ref.rows() != 0 && u_ref.rows() != x_ref.rows())
      throw ControllerSettingError("u_ref rows", static_cast<double>(u_ref.rows()),
                                   "must be 0 or match x_ref's " + std::to_string(x_ref.rows()));
    requireFinite(x_ref, "x_ref");
    requireFinite(u_ref, "u_ref");
    x_ref_ = x_ref;
    u_ref_ = u_ref.rows() ? u_ref : ControlRows(ControlRows::Zero(x_ref.rows(), kNu));
    const State last = x_ref_.row(x_ref_.rows() - 1).transpose();
    if (o_.q_terminal.size() == kNx) {
      Qf_ = o_.q_terminal.asDiagonal();
    } else {
      Qf_ = riccati(last);  // never throws: outside the domain it is the stage weight q
    }
  }

  // Forget the plan, the estimate and the statistics.
  void reset() {
    const int N = o_.horizon;
    U_ = restPlan();
    X_ = StateRows::Zero(N + 1, kNx);
    A_.assign(N, Mat8::Zero());
    B_.assign(N, Mat82::Zero());
    gains_.d.assign(N, Control::Zero());
    gains_.K.assign(N, StageGain::Zero());
    u_last_.setZero();
    have_plan_ = false;
    ekf_.reset();
    history_.assign(static_cast<size_t>(o_.history_capacity), MpcStats{});
    history_next_ = 0;
    history_count_ = 0;
    calls_ = 0;
    last_ = MpcStats{};
  }

  // The controller: u for the measurement y taken at time t. The previous call's u is
  // what the estimator predicts with, so call it every dt, in order.
  Control operator()(double t, const Measurement& y) {
    if (!std::isfinite(t)) throw ControllerSettingError("t", t, "must be finite [s]");
    ekf_.validate(y);
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = detail::threadCpuTime();
    MpcStats st;
    st.t = t;
    const long resets0 = ekf_.resets();
    if (ekf_.initialized()) ekf_.predict(u_last_);
    ekf_.update(y);
    st.estimator_resets = ekf_.resets() - resets0;
    const Control u = control(t, ekf_.state(), st);
    st.solve_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    st.solve_cpu_time = detail::threadCpuTime() - c0;
    record(st);
    return u;
  }

  // The solve alone, from a known state (no estimator): for tests and for callers with
  // a state estimate of their own. Statistics are recorded as for operator().
  Control solveFromState(double t, const State& x0) {
    if (!std::isfinite(t)) throw ControllerSettingError("t", t, "must be finite [s]");
    requireFinite(x0, "x0");
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = detail::threadCpuTime();
    MpcStats st;
    st.t = t;
    const Control u = control(t, x0, st);
    st.solve_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    st.solve_cpu_time = detail::threadCpuTime() - c0;
    record(st);
    return u;
  }

  // The plan of the last solve: U (N x 2) and its rollout X (N + 1 x 8) from the estimate.
  const ControlRows& plan() const noexcept { return U_; }
  const StateRows& predicted() const noexcept { return X_; }
  // The statistics of the latest min(calls, history_capacity) control steps since the
  // last reset, oldest first (a copy: not for the control path; lastStats() is).
  std::vector<MpcStats> history() const {
    std::vector<MpcStats> h;
    h.reserve(history_count_);
    const size_t cap = history_.size();
    for (size_t i = 0; i < history_count_; ++i)
      h.push_back(history_[(history_next_ + cap - history_count_ + i) % cap]);
    return h;
  }
  // The latest call's statistics (all zero before the first call).
  const MpcStats& lastStats() const noexcept { return last_; }
  // Control steps since the last reset, including those the history no longer holds.
  long calls() const noexcept { return calls_; }
  const Estimator& estimator() const noexcept { return ekf_; }
  const Options& options() const noexcept { return o_; }
  const Mat8& terminalWeight() const noexcept { return Qf_; }

  // The cost of U from x0 at time t under the current reference (a rollout; throws what
  // step() throws). For tests: the objective that solve() minimises.
  double cost(double t, const State& x0, const ControlRows& U) const {
    if (U.rows() != o_.horizon)
      throw ControllerSettingError("U rows", static_cast<double>(U.rows()),
                                   "must equal the horizon " + std::to_string(o_.horizon));
    State x = x0;
    const long i0 = referenceIndex(t);
    double J = 0;
    for (int k = 0; k < o_.horizon; ++k) {
      J += stageCost(x, U.row(k).transpose(), i0 + k);
      x = step(model_, x, U.row(k).transpose(), o_.dt, o_.step).x;
    }
    return J + terminalCost(x, i0 + o_.horizon);
  }

 private:
  void record(const MpcStats& st) noexcept {
    last_ = st;
    ++calls_;
    if (history_.empty()) return;
    history_[history_next_] = st;
    history_next_ = (history_next_ + 1) % history_.size();
    if (history_count_ < history_.size()) ++history_count_;
  }

  static double checkedDt(double dt) {
    if (!(std::isfinite(dt) && dt > 0))
      throw ControllerSettingError("dt", dt, "must be finite and > 0 [s]");
    return dt;
  }

  // Finite, and within kMaxControllerMagnitude (ekf.hpp says why): states, references.
  template <class M>
  static void requireFinite(const Eigen::MatrixBase<M>& m, const char* name) {
    for (Eigen::Index i = 0; i < m.rows(); ++i)
      for (Eigen::Index j = 0; j < m.cols(); ++j)
        if (!(std::abs(m(i, j)) <= kMaxControllerMagnitude))
          throw ControllerSettingError(
              std::string(name) + "[" + std::to_string(i) +
                  (m.cols() > 1 ? ", " + std::to_string(j) : "") + "]",
              m(i, j),
              std::isfinite(m(i, j)) ? "must be within +-1e6 (SI units)" : "must be finite");
  }

  void validate() const {
    if (o_.horizon < 1 || o_.horizon > 100000)
      throw ControllerSettingError("horizon", o_.horizon, "must be in [1, 100000] (intervals)");
    if (o_.max_iterations < 1)
      throw ControllerSettingError("max_iterations", o_.max_iterations, "must be >= 1");
    if (o_.max_rollouts < 1)
      throw ControllerSettingError("max_rollouts", o_.max_rollouts, "must be >= 1");
    if (o_.history_capacity < 0 || o_.history_capacity > 1000000)
      throw ControllerSettingError("history_capacity", o_.history_capacity,
                                   "must be in [0, 1000000] (control steps kept, ~80 B each)");
    if (!(std::isfinite(o_.tolerance) && o_.tolerance > 0))
      throw ControllerSettingError("tolerance", o_.tolerance, "must be finite and > 0");
    for (int i = 0; i < kNx; ++i)
      if (!(std::isfinite(o_.q[i]) && o_.q[i] >= 0))
        throw ControllerSettingError("q[" + std::to_string(i) + "]", o_.q[i],
                                     "must be finite and >= 0");
    for (int i = 0; i < kNu; ++i) {
      if (!(std::isfinite(o_.r[i]) && o_.r[i] > 0))
        throw ControllerSettingError("r[" + std::to_string(i) + "]", o_.r[i],
                                     "must be finite and > 0 (DDP needs a convex control cost)");
      if (!std::isfinite(o_.u_min[i]))
        throw ControllerSettingError("u_min[" + std::to_string(i) + "]", o_.u_min[i],
                                     "must be finite");
      if (!std::isfinite(o_.u_max[i]))
        throw ControllerSettingError("u_max[" + std::to_string(i) + "]", o_.u_max[i],
                                     "must be finite");
      if (!(o_.u_min[i] <= o_.u_max[i]))
        throw ControllerSettingError(
            "u_min[" + std::to_string(i) + "]", o_.u_min[i],
            "must be <= u_max[" + std::to_string(i) + "] = " + detail::exactNumber(o_.u_max[i]));
    }
    if (o_.q_terminal.size() != 0 && o_.q_terminal.size() != kNx)
      throw ControllerSettingError("q_terminal size", static_cast<double>(o_.q_terminal.size()),
                                   "must be 0 (Riccati) or " + std::to_string(kNx));
    for (Eigen::Index i = 0; i < o_.q_terminal.size(); ++i)
      if (!(std::isfinite(o_.q_terminal[i]) && o_.q_terminal[i] >= 0))
        throw ControllerSettingError("q_terminal[" + std::to_string(i) + "]", o_.q_terminal[i],
                                     "must be finite and >= 0");
    Penalty::validate(o_);
    detail::validateOptions(o_.step, kNx);
  }

  // The discrete-time LQR's cost-to-go at the target: the fixed point of the Riccati
  // recursion on the step sensitivities there (zero control). It makes the terminal cost
  // the infinite-horizon cost of the linearised crane, so N dt need not cover the move.
  Mat8 riccati(const State& target) const {
    const Mat8 Q = o_.q.asDiagonal();
    const Mat2 R = o_.r.asDiagonal();
    try {
      const StepResultOf<Model> s =
          step(model_, target, Control::Zero(), o_.dt, o_.step, StepSensitivity::state_control);
      const auto dare = solveDare<kNx, kNu>(s.dx_dx, s.dx_du, Q, R, 1e-10, 20000);
      if (dare.finite) return dare.P;
    } catch (const std::exception&) {
      // a target outside the domain has no linearisation: the stage weights instead
    }
    return Q;
  }

  long referenceIndex(double t) const {
    const double k = std::floor(t / o_.dt + 0.5);
    return k < 0 ? 0 : static_cast<long>(std::min(k, 1e15));
  }
  long refRow(long i) const { return std::min<long>(i, static_cast<long>(x_ref_.rows()) - 1); }

  // pen(x) and, if asked, its gradient and Gauss-Newton Hessian (added in place).
  double penalty(const State& x, State* g, Mat8* H) const { return Penalty::value(o_, x, g, H); }

  double stageCost(const State& x, const Control& u, long i) const {
    const State dx = x - x_ref_.row(refRow(i)).transpose();
    const Control du = u - u_ref_.row(refRow(i)).transpose();
    return dx.dot(o_.q.cwiseProduct(dx)) + du.dot(o_.r.cwiseProduct(du)) +
           penalty(x, nullptr, nullptr);
  }
  double terminalCost(const State& x, long i) const {
    const State dx = x - x_ref_.row(refRow(i)).transpose();
    return dx.dot(Qf_ * dx) + penalty(x, nullptr, nullptr);
  }

  // Rolls out from x0: u_k = clamp(Ubar_k + alpha k_k + K_k (x_k - Xbar_k)) (alpha < 0:
  // U as given), with sensitivities. Returns false when a step fails.
  bool rollout(const State& x0, long i0, double alpha, ControlRows& U, StateRows& X,
               std::vector<Mat8>& A, std::vector<Mat82>& B, double& J, long& steps) const {
    const int N = o_.horizon;
    State x = x0;
    J = 0;
    try {
      for (int k = 0; k < N; ++k) {
        X.row(k) = x.transpose();
        Control u = U_.row(k).transpose();
        if (alpha >= 0) {
          const State dx = x - X_.row(k).transpose();
          u += alpha * gains_.d[static_cast<size_t>(k)] + gains_.K[static_cast<size_t>(k)] * dx;
          u = u.cwiseMax(o_.u_min).cwiseMin(o_.u_max);
        }
        U.row(k) = u.transpose();
        J += stageCost(x, u, i0 + k);
        const StepResultOf<Model> s =
            step(model_, x, u, o_.dt, o_.step, StepSensitivity::state_control);
        steps += s.stats.steps;
        A[k] = s.dx_dx;
        B[k] = s.dx_du;
        x = s.x;
      }
      X.row(N) = x.transpose();
      J += terminalCost(x, i0 + N);
    } catch (const std::exception&) {
      // SolverError / DomainError: the rollout left the domain (or the solver gave up)
      return false;
    }
    return std::isfinite(J);
  }

  // Backward pass around (X_, U_, A_, B_) (control/box_ddp.hpp): the steps and gains of
  // gains_ and the predicted decrease terms (dV1 = sum d'Qu, dV2 = sum 0.5 d'Quu d).
  // False if Quu + mu I is not positive definite.
  bool backward(long i0, double mu, double& dV1, double& dV2) {
    const int N = o_.horizon;
    const Mat8 Qs = o_.q.asDiagonal();
    const Mat2 Rs = o_.r.asDiagonal();
    State xN = X_.row(N).transpose();
    State Vx = 2 * Qf_ * (xN - x_ref_.row(refRow(i0 + N)).transpose());
    Mat8 Vxx = 2 * Qf_;
    penalty(xN, &Vx, &Vxx);
    const bool ok = boxDdpBackward<kNx, kNu>(
        N, A_, B_, Vx, Vxx, mu,
        [&](int k, DdpStage<kNx, kNu>& s) {
          const State x = X_.row(k).transpose();
          const Control u = U_.row(k).transpose();
          s.lx = 2 * o_.q.cwiseProduct(x - x_ref_.row(refRow(i0 + k)).transpose());
          s.lxx = 2 * Qs;
          penalty(x, &s.lx, &s.lxx);
          s.lu = 2 * o_.r.cwiseProduct(u - u_ref_.row(refRow(i0 + k)).transpose());
          s.luu = 2 * Rs;
          s.lower = o_.u_min - u;
          s.upper = o_.u_max - u;
        },
        gains_);
    dV1 = gains_.dV1;
    dV2 = gains_.dV2;
    return ok;
  }

  // One control step. With a previous plan the first iteration is a real-time
  // iteration: the backward pass runs on the shifted previous trajectory and its
  // sensitivities, and the forward pass from the new estimate (its feedback gains absorb
  // the estimate's change) is the first rollout, so no rollout is spent on the warm start
  // itself. Further iterations are plain DDP with a line search, within max_rollouts.
  Control control(double t, const State& x0, MpcStats& st) {
    const int N = o_.horizon;
    const long i0 = referenceIndex(t);
    ControlRows shifted = U_;
    if (have_plan_ && N > 1) {
      shifted.topRows(N - 1) = U_.bottomRows(N - 1);
      shifted.row(N - 1) = U_.row(N - 1);
      X_.topRows(N) = X_.bottomRows(N).eval();
      std::rotate(A_.begin(), A_.begin() + 1, A_.end());
      std::rotate(B_.begin(), B_.begin() + 1, B_.end());
      A_[N - 1] = A_[N - 2];
      B_[N - 1] = B_[N - 2];
    }
    U_ = shifted;
    ControlRows U(N, kNu);
    StateRows X(N + 1, kNx);
    std::vector<Mat8> At(N);
    std::vector<Mat82> Bt(N);
    double J = std::numeric_limits<double>::infinity();
    int rollouts = 0;
    double mu = 1e-9;
    bool nominal_is_rollout = false;
    auto plainRollout = [&]() {
      ++rollouts;
      if (rollout(x0, i0, -1.0, U, X, A_, B_, J, st.integrator_steps)) {
        X_ = X;
        return true;
      }
      ++st.failed_trials;
      return false;
    };
    if (have_plan_) {
      double dV1 = 0, dV2 = 0;
      bool ok = false;
      if (backward(i0, mu, dV1, dV2)) {
        for (double alpha = 1.0; alpha >= 0.25 && rollouts < o_.max_rollouts; alpha *= 0.5) {
          ++rollouts;
          double Jt = 0;
          if (rollout(x0, i0, alpha, U, X, At, Bt, Jt, st.integrator_steps)) {
            U_ = U;
            X_ = X;
            A_.swap(At);
            B_.swap(Bt);
            J = Jt;
            ok = true;
            break;
          }
          ++st.failed_trials;
        }
      }
      if (ok) ++st.iterations;
      nominal_is_rollout = ok || plainRollout();
    } else {
      nominal_is_rollout = plainRollout();
    }
    if (!nominal_is_rollout) {
      U_ = restPlan();
      if (!plainRollout()) return fallback(shifted, st);
    }
    st.cost_initial = J;
    // the backward pass also tells whether the applied plan is converged, so it runs
    // once more after the last iteration (it costs a fraction of a rollout)
    for (;;) {
      double dV1 = 0, dV2 = 0;
      while (!backward(i0, mu, dV1, dV2) && mu <= 1e10) mu = std::max(10 * mu, 1e-6);
      if (mu > 1e10) break;
      if (-dV1 <= o_.tolerance * (1 + std::abs(J))) {
        st.converged = true;
        break;
      }
      if (st.iterations >= o_.max_iterations || rollouts >= o_.max_rollouts) break;
      bool accepted = false;
      for (double alpha = 1.0; alpha > 1e-3 && rollouts < o_.max_rollouts; alpha *= 0.5) {
        ++rollouts;
        double Jt = 0;
        if (!rollout(x0, i0, alpha, U, X, At, Bt, Jt, st.integrator_steps)) {
          ++st.failed_trials;
          continue;
        }
        const double predicted = -(alpha * dV1 + alpha * alpha * dV2);
        if (J - Jt >= 1e-4 * predicted && Jt < J) {
          U_ = U;
          X_ = X;
          A_.swap(At);
          B_.swap(Bt);
          J = Jt;
          accepted = true;
          break;
        }
      }
      ++st.iterations;
      // no decrease along the Newton direction: more regularisation, towards the gradient
      mu = accepted ? std::max(mu / 10, 1e-9) : std::max(100 * mu, 1e-4);
      if (mu > 1e10) break;
    }
    st.cost = J;
    have_plan_ = true;
    u_last_ = U_.row(0).transpose();
    return u_last_;
  }

  // The plan that holds the force nearest to zero the bounds allow: the first plan, and
  // the one tried when the warm start fails. A rollout takes its plan as given, so a
  // plan of zeros outside the box (bounds of [1e6, 1e6] N) was applied as such.
  ControlRows restPlan() const {
    const Control u0 = Control::Zero().cwiseMax(o_.u_min).cwiseMin(o_.u_max);
    return u0.transpose().replicate(o_.horizon, 1);
  }

  Control fallback(const ControlRows& shifted, MpcStats& st) {
    st.fallback = true;
    U_ = shifted;
    u_last_ = (have_plan_ ? Control(U_.row(0).transpose()) : Control::Zero())
                  .cwiseMax(o_.u_min)
                  .cwiseMin(o_.u_max);
    st.cost = std::numeric_limits<double>::quiet_NaN();
    st.cost_initial = st.cost;
    return u_last_;
  }

  Model model_;
  Options o_;
  Estimator ekf_;
  StateRows x_ref_;
  ControlRows u_ref_;
  Mat8 Qf_ = Mat8::Identity();
  ControlRows U_;
  StateRows X_;
  std::vector<Mat8> A_;
  std::vector<Mat82> B_;
  DdpGains<kNx, kNu> gains_;  // the last backward pass's steps and gains
  Control u_last_ = Control::Zero();
  bool have_plan_ = false;
  std::vector<MpcStats> history_;  // ring of history_capacity entries
  size_t history_next_ = 0;        // where the next entry goes
  size_t history_count_ = 0;       // entries held
  long calls_ = 0;
  MpcStats last_;
};
using Mpc = MpcOf<CraneModel>;

}  // namespace crane3d
