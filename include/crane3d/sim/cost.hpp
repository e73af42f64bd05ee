// crane3d: Bolza costs J = phi(x(T)) + sum_k int_{t_k}^{t_{k+1}} g(x, U_k, t) dt for the
// integrators (sim/integrate.hpp), on any model's sizes.
#pragma once

#include <Eigen/Core>
#include <stdexcept>
#include <string>

#include "crane3d/model/concept.hpp"
#include "crane3d/model/crane.hpp"

namespace crane3d {

// A cost the integrators can differentiate, for a model with NX states and NU inputs
// (CostOf<M>; Cost is the crane's). Implement it for your own g and phi; the gradients are
// needed only when the pointers are non-null. Called from inside the solver: must not
// throw for states in the model's domain. Templated on the sizes, not the model: models
// of the same sizes (the seed's crane and the exact one) share their costs.
template <int NX, int NU>
class BasicCost {
 public:
  using State = Eigen::Matrix<double, NX, 1>;
  using Control = Eigen::Matrix<double, NU, 1>;
  virtual ~BasicCost() = default;
  // Running cost on control interval k (0-based) at time t.
  virtual double running(double t, int k, const State& x, const Control& u, State* g_x,
                         Control* g_u) const = 0;
  // Terminal cost phi(x(T)).
  virtual double terminal(const State& x, State* phi_x) const = 0;
  // Called once before integrating over N intervals; throw std::invalid_argument if the
  // cost cannot be used with that many.
  virtual void validate(int /*N*/) const {}
};

// g = (x - r_k)^T Q (x - r_k) + u^T R u,  phi = (x - r_f)^T Qf (x - r_f).
// The reference is one state (1 row), one per interval (N rows; r_f = r_{N-1}), or one
// per interval plus the terminal one (N + 1 rows). Q, R, Qf are symmetrised, which leaves
// the cost unchanged.
template <int NX, int NU>
class BasicQuadraticCost : public BasicCost<NX, NU> {
 public:
  using State = Eigen::Matrix<double, NX, 1>;
  using Control = Eigen::Matrix<double, NU, 1>;
  using Matrix8 = Eigen::Matrix<double, NX, NX>;  // Q, Qf (8 x 8 for the crane)
  using Matrix2 = Eigen::Matrix<double, NU, NU>;  // R
  using RowMatrixX8 = RowsOf<NX>;

  BasicQuadraticCost(const Matrix8& Q, const Matrix2& R, const Matrix8& Qf,
                     const RowMatrixX8& x_ref)
      : Q_(0.5 * (Q + Q.transpose())),
        R_(0.5 * (R + R.transpose())),
        Qf_(0.5 * (Qf + Qf.transpose())),
        ref_(x_ref) {
    if (!Q_.allFinite() || !R_.allFinite() || !Qf_.allFinite())
      throw std::invalid_argument("QuadraticCost: Q, R and Qf must be finite");
    if (ref_.rows() < 1 || !ref_.allFinite())
      throw std::invalid_argument("QuadraticCost: x_ref must have at least one finite row");
    const Matrix8 off = Q_ - Matrix8(Q_.diagonal().asDiagonal());
    const Matrix2 off_r = R_ - Matrix2(R_.diagonal().asDiagonal());
    diagonal_ = off.isZero(0.0) && off_r.isZero(0.0);
  }
  BasicQuadraticCost(const Matrix8& Q, const Matrix2& R, const Matrix8& Qf, const State& x_ref)
      : BasicQuadraticCost(Q, R, Qf, RowMatrixX8(x_ref.transpose())) {}

  const Matrix8& Q() const { return Q_; }
  const Matrix2& R() const { return R_; }
  const Matrix8& Qf() const { return Qf_; }
  const RowMatrixX8& xRef() const { return ref_; }

  void validate(int N) const override {
    const Eigen::Index n = ref_.rows();
    if (n != 1 && n != N && n != N + 1)
      throw std::invalid_argument("QuadraticCost: x_ref has " + std::to_string(n) +
                                  " rows; expected 1, N = " + std::to_string(N) +
                                  " or N + 1 = " + std::to_string(N + 1));
  }

  double running(double, int k, const State& x, const Control& u, State* g_x,
                 Control* g_u) const override {
    const State e = x - ref_.row(ref_.rows() == 1 ? 0 : k).transpose();
    // The integrators call this at every stage. Diagonal weights (the usual case) need
    // 8 products instead of 64: the full product was a tenth of an explicit method's work
    // per F evaluation (callgrind). Same values, since the skipped terms are exact zeros.
    // lazyProduct otherwise: an unrolled 8x8 product; Eigen's default goes through GEMV.
    State Qe;
    Control Ru;
    if (diagonal_) {
      Qe = Q_.diagonal().cwiseProduct(e);
      Ru = R_.diagonal().cwiseProduct(u);
    } else {
      Qe = Q_.lazyProduct(e);
      Ru = R_.lazyProduct(u);
    }
    if (g_x) *g_x = 2.0 * Qe;
    if (g_u) *g_u = 2.0 * Ru;
    return e.dot(Qe) + u.dot(Ru);
  }

  double terminal(const State& x, State* phi_x) const override {
    // the last row is r_f for every accepted shape (1, N or N + 1 rows)
    const State e = x - ref_.row(ref_.rows() - 1).transpose();
    const State Qe = Qf_.lazyProduct(e);
    if (phi_x) *phi_x = 2.0 * Qe;
    return e.dot(Qe);
  }

 private:
  Matrix8 Q_;
  Matrix2 R_;
  Matrix8 Qf_;
  RowMatrixX8 ref_;
  bool diagonal_ = false;  // Q and R diagonal
};

using Cost = BasicCost<kNx, kNu>;
using QuadraticCost = BasicQuadraticCost<kNx, kNu>;
using RowMatrixX8 = RowsOf<kNx>;
using RowMatrixX2 = RowsOf<kNu>;
template <class M>
using CostOf = BasicCost<M::nx, M::nu>;
template <class M>
using QuadraticCostOf = BasicQuadraticCost<M::nx, M::nu>;

}  // namespace crane3d
