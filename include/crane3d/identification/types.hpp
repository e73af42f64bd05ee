// crane3d: sampled measurements for identification, the part every back end shares: the
// outputs a crane's encoders measure, the log (Measurements), the residuals' result type,
// and the integration grid merged with the measurement times.
//
// A log holds controls U on a grid t_grid (held between its points, as a zero-order-hold
// drive does) and outputs y_k at times t_k anywhere in [t_0, t_N]. The residuals
//     r_kj = w_j (h_j(x(t_k)) - y_kj)
// are taken at the measurement times themselves: a running cost with a reference held
// piecewise constant between samples biases a fit even on noise-free data. The outputs h
// are the cart positions x_M, y_M, their velocities, and the encoder angles b_x, b_y of
// eq. (4) (not the state's rope angles a_x, a_y). A measurement time closer to a grid point
// than 1e-9 of that interval is taken at the grid point (the state moves by ~1e-10 of its
// scale there, far below any sensor's noise).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "crane3d/model/concept.hpp"
#include "crane3d/model/sensors.hpp"
#include "crane3d/sim/types.hpp"

namespace crane3d {

// What can be measured. Names as in the measurement CSV header.
enum class Output : int { x_M = 0, y_M, xdot_M, ydot_M, beta_x, beta_y };
constexpr int kNumOutputs = 6;

inline const char* outputName(Output o) noexcept {
  static constexpr const char* names[kNumOutputs] = {"x_M",    "y_M",    "xdot_M",
                                                     "ydot_M", "beta_x", "beta_y"};
  const int i = static_cast<int>(o);
  return i >= 0 && i < kNumOutputs ? names[i] : "?";
}

inline Output outputFromName(const std::string& name) {
  for (int i = 0; i < kNumOutputs; ++i)
    if (name == outputName(static_cast<Output>(i))) return static_cast<Output>(i);
  std::string known;
  for (int i = 0; i < kNumOutputs; ++i)
    known += std::string(i ? ", " : "") + outputName(static_cast<Output>(i));
  throw std::invalid_argument("unknown output '" + name + "'; known outputs: " + known);
}

using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// h(x) for the outputs listed, and dh/dx (m x 8) if H is given. x must lie in the domain
// (sensorFromState throws DomainError otherwise).
inline void measurementOutputs(const std::vector<Output>& which, const State& x,
                               Eigen::Ref<Eigen::VectorXd> y, RowMatrixXd* H = nullptr) {
  Eigen::Matrix2d J_beta;
  const Eigen::Vector2d beta = sensorFromState(x[2], x[3], H ? &J_beta : nullptr);
  if (H) H->setZero(static_cast<Eigen::Index>(which.size()), kNx);
  for (std::size_t j = 0; j < which.size(); ++j) {
    const auto r = static_cast<Eigen::Index>(j);
    switch (which[j]) {
      case Output::x_M:
      case Output::y_M:
      case Output::xdot_M:
      case Output::ydot_M: {
        static constexpr int state_index[4] = {0, 1, 4, 5};
        const int s = state_index[static_cast<int>(which[j])];
        y[r] = x[s];
        if (H) (*H)(r, s) = 1.0;
        break;
      }
      case Output::beta_x:
      case Output::beta_y: {
        const int b = which[j] == Output::beta_x ? 0 : 1;
        y[r] = beta[b];
        if (H) H->row(r).segment<2>(2) = J_beta.row(b);
        break;
      }
    }
  }
}

// What a log of model M can hold: its measurable outputs, their names and h(x) with
// dh/dx. By default a model's sensor vector (sensor(x, H) of model/concept.hpp), an output
// being a row index into it; the crane's log holds the outputs of the Output enum above,
// its velocities among them, which its encoders' sensor vector does not.
template <class M>
struct MeasuredOutputs {
  using Output = int;
  static constexpr int count = M::ny;
  static const char* name(Output o) noexcept {
    return o >= 0 && o < count ? M::sensorNames()[static_cast<std::size_t>(o)] : "?";
  }
  static bool valid(Output o) noexcept { return o >= 0 && o < count; }
  static void evaluate(const M& model, const std::vector<Output>& which, const StateOf<M>& x,
                       Eigen::Ref<Eigen::VectorXd> y, RowMatrixXd* H) {
    Eigen::Matrix<double, M::ny, M::nx> Hs;
    const SensorOf<M> all = model.sensor(x, H ? &Hs : nullptr);
    if (H) H->resize(static_cast<Eigen::Index>(which.size()), M::nx);
    for (std::size_t j = 0; j < which.size(); ++j) {
      const auto r = static_cast<Eigen::Index>(j);
      y[r] = all[which[j]];
      if (H) H->row(r) = Hs.row(which[j]);
    }
  }
};
template <>
struct MeasuredOutputs<CraneModel> {
  using Output = crane3d::Output;
  static constexpr int count = kNumOutputs;
  static const char* name(Output o) noexcept { return outputName(o); }
  static bool valid(Output o) noexcept {
    return static_cast<int>(o) >= 0 && static_cast<int>(o) < count;
  }
  static void evaluate(const CraneModel&, const std::vector<Output>& which, const State& x,
                       Eigen::Ref<Eigen::VectorXd> y, RowMatrixXd* H) {
    measurementOutputs(which, x, y, H);
  }
};

// The measured outputs y (K x m) at times t (K, strictly increasing), for the outputs
// named, with one weight per output (typically 1 / its noise standard deviation), of a run
// of model M; Measurements is the crane's.
template <class M>
class MeasurementsOf {
 public:
  using Outputs = MeasuredOutputs<M>;
  using Output = typename Outputs::Output;

  MeasurementsOf(Eigen::VectorXd t, RowMatrixXd y, std::vector<Output> outputs,
                 Eigen::VectorXd weights = Eigen::VectorXd())
      : t_(std::move(t)), y_(std::move(y)), outputs_(std::move(outputs)), w_(std::move(weights)) {
    const Eigen::Index K = t_.size();
    const auto m = static_cast<Eigen::Index>(outputs_.size());
    if (K < 1) throw std::invalid_argument("Measurements: t has no samples");
    if (m < 1) throw std::invalid_argument("Measurements: no outputs given");
    for (Eigen::Index i = 0; i < m; ++i)
      if (!Outputs::valid(outputs_[static_cast<std::size_t>(i)]))
        throw std::invalid_argument(
            "Measurements: output " + std::to_string(i) + " (" +
            std::to_string(static_cast<int>(outputs_[static_cast<std::size_t>(i)])) +
            ") is not one of the " + std::to_string(Outputs::count) + " outputs of the model '" +
            M::kName + "'");
    for (Eigen::Index i = 0; i < m; ++i)
      for (Eigen::Index j = 0; j < i; ++j)
        if (outputs_[static_cast<std::size_t>(i)] == outputs_[static_cast<std::size_t>(j)])
          throw std::invalid_argument(std::string("Measurements: output ") +
                                      Outputs::name(outputs_[static_cast<std::size_t>(i)]) +
                                      " is listed twice");
    if (y_.rows() != K || y_.cols() != m)
      throw std::invalid_argument("Measurements: y has shape (" + std::to_string(y_.rows()) + ", " +
                                  std::to_string(y_.cols()) + "); expected (" + std::to_string(K) +
                                  ", " + std::to_string(m) + ")");
    for (Eigen::Index k = 0; k < K; ++k) {
      if (!std::isfinite(t_[k]))
        throw std::invalid_argument("Measurements: t[" + std::to_string(k) + "] is not finite");
      if (k > 0 && !(t_[k] > t_[k - 1]))
        throw std::invalid_argument("Measurements: t must be strictly increasing: t[" +
                                    std::to_string(k) + "] = " + num(t_[k]) + " <= t[" +
                                    std::to_string(k - 1) + "] = " + num(t_[k - 1]));
      for (Eigen::Index j = 0; j < m; ++j)
        if (!std::isfinite(y_(k, j)))
          throw std::invalid_argument(
              "Measurements: y[" + std::to_string(k) + ", " + std::to_string(j) + "] (" +
              Outputs::name(outputs_[static_cast<std::size_t>(j)]) + ") is not finite");
    }
    if (w_.size() == 0) w_.setOnes(m);
    if (w_.size() != m)
      throw std::invalid_argument("Measurements: weights has " + std::to_string(w_.size()) +
                                  " entries; expected one per output (" + std::to_string(m) + ")");
    for (Eigen::Index j = 0; j < m; ++j)
      if (!(std::isfinite(w_[j]) && w_[j] > 0))
        throw std::invalid_argument("Measurements: weights[" + std::to_string(j) +
                                    "] must be finite and > 0, got " + num(w_[j]));
  }

  const Eigen::VectorXd& t() const { return t_; }
  const RowMatrixXd& y() const { return y_; }
  const std::vector<Output>& outputs() const { return outputs_; }
  const Eigen::VectorXd& weights() const { return w_; }
  Eigen::Index samples() const { return t_.size(); }
  Eigen::Index width() const { return static_cast<Eigen::Index>(outputs_.size()); }

  // The times must lie in the horizon of the controls.
  void validate(const Eigen::Ref<const Eigen::VectorXd>& t_grid) const {
    const double t0 = t_grid[0], tN = t_grid[t_grid.size() - 1];
    if (!(t_[0] >= t0) || !(t_[samples() - 1] <= tN))
      throw std::invalid_argument("Measurements: times span [" + num(t_[0]) + ", " +
                                  num(t_[samples() - 1]) + "], outside the controls' grid [" +
                                  num(t0) + ", " + num(tN) + "]");
  }

 private:
  static std::string num(double v) { return detail::exactNumber(v); }
  Eigen::VectorXd t_;
  RowMatrixXd y_;
  std::vector<Output> outputs_;
  Eigen::VectorXd w_;
};
using Measurements = MeasurementsOf<CraneModel>;

// Which columns of the residual Jacobian to compute: dr/dx0 or not, and dr/dp for the
// parameters listed (indices into the model's parameter vector, ParamIndex values for the
// crane; empty: all np, in paramNames() order).
struct JacobianColumns {
  bool x0 = true;
  std::vector<int> params;
};

// Residuals r (K x m, row k at t_k), the states x(t_k) (K x nx), J = 1/2 |r|^2, and with
// jacobian = true dr/dx0 ((K m) x nx, empty if not asked for) and dr/dp ((K m) x the
// parameters asked for), the row k m + j for r_kj.
template <int NX>
struct BasicResidualResult {
  RowMatrixXd r;
  RowsOf<NX> x;
  double J = 0.0;
  RowMatrixXd dr_dx0;
  RowMatrixXd dr_dp;
  SolverStats stats;
};
using ResidualResult = BasicResidualResult<kNx>;
template <class M>
using ResidualResultOf = BasicResidualResult<M::nx>;

namespace detail {

// Sensitivities of the state, columns [dx/dx0 | dx/du | dx/dp (some)]: fixed maximum size,
// so no heap in the integrators' loops.
template <class M>
using SensitivityMatrixOf =
    Eigen::Matrix<double, M::nx, Eigen::Dynamic, 0, M::nx, M::nx + M::nu + M::np>;
using SensitivityMatrix = SensitivityMatrixOf<CraneModel>;

// One piece of the merged grid: [t0, t1] inside control interval k; the samples
// [first, last) are taken at t1.
struct Segment {
  double t0, t1;
  int k;
  Eigen::Index first, last;
  bool control_jump_after;  // t1 is a grid point (the next piece may have another control)
};

// t_grid merged with the measurement times; samples[0, *at_start) are taken at t_0.
inline std::vector<Segment> mergedGrid(const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                       const Eigen::VectorXd& tm, Eigen::Index* at_start) {
  const auto N = static_cast<int>(t_grid.size() - 1);
  const Eigen::Index K = tm.size();
  std::vector<Segment> segs;
  segs.reserve(static_cast<std::size_t>(N + K));
  Eigen::Index s = 0;
  const double tol0 = 1e-9 * (t_grid[1] - t_grid[0]);
  while (s < K && tm[s] <= t_grid[0] + tol0) ++s;
  *at_start = s;
  for (int k = 0; k < N; ++k) {
    const double tol = 1e-9 * (t_grid[k + 1] - t_grid[k]);
    double ta = t_grid[k];
    while (true) {
      // samples strictly inside (ta, t_{k+1} - tol) end a piece of their own
      if (s < K && tm[s] < t_grid[k + 1] - tol) {
        const double tb = tm[s];
        const Eigen::Index first = s;
        while (s < K && tm[s] <= tb + tol) ++s;
        segs.push_back(Segment{ta, tb, k, first, s, false});
        ta = tb;
        continue;
      }
      const Eigen::Index first = s;
      while (s < K && tm[s] <= t_grid[k + 1] + tol) ++s;
      segs.push_back(Segment{ta, t_grid[k + 1], k, first, s, true});
      break;
    }
  }
  return segs;
}

template <class M>
void validateMeasurementProblem(const M& model, const StateOf<M>& x0,
                                const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                                const Eigen::Ref<const ControlMatrixOf<M>>& U,
                                const MeasurementsOf<M>& meas, const SolverOptions& o) {
  validateProblem(model, x0, t_grid, U, o);
  meas.validate(t_grid);
}

// The residuals of the samples [seg_first, seg_last) at state x into out.r (and dr/dx0,
// dr/dp from the sensitivity S = [dx/dx0 (x0c columns) | dx/dp (the rest)] when given).
template <class M, class Sens>
void sampleResiduals(const M& model, const MeasurementsOf<M>& meas, Eigen::Index first,
                     Eigen::Index last, const StateOf<M>& x, ResidualResultOf<M>& out,
                     const Sens* S, RowMatrixXd& H, Eigen::VectorXd& h, Eigen::Index x0c = 0) {
  const Eigen::Index m = meas.width();
  if (first == last) return;
  MeasuredOutputs<M>::evaluate(model, meas.outputs(), x, h, S ? &H : nullptr);
  const Eigen::VectorXd& w = meas.weights();
  for (Eigen::Index i = first; i < last; ++i) {
    out.x.row(i) = x.transpose();
    out.r.row(i) = (w.array() * (h - meas.y().row(i).transpose()).array()).transpose();
    if (S) {
      const RowMatrixXd WH = w.asDiagonal() * H;
      if (x0c > 0) out.dr_dx0.middleRows(i * m, m) = WH * S->leftCols(x0c);
      out.dr_dp.middleRows(i * m, m) = WH * S->rightCols(S->cols() - x0c);
    }
  }
}

// What every back end's residual pass starts with: the Jacobian's columns, the memory
// check, the merged grid, the outputs sized, the sensitivity at t_0 (identity on the x0
// columns) and the residuals of the samples taken at t_0.
template <class M>
struct ResidualPassOf {
  static constexpr int nx = M::nx;
  std::vector<int> params;  // the dr/dp columns, indices into the parameter vector
  Eigen::Index x0c = 0;     // dr/dx0 columns: 0 or nx
  Eigen::Index at_start = 0;
  std::vector<Segment> segs;
  ResidualResultOf<M> out;
  SensitivityMatrixOf<M> S;
  RowMatrixXd H;  // dh/dx, reused
  Eigen::VectorXd h;
  const M& model;
  const MeasurementsOf<M>& meas;
  bool jacobian;

  ResidualPassOf(const M& mod, const MeasurementsOf<M>& m,
                 const Eigen::Ref<const Eigen::VectorXd>& t_grid, const StateOf<M>& x0,
                 const SolverOptions& o, bool jac, const JacobianColumns& columns)
      : params(columns.params), x0c(columns.x0 ? nx : 0), model(mod), meas(m), jacobian(jac) {
    if (params.empty())
      for (int i = 0; i < M::np; ++i) params.push_back(i);
    const Eigen::Index K = m.samples(), w = m.width();
    const auto np = static_cast<Eigen::Index>(params.size());
    checkMemory(static_cast<double>(K) * static_cast<double>(w + nx + (jac ? w * (x0c + np) : 0)) *
                    sizeof(double),
                o, "the residuals and their Jacobians");
    segs = mergedGrid(t_grid, m.t(), &at_start);
    out.r.resize(K, w);
    out.x.resize(K, nx);
    if (jac) {
      out.dr_dx0.resize(K * w, x0c);
      out.dr_dp.resize(K * w, np);
    }
    S = SensitivityMatrixOf<M>::Zero(nx, x0c + np);
    S.leftCols(x0c).setIdentity();
    h.resize(w);
    node(0, at_start, x0, S);
  }
  // The samples [first, last) taken at state x with sensitivity Sx.
  void node(Eigen::Index first, Eigen::Index last, const StateOf<M>& x,
            const SensitivityMatrixOf<M>& Sx) {
    sampleResiduals(model, meas, first, last, x, out, jacobian ? &Sx : nullptr, H, h, x0c);
  }
  int np() const { return static_cast<int>(params.size()); }
};

}  // namespace detail

}  // namespace crane3d
