// A second model for the tests: the damped linear oscillator
//   m qddot + c qdot + k q = u,   x = (q, qdot), u = (force), p = (m, c, k),
// F(x, u) = (qdot, (u - c qdot - k q) / m), sensor y = q. Small enough that every
// algorithm's result has a closed form (tests/models/closed_form.hpp: the matrix
// exponential, Van Loan's integral for a quadratic cost), and different enough from the
// crane (nx = 2, nu = 1, ny = 1, no translation-invariant state, no stage values to keep,
// no solver-side margin) that an algorithm with a crane size or structure left in it fails
// to compile or fails its test. It is what docs/models.md counts as "one header".
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <string>

#include "crane3d/model/concept.hpp"
#include "crane3d/model/errors.hpp"
#include "crane3d/model/params.hpp"

namespace crane3d {
namespace test {

template <typename Scalar>
struct OscillatorParamsTpl {
  Scalar m = Scalar(2.0);  // mass [kg]
  Scalar c = Scalar(0.6);  // viscous damping [N s/m]
  Scalar k = Scalar(8.0);  // stiffness [N/m]
};

template <typename Scalar>
struct OscillatorDataTpl {
  Eigen::Matrix<Scalar, 2, 1> f = Eigen::Matrix<Scalar, 2, 1>::Zero();
  Eigen::Matrix<Scalar, 2, 2> df_dx = Eigen::Matrix<Scalar, 2, 2>::Zero();
  Eigen::Matrix<Scalar, 2, 1> df_du = Eigen::Matrix<Scalar, 2, 1>::Zero();
  Eigen::Matrix<Scalar, 2, 3> df_dp = Eigen::Matrix<Scalar, 2, 3>::Zero();
  Scalar acc = Scalar(0);  // qddot
};

template <typename Scalar>
class OscillatorModelTpl {
 public:
  static constexpr int nx = 2, nu = 1, np = 3, ny = 1;
  static constexpr int kKinematicRows = 1;
  static constexpr const char* kName = "oscillator";
  using Params = OscillatorParamsTpl<Scalar>;
  using Data = OscillatorDataTpl<Scalar>;

  explicit OscillatorModelTpl(const Params& p = Params()) { setParams(p); }
  const Params& params() const noexcept { return p_; }
  void setParams(const Params& p) {
    const double m = valueOf(p.m), c = valueOf(p.c), k = valueOf(p.k);
    if (!(std::isfinite(m) && m > 0)) throw ParameterError("m", m, "must be finite and > 0");
    if (!(std::isfinite(c) && c >= 0)) throw ParameterError("c", c, "must be finite and >= 0");
    if (!(std::isfinite(k) && k >= 0)) throw ParameterError("k", k, "must be finite and >= 0");
    p_ = p;
  }
  Eigen::Matrix<Scalar, np, 1> paramVector() const { return {p_.m, p_.c, p_.k}; }
  static constexpr std::array<const char*, nx> stateNames() { return {"q", "qdot"}; }
  static constexpr std::array<const char*, nu> inputNames() { return {"u"}; }
  static constexpr std::array<const char*, ny> sensorNames() { return {"q"}; }
  static constexpr std::array<const char*, np> paramNames() { return {"m", "c", "k"}; }

  template <class DX, class DU>
  void calc(Data& d, const Eigen::MatrixBase<DX>& x, const Eigen::MatrixBase<DU>& u) const {
    d.acc = (Scalar(u[0]) - p_.c * x[1] - p_.k * x[0]) / p_.m;
    d.f[0] = x[1];
    d.f[1] = d.acc;
  }
  template <class DX, class DU>
  void calcDiff(Data& d, const Eigen::MatrixBase<DX>&, const Eigen::MatrixBase<DU>&) const {
    d.df_dx << Scalar(0), Scalar(1), -p_.k / p_.m, -p_.c / p_.m;
    d.df_du << Scalar(0), Scalar(1) / p_.m;
  }
  template <class DX, class DU>
  void calcDiffParams(Data& d, const Eigen::MatrixBase<DX>& x, const Eigen::MatrixBase<DU>&) const {
    d.df_dp.row(0).setZero();
    d.df_dp(1, 0) = -d.acc / p_.m;
    d.df_dp(1, 1) = -x[1] / p_.m;
    d.df_dp(1, 2) = -x[0] / p_.m;
  }
  // w^T F_x, w^T F_u, w^T F_p after calc at (x, u)
  template <class DX, class DU, class DW>
  void vectorJacobianProduct(const Data& d, const Eigen::MatrixBase<DX>& x,
                             const Eigen::MatrixBase<DU>&, const Eigen::MatrixBase<DW>& w,
                             Eigen::Matrix<Scalar, nx, 1>& w_x, Eigen::Matrix<Scalar, nu, 1>& w_u,
                             Eigen::Matrix<Scalar, np, 1>* w_p) const {
    const Scalar a = w[1] / p_.m;
    w_x[0] = -p_.k * a;
    w_x[1] = w[0] - p_.c * a;
    w_u[0] = a;
    if (w_p) *w_p << -d.acc * a, -x[1] * a, -x[0] * a;
  }

  template <class DX, class DU>
  DomainStatus tryCalc(Data& d, const Eigen::MatrixBase<DX>& x,
                       const Eigen::MatrixBase<DU>& u) const noexcept {
    for (int i = 0; i < nx; ++i)
      if (!std::isfinite(valueOf(x[i]))) return fail(DomainCondition::non_finite_state, i, x[i]);
    if (!std::isfinite(valueOf(u[0]))) return fail(DomainCondition::non_finite_control, 0, u[0]);
    calc(d, x, u);
    for (int i = 0; i < nx; ++i)
      if (!std::isfinite(valueOf(d.f[i]))) return fail(DomainCondition::non_finite_result, i, 0.0);
    return DomainStatus{};
  }
  template <class DX, class DU>
  DomainStatus tryCalcDiff(Data& d, const Eigen::MatrixBase<DX>& x,
                           const Eigen::MatrixBase<DU>& u) const noexcept {
    DomainStatus st = tryCalc(d, x, u);
    if (st) calcDiff(d, x, u);
    return st;
  }
  template <class DX, class DU>
  DomainStatus tryCalcDiffParams(Data& d, const Eigen::MatrixBase<DX>& x,
                                 const Eigen::MatrixBase<DU>& u) const noexcept {
    DomainStatus st = tryCalc(d, x, u);
    if (st) calcDiffParams(d, x, u);
    return st;
  }

  // the EKF's first estimate from a measurement: the position, at rest
  static Eigen::Matrix<double, nx, 1> initialStateFromSensor(
      const Eigen::Matrix<double, ny, 1>& y) {
    return Eigen::Matrix<double, nx, 1>(y[0], 0.0);
  }
  Eigen::Matrix<double, ny, 1> sensor(const Eigen::Matrix<double, nx, 1>& x,
                                      Eigen::Matrix<double, ny, nx>* H = nullptr) const {
    if (H) *H << 1.0, 0.0;
    return Eigen::Matrix<double, ny, 1>(x[0]);
  }

 private:
  template <class V>
  static DomainStatus fail(DomainCondition c, double a, const V& b) noexcept {
    DomainStatus st;
    st.condition = c;
    st.values = {{a, valueOf(b)}};
    return st;
  }
  Params p_;
};

using OscillatorModel = OscillatorModelTpl<double>;
using OscillatorParams = OscillatorParamsTpl<double>;
static_assert(requireModel<OscillatorModel>());

// The closed-form references' generator: z' = [[A, B], [0, 0]] z for z = (q, qdot, u) with
// u held, written from the equation of motion m q'' + c q' + k q = u (not from calc), so
// that the tests' exponentials and stability functions are an independent route.
inline Eigen::Matrix3d augmentedDynamics(const OscillatorModel& model) {
  const auto& p = model.params();
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  M(0, 1) = 1.0;
  M(1, 0) = -p.k / p.m;
  M(1, 1) = -p.c / p.m;
  M(1, 2) = 1.0 / p.m;
  return M;
}

}  // namespace test
}  // namespace crane3d
