// crane3d: explicit embedded Runge-Kutta back end (DOP853, DOPRI5) with a discrete
// adjoint. Header-only, needs only the core (no SUNDIALS).
//
// Forward: each control interval [t_k, t_{k+1}) is integrated with adaptive steps that
// end exactly on t_{k+1}; the controller's step is carried into the next interval,
// scaled by SolverOptions::restart_factor (a one-step method restarts for free, unlike
// BDF, which starts again at order 1). The running cost is a quadrature state
// q' = g(x, u, t) under the same error control, so J = q(T) + phi(x(T)).
//
// Gradient (discrete adjoint): with the accepted steps (t_n, h_n) frozen, J is a
// composition of the steps x_{n+1} = x_n + h sum_i b_i K_i, K_i = F(Y_i, u),
// Y_i = x_n + h sum_{j<i} a_ij K_j, q_{n+1} = q_n + h sum_i b_i g(Y_i). Going back from
// lambda_N = phi_x(x_N), per step and stage i = s-1..0:
//   Kbar_i = h b_i lambda_{n+1} + h sum_{j>i} a_ji Ybar_j,
//   Ybar_i = F_x(Y_i)^T Kbar_i + h b_i g_x(Y_i)^T,
//   dJ/dU_k += F_u(Y_i)^T Kbar_i + h b_i g_u(Y_i)^T,   dJ/dp += F_p(Y_i)^T Kbar_i,
// and lambda_n = lambda_{n+1} + sum_i Ybar_i. The gradient is therefore the exact
// derivative of the J the forward pass computed (to rounding), not an approximation of
// the continuous adjoint. The stages are recomputed from a tape of (t_n, h_n, x_n),
// 80 bytes a step, and the stages' transcendental values (48 bytes a stage), with which
// the model repeats only F's algebra; the three products per stage come from one reverse
// sweep (CraneModel::vectorJacobianProduct). Under SolverOptions::memory_limit the
// forward pass keeps only the interval starts and the backward pass rebuilds the tape
// block by block.
//
// Errors are the back-end-neutral ones of sim/types.hpp: a stage outside the
// model's domain rejects the step (h / 4); when that cannot be avoided the pass ends
// with IntegrationDomainError. The step budget ends with SolverError, which says when
// the steps were limited by stability (a stiff problem: use BDF).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "crane3d/sim/erk/tableaus.hpp"
#include "crane3d/sim/types.hpp"

namespace crane3d {

namespace erk {

// The accepted step n: it starts at t with state x and has length h.
template <int NX>
struct BasicStepRecord {
  double t, h;
  Eigen::Matrix<double, NX, 1> x;
};

// Controller state at the start of an interval: enough to repeat the interval exactly.
template <int NX>
struct BasicCheckpoint {
  Eigen::Matrix<double, NX, 1> x;
  double q = 0.0;  // running-cost quadrature so far
  double h = 0.0;  // first trial step
  double err_old = 1e-4;
};
using StepRecord = BasicStepRecord<kNx>;
using Checkpoint = BasicCheckpoint<kNx>;
using crane3d::StepResult;
using crane3d::StepSensitivity;

// The model's sizes and vector types inside the back end's classes.
#define CRANE3D_ERK_MODEL_TYPES(Model)           \
  static constexpr int NX = Model::nx;           \
  static constexpr int NU = Model::nu;           \
  static constexpr int NP = Model::np;           \
  using State = StateOf<Model>;                  \
  using Control = ControlOf<Model>;              \
  using ParamVector = ParamVectorOf<Model>;      \
  using Cost = CostOf<Model>;                    \
  using StepRecord = BasicStepRecord<Model::nx>; \
  using Checkpoint = BasicCheckpoint<Model::nx>;

// What a model can hand the adjoint of one stage evaluation so that it need not repeat it
// in full (CraneModel: its transcendental values, see calcFrom); nothing for other models.
template <class M, class = void>
struct StageValuesOf {
  struct type {};
  static constexpr bool value = false;
};
template <class M>
struct StageValuesOf<M, std::void_t<typename M::Transcendentals>> {
  using type = typename M::Transcendentals;
  static constexpr bool value = true;
};

template <class Tab, class Model = CraneModel>
class Integrator {
 public:
  CRANE3D_ERK_MODEL_TYPES(Model)
  static constexpr int S = Tab::kStages;
  using Data = typename Model::Data;
  using StageValues = typename StageValuesOf<Model>::type;
  static constexpr bool kStageValues = StageValuesOf<Model>::value;
  // Bytes the gradient keeps per accepted step: the record and its stages' values.
  static constexpr std::size_t kRecordBytes =
      sizeof(StepRecord) + (kStageValues ? S * sizeof(StageValues) : 0);

  Integrator(const Model& model, const SolverOptions& o, const Cost* cost)
      : model_(model), o_(o), cost_(cost), n_(cost ? NX + 1 : NX) {
    for (int i = 0; i <= S; ++i) fd_[i] = &data_[i];
    if (o.atol_state) {
      atol_ = *o.atol_state;
    } else {
      atol_.setConstant(o.atol);
    }
  }

  SolverStats stats;
  long step_budget = std::numeric_limits<long>::max();

  // Hairer's starting step estimate (Solving ODEs I, II.4) at interval 0 when h_init = 0.
  double initialStep(double t0, double t1, const State& x0, const Control& u, int k) {
    double f0q = 0;
    State f0;
    if (!eval(t0, k, x0, u, f0, f0q, d_)) domainFail(t0);
    double dnf = 0, dny = 0;
    for (int i = 0; i < NX; ++i) {
      const double sk = atol_[i] + o_.rtol * std::abs(x0[i]);
      dnf += (f0[i] / sk) * (f0[i] / sk);
      dny += (x0[i] / sk) * (x0[i] / sk);
    }
    double h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : std::sqrt(dny / dnf) * 0.01;
    h = std::min(h, hmax(t1 - t0));
    State f1;
    double f1q = 0;
    const State x1 = x0 + h * f0;
    if (!eval(t0 + h, k, x1, u, f1, f1q, d_)) return h;
    double der2 = 0;
    for (int i = 0; i < NX; ++i) {
      const double sk = atol_[i] + o_.rtol * std::abs(x0[i]);
      der2 += ((f1[i] - f0[i]) / sk) * ((f1[i] - f0[i]) / sk);
    }
    der2 = std::sqrt(der2) / h;
    const double der12 = std::max(std::abs(der2), std::sqrt(dnf));
    const double h1 =
        der12 <= 1e-15 ? std::max(1e-6, h * 1e-3) : std::pow(0.01 / der12, 1.0 / Tab::kOrder);
    return std::min({100 * h, h1, hmax(t1 - t0)});
  }

  // Integrates interval k from (t0, x, q) to t1 with control u; cp holds the controller
  // state on entry and on exit. tape (optional) receives every accepted step, dense(t_old,
  // h, this) is called after each one so that interpolate() can serve output times.
  // jump_follows: the control may jump at t1, so the next interval starts at
  // restart_factor times the carried step; a piece of an interval (split at a measurement
  // time) carries it whole. stage_tape (optional) receives the S stage values of every
  // accepted step, for adjointStep.
  template <class Dense>
  void interval(int k, double t0, double t1, const Control& u, State& x, double& q, Checkpoint& cp,
                std::vector<StepRecord>* tape, Dense&& dense, bool jump_follows = true,
                std::vector<StageValues>* stage_tape = nullptr) {
    double t = t0;
    keep_values_ = kStageValues && stage_tape;
    if (!eval(t, k, x, u, K_[0], G_[0], *fd_[0])) domainFail(t);
    keep(0);
    const double h_cap = std::min(hmax(t1 - t0), stableStep(x, u, hmax(t1 - t0)));
    double h = std::min(cp.h, h_cap);
    bool rejected = false;
    int domain_rejects = 0;
    const double span = t1 - t0;
    while (true) {
      bool last = false;
      if (t + h >= t1 - 1e-12 * span) {
        h = t1 - t;
        last = true;
      }
      if (stats.steps + stats.err_test_fails >= step_budget) budgetFail(t);
      // stages 1..S-1 and the candidate x_new = Y_S, with F(x_new) (first same as last)
      if (!forwardStages(t, h, k, x, u, std::make_integer_sequence<int, S>())) {
        // outside the domain: a smaller step may stay inside (a trial state overshot)
        ++stats.err_test_fails;
        if (++domain_rejects > 40 || h < minStep(t)) domainFail(t);
        h *= 0.25;
        rejected = true;
        last = false;
        continue;
      }
      double qn = q;
      if (cost_) qn = q + h * combineScalar<RowA<S>>(G_, std::make_integer_sequence<int, S>());
      const double err = errorNorm(x, Y_[S], q, qn, h);
      if (!(err <= 1.0)) {
        ++stats.err_test_fails;
        const double fac11 = std::isfinite(err) ? errPower(err) : 1e10;
        h /= std::min(1.0 / Tab::kFacMin, fac11 / Tab::kSafety);
        rejected = true;
        if (h < minStep(t)) stepFail(t, h);
        continue;
      }
      // accepted
      ++stats.steps;
      domain_rejects = 0;
      const double fac11 = errPower(err);
      double fac = fac11;
      if constexpr (Tab::kBeta != 0.0) fac /= std::pow(cp.err_old, Tab::kBeta);
      fac = std::max(1.0 / Tab::kFacMax, std::min(1.0 / Tab::kFacMin, fac / Tab::kSafety));
      double hnew = h / fac;
      // a step that the stability bound held below what accuracy allowed is a stiff one
      if (stiffAtStep(h) || (h_cap < span && h >= h_cap && hnew > h_cap)) ++stats.stiff_steps;
      cp.err_old = std::max(err, 1e-4);
      if (rejected) hnew = std::min(hnew, h);
      rejected = false;
      if (tape) tape->push_back(StepRecord{t, h, x});
      if (kStageValues && stage_tape) stage_tape->insert(stage_tape->end(), values_, values_ + S);
      const double t_old = t;
      x_old_ = x;
      x = Y_[S];
      q = qn;
      t = last ? t1 : t + h;
      dense_ready_ = false;
      dense_t_ = t_old;
      dense_h_ = h;
      dense(t_old, t, *this);
      K_[0] = K_[S];  // first same as last
      G_[0] = G_[S];
      values_[0] = values_[S];
      std::swap(fd_[0], fd_[S]);
      h = std::min(hnew, h_cap);
      if (last) break;
    }
    cp.h = jump_follows ? h * o_.restart_factor : h;
  }

  // The state at t_old + theta h of the last accepted step (continuous extension).
  State interpolate(double theta, const Control& u, int k) {
    if (!dense_ready_) prepareDense(u, k);
    const State& x0 = x_old_;
    const double s = theta, s1 = 1.0 - theta;
    if constexpr (Tab::kDenseExtra == 0) {
      return x0 + s * (r_[0] + s1 * (r_[1] + s * (r_[2] + s1 * r_[3])));
    } else {
      return x0 + s * (r_[0] +
                       s1 * (r_[1] +
                             s * (r_[2] + s1 * (r_[3] + s * (r_[4] + s1 * (r_[5] + s * r_[6]))))));
    }
  }

  // Forward-mode sensitivities of the step just accepted, the tangent of the adjoint below:
  // dK_i = F_x(Y_i) dY_i + F_theta(Y_i), dY_i = Sx + h sum_{j<i} a_ij dK_j,
  // Sx <- Sx + h sum_i b_i dK_i, for the columns theta = (x0 [columns 0 .. U0), u (2)
  // [, p (NP)]), from the stages as the forward pass left them (call it from
  // interval()'s dense callback: no recomputation). The product uses the model's
  // structure (CraneModel::kKinematicRows): the top rows of dK are dY's velocity rows and
  // F_x's position columns are zero, so the 8 x 8 product shrinks to 4 x 6.
  template <int C, int U0 = NX>
  void tangentAccepted(const Control& u, Eigen::Matrix<double, NX, C>& Sx) {
    Y_[0] = x_old_;
    for (int i = 0; i < S; ++i) {
      model_.calcDiff(*fd_[i], Y_[i], u);
      if constexpr (C == U0 + NU + NP) model_.calcDiffParams(*fd_[i], Y_[i], u);
    }
    stats.jac_evals += S;
    // Column by column: one column's stage tangents (S vectors) stay in L1 and each stage
    // sum in registers, where S blocks of 8 x C spilled every partial sum (the block form
    // spent 1,900 instructions a stage, mostly moving partial sums; callgrind).
    const Data* fd[S];
    for (int i = 0; i < S; ++i) fd[i] = fd_[i];
    const double h = dense_h_;
    for (int c = 0; c < C; ++c) {
      const int forcing = c < U0 ? -1 : c - U0;  // column of [F_u F_p] that drives it, if any
      tangentColumn(Sx.col(c).data(), forcing, h, fd, std::make_integer_sequence<int, S>());
    }
  }

  // The tangent of a recorded step (stages recomputed) for chosen columns only, Sx =
  // [dx/dx0 (x0_cols = 0 or 8) | dx/dp_c for c in params[0..np)]: identification needs a
  // few parameters' columns, and each column costs a 4 x 6 product per stage (Block has
  // fixed maximum size: no heap).
  template <class Block>
  void tangentStepColumns(const StepRecord& r, const Control& u, Block& Sx, int x0_cols,
                          const int* params, int np) {
    const double h = r.h;
    backwardStages(r.x, h, u, std::make_integer_sequence<int, S>());
    stats.rhs_evals += S;
    stats.jac_evals += S;
    const Eigen::Index cols = Sx.cols();
    Block dK[S];
    Block acc = Block::Zero(NX, cols);
    for (int i = 0; i < S; ++i) {
      Block dY = Sx;
      for (int j = 0; j < i; ++j)
        if (Tab::a[i][j] != 0.0) dY += (h * Tab::a[i][j]) * dK[j];
      // the structured product of tangentAccepted
      constexpr int Q = ModelTraits<Model>::kinematic_rows;
      constexpr int P = ModelTraits<Model>::translation_states;
      dK[i].resize(NX, cols);
      if constexpr (Q > 0) dK[i].topRows(Q) = dY.bottomRows(NX - Q);
      dK[i].bottomRows(NX - Q).noalias() =
          data_[i].df_dx.template block<NX - Q, NX - P>(Q, P).lazyProduct(dY.bottomRows(NX - P));
      if (np > 0) {
        model_.calcDiffParams(data_[i], Y_[i], u);
        for (int c = 0; c < np; ++c) dK[i].col(x0_cols + c) += data_[i].df_dp.col(params[c]);
      }
      if (Tab::a[S][i] != 0.0) acc += Tab::a[S][i] * dK[i];
    }
    Sx += h * acc;
    ++stats.steps;
  }

  // The discrete adjoint of one recorded step (see the header comment): lam is
  // lambda_{n+1} on entry and lambda_n on exit; dU and dp accumulate.
  // values (optional): the step's S stage values from interval()'s stage_tape.
  void adjointStep(const StepRecord& r, int k, const Control& u, State& lam, Control& dU,
                   ParamVector& dp, bool param_gradient, const StageValues* values = nullptr) {
    const double h = r.h;
    adjointStageStates(r.x, h, u, values, std::make_integer_sequence<int, S>());
    stats.rhs_evals += S;
    stats.jac_evals += S;
    State lam_sum = State::Zero();
    adjointStages(r.t, h, k, u, lam, dU, dp, param_gradient, lam_sum,
                  std::make_integer_sequence<int, S>());
    lam += lam_sum;
    ++stats.steps;
  }

 private:
  // Linear combinations with the tableau's coefficients unrolled at compile time, zero
  // coefficients dropped (a runtime loop over the table spent more than F itself).
  template <int I>
  struct RowA {
    template <int J>
    static constexpr double at() {
      return Tab::a[I][J];
    }
  };
  // Component by component, so that each sum stays in registers: as a chain of Eigen
  // `s += a K_j` the compiler kept one out-of-line call and a store of s per term, which
  // made the stage states cost a sixth of a forward pass (callgrind). The order of the
  // additions is the same as that chain's.
  template <class Row, int... J>
  static double combineAt(const State* K, int c, std::integer_sequence<int, J...>) {
    (void)K;
    (void)c;
    double v = 0.0;
    ((Row::template at<J>() != 0.0 ? (void)(v += Row::template at<J>() * K[J][c]) : (void)0), ...);
    return v;
  }
  template <class Row, int... J>
  static double combineScalar(const double* G, std::integer_sequence<int, J...>) {
    double s = 0;
    ((Row::template at<J>() != 0.0 ? (void)(s += Row::template at<J>() * G[J]) : (void)0), ...);
    return s;
  }

  // One column of tangentAccepted: the stages in order, then the column's update. dY's
  // position rows are never formed, since F does not read them. Everything it reads is
  // passed in and it writes only its locals until the end: reached through the
  // integrator's members, the loads could not be kept across the stores, which cost 35%
  // more instructions where the integrator lives on the heap (a Stepper's).
  template <int... I>
  static void tangentColumn(double* sx, int forcing, double h, const Data* const* fd,
                            std::integer_sequence<int, I...>) {
    State dK[S];
    (tangentStage<I>(sx, dK, forcing, h, *fd[I]), ...);
    for (int r = 0; r < NX; ++r)
      sx[r] += h * combineAt<RowA<S>>(dK, r, std::make_integer_sequence<int, S>());
  }
  template <int I>
  static void tangentStage(const double* sx, State* dK, int forcing, double h, const Data& d) {
    constexpr int Q = ModelTraits<Model>::kinematic_rows;
    constexpr int P = ModelTraits<Model>::translation_states;
    double dy[NX - P];  // rows P .. NX of dY_I
    for (int r = P; r < NX; ++r)
      dy[r - P] = sx[r] + h * combineAt<RowA<I>>(dK, r, std::make_integer_sequence<int, I>());
    for (int r = 0; r < Q; ++r) dK[I][r] = dy[r + Q - P];
    // the 4 x 6 product as plain loops of fixed length (unrolled)
    for (int r = Q; r < NX; ++r) {
      double v = 0.0;
      for (int c = P; c < NX; ++c) v += d.df_dx(r, c) * dy[c - P];
      dK[I][r] = v;
    }
    if (forcing >= NU) {
      for (int r = Q; r < NX; ++r) dK[I][r] += d.df_dp(r, forcing - NU);
    } else if (forcing >= 0) {
      for (int r = Q; r < NX; ++r) dK[I][r] += d.df_du(r, forcing);
    }
  }

  // Y_I = x + h sum_{j<I} a_Ij K_j: one function for the forward pass and the adjoint,
  // so that both see bit-identical stage states.
  template <int I>
  void stageState(const State& x, double h) {
    for (int c = 0; c < NX; ++c)
      Y_[I][c] = x[c] + h * combineAt<RowA<I>>(K_, c, std::make_integer_sequence<int, I>());
  }

  template <int... I>
  bool forwardStages(double t, double h, int k, const State& x, const Control& u,
                     std::integer_sequence<int, I...>) {
    return ((stageState<I + 1>(x, h), eval(t + Tab::c[I + 1] * h, k, Y_[I + 1], u, K_[I + 1],
                                           G_[I + 1], *fd_[I + 1], costUsed<I + 1>()) &&
                                          keep(I + 1)) &&
            ...);
  }
  // Whether the quadrature uses stage I's running cost: in the step (b_I), an error
  // estimate, or as the next step's first stage (I = S). DOP853's stages 1-4 (DOPRI5's 1)
  // need F only.
  template <int I>
  static constexpr bool costUsed() {
    return I == S || Tab::a[S][I] != 0.0 || RowE::template at<I>() != 0.0 ||
           RowE3::template at<I>() != 0.0;
  }
  // the stage values of stage i's evaluation into slot i, if interval() keeps them
  bool keep(int i) {
    if constexpr (kStageValues) {
      if (keep_values_) values_[i] = Model::transcendentals(*fd_[i]);
    } else {
      (void)i;
    }
    return true;
  }

  template <int... I>
  void backwardStages(const State& x, double h, const Control& u,
                      std::integer_sequence<int, I...>) {
    ((stageState<I>(x, h), model_.calc(data_[I], Y_[I], u), model_.calcDiff(data_[I], Y_[I], u),
      K_[I] = data_[I].f),
     ...);
  }

  // The stages of a recorded step again for the adjoint, whose products need calc's
  // intermediates only; from the forward pass's stage values where it kept them, which
  // skips the transcendental functions (the same numbers, so the same stage states).
  template <int... I>
  void adjointStageStates(const State& x, double h, const Control& u, const StageValues* values,
                          std::integer_sequence<int, I...>) {
    ((stageState<I>(x, h), stageAgain(data_[I], values ? &values[I] : nullptr, Y_[I], u),
      K_[I] = data_[I].f),
     ...);
  }
  void stageAgain(Data& d, const StageValues* v, const State& y, const Control& u) const {
    if constexpr (kStageValues) {
      if (v) {
        model_.calcFrom(d, *v, y, u);
        return;
      }
    }
    model_.calc(d, y, u);
  }

  // Column I of the tableau below the diagonal: the stages j > I that Y_j takes K_I into.
  template <int I>
  struct ColA {
    template <int J>
    static constexpr double at() {
      return J > I ? Tab::a[J][I] : 0.0;
    }
  };

  // The stages of one step backward, S-1 down to 0, unrolled at compile time: each Kbar_I
  // gathers h sum_{j>I} a_jI Ybar_j from the stages already done (in registers, zero
  // coefficients dropped) instead of a runtime loop scattering into accumulators, and the
  // stages with b_I = 0 skip the running cost's gradient.
  template <int... I>
  void adjointStages(double t, double h, int k, const Control& u, const State& lam, Control& dU,
                     ParamVector& dp, bool param_gradient, State& lam_sum,
                     std::integer_sequence<int, I...>) {
    (adjointStage<S - 1 - I>(t, h, k, u, lam, dU, dp, param_gradient, lam_sum), ...);
  }

  template <int I>
  void adjointStage(double t, double h, int k, const Control& u, const State& lam, Control& dU,
                    ParamVector& dp, bool param_gradient, State& lam_sum) {
    constexpr double b = Tab::a[S][I];
    const double hb = h * b;
    State Kbar;
    for (int c = 0; c < NX; ++c) {
      const double pulled = h * combineAt<ColA<I>>(Ybar_, c, std::make_integer_sequence<int, S>());
      Kbar[c] = b != 0.0 ? hb * lam[c] + pulled : pulled;
    }
    State gx = State::Zero();
    Control gu = Control::Zero();
    if (b != 0.0 && cost_) {
      cost_->running(t + Tab::c[I] * h, k, Y_[I], u, &gx, &gu);
      gx *= hb;
      gu *= hb;
    }
    // Ybar_I = F_x^T Kbar_I + h b_I g_x^T, and the F_u^T, F_p^T products, in one sweep
    State fx;
    Control fu;
    ParamVector fp;
    model_.vectorJacobianProduct(data_[I], Y_[I], u, Kbar, fx, fu, param_gradient ? &fp : nullptr);
    Ybar_[I] = fx + gx;
    dU += fu + gu;
    if (param_gradient) dp += fp;
    lam_sum += Ybar_[I];
  }

  // F (and g, where with_cost) at stage state y into d, behind the domain checks.
  bool eval(double t, int k, const State& y, const Control& u, State& f, double& g, Data& d,
            bool with_cost = true) {
    ++stats.rhs_evals;
    DomainStatus st = model_.tryCalc(d, y, u);
    if (!st) {
      last_failure_ = st;
      return false;
    }
    // inside the horizontal margin: stop at once, since retrying with smaller steps is
    // what creeps towards the singular rope
    st = detail::marginStatus(model_, d, o_.horizontal_margin);
    if (!st) {
      last_failure_ = st;
      domainFail(t);
    }
    f = d.f;
    if (cost_ && with_cost) {
      g = cost_->running(t, k, y, u, nullptr, nullptr);
      if (!std::isfinite(g)) {
        last_failure_.condition = DomainCondition::non_finite_result;
        last_failure_.values = {{-1.0, g}};
        return false;
      }
    }
    return true;
  }

  struct RowE {
    template <int J>
    static constexpr double at() {
      if constexpr (Tab::kDenseExtra == 0) {
        return Tab::e[J];
      } else {
        return Tab::e5[J];
      }
    }
  };
  struct RowE3 {
    template <int J>
    static constexpr double at() {
      if constexpr (Tab::kDenseExtra == 0) {
        return 0.0;
      } else {
        return Tab::e3[J];
      }
    }
  };

  // Hairer's norms: RMS over the states (and the quadrature) scaled by atol + rtol |x|;
  // DOP853 blends its order-5 and order-3 estimates.
  double errorNorm(const State& x0, const State& x1, double q0, double q1, double h) const {
    constexpr auto all = std::make_integer_sequence<int, S + 1>();
    // one pass over the components: both estimates share the scale sk
    double s_main = 0, s3 = 0;
    for (int c = 0; c < NX; ++c) {
      const double sk = atol_[c] + o_.rtol * std::max(std::abs(x0[c]), std::abs(x1[c]));
      const double e5 = combineAt<RowE>(K_, c, all) / sk;
      s_main += e5 * e5;
      if constexpr (Tab::kDenseExtra != 0) {
        const double e3 = combineAt<RowE3>(K_, c, all) / sk;
        s3 += e3 * e3;
      }
    }
    if (cost_) {
      const double qs = o_.atol + o_.rtol * std::max(std::abs(q0), std::abs(q1));
      const double e_q = combineScalar<RowE>(G_, all) / qs;
      s_main += e_q * e_q;
      if constexpr (Tab::kDenseExtra != 0) {
        const double e3_q = combineScalar<RowE3>(G_, all) / qs;
        s3 += e3_q * e3_q;
      }
    }
    if constexpr (Tab::kDenseExtra == 0) {
      (void)s3;
      return std::abs(h) * std::sqrt(s_main / n_);
    } else {
      double deno = s_main + 0.01 * s3;
      if (!(deno > 0)) deno = 1.0;
      return std::abs(h) * s_main / std::sqrt(deno * n_);
    }
  }

  // Hairer's stiffness test: h |lambda| ~ h |K_S - K_{S-1}| / |x_new - Y_{S-1}| against the
  // boundary of the method's stability region (both tableaus have c_{S-1} = c_S = 1).
  bool stiffAtStep(double h) const {
    const double num = (K_[S] - K_[S - 1]).squaredNorm();
    const double den = (Y_[S] - Y_[S - 1]).squaredNorm();
    return den > 0 && h * std::sqrt(num / den) > Tab::kStiffLimit;
  }

  void prepareDense(const Control& u, int k) {
    const double h = dense_h_;
    const State dx = Y_[S] - x_old_;
    r_[0] = dx;
    r_[1] = h * K_[0] - dx;
    r_[2] = dx - h * K_[S] - r_[1];
    if constexpr (Tab::kDenseExtra == 0) {
      State s = State::Zero();
      for (int j = 0; j <= S; ++j) s += Tab::d[j] * K_[j];
      r_[3] = h * s;
    } else {
      // three extra stages, then the four highest coefficients
      for (int i = S + 1; i <= S + Tab::kDenseExtra; ++i) {
        State s = State::Zero();
        for (int j = 0; j < i; ++j)
          if (Tab::a[i][j] != 0.0) s += Tab::a[i][j] * K_[j];
        double g = 0;
        const State y = x_old_ + h * s;
        if (!eval(dense_t_ + Tab::c[i] * h, k, y, u, K_[i], g, d_)) domainFail(dense_t_);
      }
      for (int r = 0; r < 4; ++r) {
        State s = State::Zero();
        for (int j = 0; j <= S + Tab::kDenseExtra; ++j)
          if (Tab::d[r][j] != 0.0) s += Tab::d[r][j] * K_[j];
        r_[3 + r] = h * s;
      }
    }
    dense_ready_ = true;
  }

  // The largest step with h rho <= stability_bound kStiffLimit at x (*fd_[0] holds calc at
  // (x, u)), rho bounded from above by Gelfand's formula rho <= ||A^16||^(1/16) (four
  // squarings; the plain norm overestimates the lab crane's rho at rest by 2x). Only evaluated
  // where the norm says the bound could bind. The limit is the stability boundary on the negative
  // real axis, where the friction modes lie; the pendulum's imaginary pair is two orders of
  // magnitude smaller.
  //
  // Where F does not depend on the first two states (the crane's cart positions: their
  // columns of dF/dx are zero), those are eigenvalues 0 and rho is that of the 6 x 6 block
  // of the others, whose squarings cost 40% of the 8 x 8 ones.
  double stableStep(const State& x, const Control& u, double h) {
    if (!(o_.stability_bound > 0)) return h;
    model_.calcDiff(*fd_[0], x, u);
    const auto& A = fd_[0]->df_dx;
    constexpr int P = ModelTraits<Model>::translation_states;
    if constexpr (P > 0)
      if (A.template leftCols<P>().isZero(0.0))
        return stableStep(A.template bottomRightCorner<NX - P, NX - P>(), h);
    return stableStep(A, h);
  }
  template <class M>
  double stableStep(const M& A, double h) const {
    using Square = Eigen::Matrix<double, M::RowsAtCompileTime, M::ColsAtCompileTime>;
    const double n1 = A.cwiseAbs().rowwise().sum().maxCoeff();
    const double limit = o_.stability_bound * Tab::kStiffLimit;
    if (!(h * n1 > limit) || !std::isfinite(n1)) return h;
    Square P = A / n1;
    // lazyProduct: unrolled; the default product went through Eigen's GEMM with its
    // packing, 10^4 instructions per interval start
    for (int i = 0; i < 4; ++i) P = P.lazyProduct(P).eval();
    const double rho = n1 * std::pow(P.cwiseAbs().rowwise().sum().maxCoeff(), 1.0 / 16);
    return rho > 0 ? std::min(h, limit / rho) : h;
  }

  // err^kExponent; DOP853's 1/8 as three square roots (a tenth of pow's instructions)
  static double errPower(double err) {
    if constexpr (Tab::kExponent == 0.125) {
      return std::sqrt(std::sqrt(std::sqrt(err)));
    } else {
      return std::pow(err, Tab::kExponent);
    }
  }
  double hmax(double span) const { return o_.h_max > 0 ? std::min(o_.h_max, span) : span; }
  static double minStep(double t) {
    return 16 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(t));
  }

  [[noreturn]] void domainFail(double t) const {
    throw IntegrationDomainError(-10, "ERK_DOMAIN_FAIL", t, last_failure_);
  }
  [[noreturn]] void stepFail(double t, double h) const {
    throw SolverError(-3, "ERK_STEP_TOO_SMALL", t,
                      std::string(Tab::kName) + ": the step size fell to " + fmtNumber(h) +
                          " in the error test" + stiffHint());
  }
  [[noreturn]] void budgetFail(double t) const {
    throw SolverError(-1, "ERK_TOO_MUCH_WORK", t,
                      std::string(Tab::kName) + ": max_steps = " + std::to_string(o_.max_steps) +
                          " steps taken before the end of the horizon" + stiffHint());
  }
  std::string stiffHint() const {
    const long n = std::max(1L, stats.steps);
    if (stats.stiff_steps * 4 < n) return "";
    return "; the problem looks stiff (" + std::to_string(stats.stiff_steps) + " of " +
           std::to_string(stats.steps) +
           " steps were limited by the method's stability, not its accuracy): use "
           "method 'bdf'";
  }
  static std::string fmtNumber(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
  }

  const Model& model_;
  const SolverOptions& o_;
  const Cost* cost_;
  int n_;
  State atol_;
  Data d_;
  DomainStatus last_failure_;
  State K_[S + 1 + Tab::kDenseExtra];
  double G_[S + 1 + Tab::kDenseExtra] = {};
  State Y_[S + 1];
  State Ybar_[S];  // the adjoint's stage costates, Ybar_i
  StageValues values_[S + 1];
  bool keep_values_ = false;
  // stage workspaces: backwardStages fills data_[0..S) in place; the forward pass writes
  // stage i through fd_[i] (fd_[S]: F(x_new)), rotating fd_[0] and fd_[S] with the
  // first-same-as-last stage, so that after a step fd_[0..S) hold its stages for
  // tangentAccepted()
  Data data_[S + 1];
  Data* fd_[S + 1];
  State x_old_ = State::Zero();
  State r_[Tab::kDenseExtra == 0 ? 4 : 7];
  double dense_t_ = 0, dense_h_ = 0;
  bool dense_ready_ = false;
};

struct NoDense {
  template <class I>
  void operator()(double, double, I&) const {}
};

// The forward pass over the grid (the one interval loop of simulate, evaluateCost and
// costGradient). Fills x(t_k), optional dense output at t_eval, J if a cost is given,
// the interval starts (checkpoints) and, while it fits in tape_budget bytes, the tape.
// The stage values of its first steps take at most a quarter of the budget: they save the
// backward pass a third of its work, the tape is what it cannot do without.
template <class Tab, class Model>
struct Pass {
  CRANE3D_ERK_MODEL_TYPES(Model)
  using In = Integrator<Tab, Model>;
  In in;
  std::vector<Checkpoint> checkpoints;  // one per interval, if wanted
  std::vector<StepRecord> tape;
  std::vector<typename In::StageValues> stage_tape;  // S per step, for the first steps
  std::vector<long> steps_per_interval;
  bool tape_complete = true;

  Pass(const Model& model, const SolverOptions& o, const Cost* cost) : in(model, o, cost) {}

  double run(const Eigen::Ref<const Eigen::VectorXd>& t_grid,
             const Eigen::Ref<const ControlMatrixOf<Model>>& U, const SolverOptions& o,
             const State& x0, StateMatrixOf<Model>& x, const Eigen::VectorXd* t_eval,
             StateMatrixOf<Model>* x_eval, bool record, double tape_budget) {
    const int N = static_cast<int>(U.rows());
    in.step_budget = o.max_steps;
    x.resize(N + 1, NX);
    x.row(0) = x0.transpose();
    State xs = x0;
    double q = 0;
    Checkpoint cp;
    cp.h =
        o.h_init > 0 ? o.h_init : in.initialStep(t_grid[0], t_grid[1], x0, U.row(0).transpose(), 0);
    Eigen::Index e = 0;
    if (t_eval && x_eval)
      for (; e < t_eval->size() && (*t_eval)[e] <= t_grid[0]; ++e) x_eval->row(e) = x0.transpose();
    // in steps
    const double values_budget = In::kStageValues ? 0.25 * tape_budget : 0.0;
    const auto cap_values =
        In::kStageValues
            ? static_cast<std::size_t>(values_budget / (In::kRecordBytes - sizeof(StepRecord)))
            : std::size_t{0};
    const auto cap_tape =
        static_cast<std::size_t>((tape_budget - values_budget) / sizeof(StepRecord));
    bool values = In::kStageValues;
    if (record) {
      checkpoints.reserve(static_cast<std::size_t>(N));
      steps_per_interval.reserve(static_cast<std::size_t>(N));
      const auto guess = static_cast<std::size_t>(N) * 8;
      tape.reserve(std::min(cap_tape, guess));
      // At most 8 MB up front, growing from there: reserved like the tape (N = 10,000: 46
      // MB), the values came as fresh pages on every call (2,800 page faults a gradient)
      // where the allocator hands back no chunk that large.
      const std::size_t upfront = (8u << 20) / (In::kRecordBytes - sizeof(StepRecord) + 1);
      if (values) stage_tape.reserve(std::min({cap_values, guess, upfront}) * In::S);
    }
    for (int k = 0; k < N; ++k) {
      const Control u = U.row(k).transpose();
      if (record) {
        checkpoints.push_back(Checkpoint{xs, q, cp.h, cp.err_old});
        // the next interval's stage values might not fit: keep those so far
        if (values && tape.size() + 1000 > cap_values) values = false;
        if (tape_complete && tape.size() + 1000 > cap_tape) {
          // the rest would not fit: keep the interval starts only, rebuild later
          tape_complete = false;
          std::vector<StepRecord>().swap(tape);
          std::vector<typename In::StageValues>().swap(stage_tape);
        }
      }
      const long before = in.stats.steps;
      auto dense = [&](double t_old, double t_new, Integrator<Tab, Model>& I) {
        if (!(t_eval && x_eval)) return;
        for (; e < t_eval->size() && (*t_eval)[e] <= t_new; ++e) {
          const double theta = ((*t_eval)[e] - t_old) / (t_new - t_old);
          x_eval->row(e) = I.interpolate(std::min(1.0, std::max(0.0, theta)), u, k).transpose();
        }
      };
      const bool keep = record && tape_complete;
      in.interval(k, t_grid[k], t_grid[k + 1], u, xs, q, cp, keep ? &tape : nullptr, dense, true,
                  keep && values ? &stage_tape : nullptr);
      if (record) steps_per_interval.push_back(in.stats.steps - before);
      x.row(k + 1) = xs.transpose();
    }
    if (t_eval && x_eval)
      for (; e < t_eval->size(); ++e) x_eval->row(e) = x.row(N);
    in.stats.restarts = N;
    return q;
  }
};

// J and the tape-based gradient.
template <class Tab, class Model>
CostGradientOf<Model> costGradient(const Model& model, const StateOf<Model>& x0,
                                   const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                   const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                   const CostOf<Model>& cost, const SolverOptions& o) {
  using State = StateOf<Model>;
  using Control = ControlOf<Model>;
  using Record = BasicStepRecord<Model::nx>;
  using Start = BasicCheckpoint<Model::nx>;
  const int N = static_cast<int>(U.rows());
  const double fixed_bytes = detail::baseGradientBytes(N, Model::nx, Model::nu) +
                             static_cast<double>(N) * (sizeof(Start) + sizeof(long));
  detail::checkMemory(fixed_bytes, o, "the gradient's interval starts and outputs");
  Pass<Tab, Model> pass(model, o, &cost);
  CostGradientOf<Model> out;
  const double q =
      pass.run(t_grid, U, o, x0, out.x, nullptr, nullptr, true, o.memory_limit - fixed_bytes);
  out.forward = pass.in.stats;
  State lam;
  out.J = q + cost.terminal(out.x.row(N).transpose(), &lam);
  out.dJ_dU.setZero(N, Model::nu);

  using In = Integrator<Tab, Model>;
  using Values = std::vector<typename In::StageValues>;
  In back(model, o, &cost);
  auto sweep = [&](const std::vector<Record>& tape, const Values& values, int k_begin, int k_end) {
    // intervals k_end-1 .. k_begin, whose steps are all of tape, in order
    std::size_t end = tape.size();
    const std::size_t have = In::kStageValues ? values.size() / In::S : 0;  // the first steps
    for (int k = k_end - 1; k >= k_begin; --k) {
      const Control u = U.row(k).transpose();
      Control dU = Control::Zero();
      const auto n = static_cast<std::size_t>(pass.steps_per_interval[static_cast<std::size_t>(k)]);
      for (std::size_t s = end; s-- > end - n;)
        back.adjointStep(tape[s], k, u, lam, dU, out.dJ_dp, o.param_gradient,
                         s < have ? &values[s * In::S] : nullptr);
      end -= n;
      out.dJ_dU.row(k) = dU.transpose();
    }
  };
  if (pass.tape_complete) {
    sweep(pass.tape, pass.stage_tape, 0, N);
  } else {
    // blocks of intervals whose tapes fit the budget, from the last one back
    // blocks with their stage values: a block's tape is all the rebuild keeps
    const auto cap = static_cast<long>((o.memory_limit - fixed_bytes) / In::kRecordBytes);
    std::vector<Record> tape;
    Values values;
    int k_end = N;
    while (k_end > 0) {
      int k_begin = k_end;
      long steps = 0;
      while (k_begin > 0 &&
             (k_begin == k_end ||
              steps + pass.steps_per_interval[static_cast<std::size_t>(k_begin - 1)] <= cap)) {
        steps += pass.steps_per_interval[static_cast<std::size_t>(--k_begin)];
      }
      tape.clear();
      tape.reserve(static_cast<std::size_t>(steps));
      values.clear();
      if (In::kStageValues) values.reserve(static_cast<std::size_t>(steps) * In::S);
      Integrator<Tab, Model> re(model, o, &cost);
      Start cp = pass.checkpoints[static_cast<std::size_t>(k_begin)];
      State xs = cp.x;
      double qs = cp.q;
      for (int k = k_begin; k < k_end; ++k)
        re.interval(k, t_grid[k], t_grid[k + 1], U.row(k).transpose(), xs, qs, cp, &tape, NoDense{},
                    true, &values);
      out.forward.recomputed_steps += re.stats.steps;
      sweep(tape, values, k_begin, k_end);
      k_end = k_begin;
    }
  }
  out.backward = back.stats;
  out.backward.restarts = N;
  out.dJ_dx0 = lam;
  return out;
}

template <class Tab, class Model>
TrajectoryOf<Model> simulate(const Model& model, const StateOf<Model>& x0,
                             const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                             const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                             const SolverOptions& o, const Eigen::VectorXd& t_eval) {
  TrajectoryOf<Model> out;
  out.t = t_grid;
  out.t_eval = t_eval;
  out.x_eval.resize(t_eval.size(), Model::nx);
  Pass<Tab, Model> pass(model, o, nullptr);
  pass.run(t_grid, U, o, x0, out.x, &t_eval, &out.x_eval, false, 0.0);
  out.stats = pass.in.stats;
  return out;
}

template <class Tab, class Model>
CostResultOf<Model> evaluateCost(const Model& model, const StateOf<Model>& x0,
                                 const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                 const Eigen::Ref<const ControlMatrixOf<Model>>& U,
                                 const CostOf<Model>& cost, const SolverOptions& o) {
  CostResultOf<Model> r;
  Pass<Tab, Model> pass(model, o, &cost);
  const double q = pass.run(t_grid, U, o, x0, r.x, nullptr, nullptr, false, 0.0);
  r.J = q + cost.terminal(r.x.row(U.rows()).transpose(), nullptr);
  r.stats = pass.in.stats;
  return r;
}

// step() with its integrator kept between calls: the integrator's stage workspaces are
// 30 KB, and building them for every 20 ms step cost 7% of it (measured). The model and
// options must outlive it; one call at a time (it is the calls' workspace).
template <class Tab, class Model = CraneModel>
class StepWorkspace {
 public:
  CRANE3D_ERK_MODEL_TYPES(Model)
  using StepResult = StepResultOf<Model>;
  StepWorkspace(const Model& model, const SolverOptions& o) : in_(model, o, nullptr), o_(o) {}
  StepWorkspace(const StepWorkspace&) = delete;  // the integrator points into itself
  StepWorkspace& operator=(const StepWorkspace&) = delete;

  StepResult operator()(const State& x0, const Control& u, double dt, StepSensitivity which) {
    Integrator<Tab, Model>& in = in_;
    in.stats = SolverStats{};
    in.step_budget = o_.max_steps;
    Checkpoint cp;
    cp.h = o_.h_init > 0 ? o_.h_init : in.initialStep(0.0, dt, x0, u, 0);
    StepResult out;
    out.x = x0;
    double q = 0;
    if (which == StepSensitivity::none) {
      in.interval(0, 0.0, dt, u, out.x, q, cp, nullptr, NoDense{});
    } else {
      // The tangent of each accepted step from the stages the forward pass just computed.
      // F does not depend on the rail positions: their columns of dx+/dx stay unit vectors
      // (exactly, in any Runge-Kutta scheme), so only the others are propagated.
      constexpr int P = ModelTraits<Model>::translation_states, X = NX - P;
      auto run = [&](auto& Sx) {
        constexpr int C = std::decay_t<decltype(Sx)>::ColsAtCompileTime;
        Sx.setZero();
        Sx.template topLeftCorner<NX, X>().template bottomRows<X>().setIdentity();
        auto tangent = [&](double, double, Integrator<Tab, Model>& I) {
          I.template tangentAccepted<C, X>(u, Sx);
        };
        in.interval(0, 0.0, dt, u, out.x, q, cp, nullptr, tangent);
        if constexpr (P > 0) out.dx_dx.template leftCols<P>().setIdentity();
        out.dx_dx.template rightCols<X>() = Sx.template leftCols<X>();
        out.dx_du = Sx.template middleCols<NU>(X);
      };
      if (which == StepSensitivity::all) {
        Eigen::Matrix<double, NX, X + NU + NP> Sx;
        run(Sx);
        out.dx_dp = Sx.template rightCols<NP>();
      } else {
        Eigen::Matrix<double, NX, X + NU> Sx;
        run(Sx);
      }
    }
    out.stats = in.stats;
    out.stats.restarts = 1;
    return out;
  }

 private:
  Integrator<Tab, Model> in_;
  const SolverOptions& o_;
};

template <class Tab, class Model>
StepResultOf<Model> step(const Model& model, const StateOf<Model>& x0, const ControlOf<Model>& u,
                         double dt, const SolverOptions& o, StepSensitivity which) {
  StepWorkspace<Tab, Model> ws(model, o);
  return ws(x0, u, dt, which);
}

#undef CRANE3D_ERK_MODEL_TYPES

}  // namespace erk
}  // namespace crane3d
