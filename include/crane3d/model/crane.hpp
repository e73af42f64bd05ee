// crane3d: state equations of the 3D overhead crane and their analytic derivatives.
//
// State (31)   x = [x_M, y_M, a_x, a_y, xdot_M, ydot_M, adot_x, adot_y]
// Control (31) u = [u_x, u_y]     (forces [N]; normalised motor signals with an actuator)
//
// With s3 = sin x3, c3 = cos x3, s4 = sin x4, c4 = cos x4 and (34)
//   S = sqrt(s3^2 + s4^2) = sin(a),  T = sqrt(1 - s3^2 - s4^2) = cos(a),
//   A1 = u_x + m g s3 T + b_x(x5),   B1 = m s3 S,   C1 = m_C + m_F,
//   A2 = u_y + m g s4 T + b_y(x6),   B2 = m s4 S,   C2 = m_C,
// the cart accelerations X = xddot_M, Y = yddot_M solve (18)
//   A1 + B1 R = C1 X,  A2 + B2 R = C2 Y,  R = sqrt(X^2 + Y^2).
// R is the non-negative root of the quadratic (23), multiplied by C1^2 C2^2:
//   P(R) = D R^2 - 2 N1 R + K = 0,        with (48)
//   N1 = -(A1 B1 C2^2 + A2 B2 C1^2),  K = A1^2 C2^2 + A2^2 C1^2,
//   N2 = K - (A1 B2 - A2 B1)^2,       D = B1^2 C2^2 + B2^2 C1^2 - C1^2 C2^2,
//   R0 = (N1 - C1 C2 sqrt(N2)) / D    (28) corrected: the printed root lacks C1 C2,
// evaluated without cancellation as K / (N1 + C1 C2 sqrt(N2)) when N1 > 0. Then (29)
//   X = (A1 + B1 R0) / C1,  Y = (A2 + B2 R0) / C2
// and (32)-(33)
//   F = [x5, x6, x7, x8, X, Y,
//        x7^2 tan x3 - X / (l c3) - tan x3 (g T + S R0) / l,
//        x8^2 tan x4 - Y / (l c4) - tan x4 (g T + S R0) / l].
//
// Domain: |x3|, |x4| < pi/2, s3^2 + s4^2 < 1, D < 0 (then N2 >= 0 and the root is
// unique). See docs/model.md and docs/seed-errata.md.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <type_traits>

#include "crane3d/model/concept.hpp"
#include "crane3d/model/errors.hpp"
#include "crane3d/model/fast_math.hpp"
#include "crane3d/model/params.hpp"
#include "crane3d/model/sensors.hpp"

namespace crane3d {

template <typename Scalar>
using StateTpl = Eigen::Matrix<Scalar, kNx, 1>;
template <typename Scalar>
using ControlTpl = Eigen::Matrix<Scalar, kNu, 1>;

// Workspace of one evaluation: the outputs and the intermediates that calc() leaves for
// calcDiff(). Preallocated, fixed-size, no heap. One Data per thread.
template <typename Scalar>
struct CraneDataTpl {
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW

  StateTpl<Scalar> f;                     // F(x, u)
  Eigen::Matrix<Scalar, kNx, kNx> df_dx;  // dF/dx (calcDiff)
  Eigen::Matrix<Scalar, kNx, kNu> df_du;  // dF/du (calcDiff)
  Eigen::Matrix<Scalar, kNx, kNp> df_dp;  // dF/dp (calcDiffParams)

  // Intermediates, named as in the seed.
  Scalar s3, c3, s4, c4, tan3, tan4;  // sin, cos (calc), tan (calcDiff) of the rope angles
  Scalar S, T;                        // (34)
  Scalar i7, i8;                      // 1 / (l c3), 1 / (l c4): the divisors of (33)
  Scalar A1, A2, B1, B2;              // (34)
  Scalar N1, N2, sqrtN2, D, K;        // (48), K: constant term of (23) times C1^2 C2^2
  Scalar R, X, Y;                     // (28), (29)
  Scalar G;                           // g T + S R, the bracket of (33)
  Scalar th_x, th_y;                  // tanh(v / v_eps) per axis (0 when unused)
  Scalar dfx_dv, dfy_dv;              // d(u_force + b)/dv per axis (calcDiff)
  Scalar dfx_du, dfy_du;              // d(u_force)/du per axis, 1 without actuator (calcDiff)

  CraneDataTpl() {
    // The structural part of the Jacobians never changes: calcDiff writes only the rest.
    f.setZero();
    df_dx.setZero();
    df_dx.template topRightCorner<4, 4>().setIdentity();  // (32): xdot_1..4 = x5..8
    df_du.setZero();
    df_dp.setZero();
  }
};

// See CraneModelTpl::calcFrom.
template <typename Scalar>
struct TranscendentalsTpl {
  Scalar s3, c3, s4, c4, th_x, th_y;
};

template <typename Scalar>
class CraneModelTpl {
 public:
  using Params = ParamsTpl<Scalar>;
  using Data = CraneDataTpl<Scalar>;
  using State = StateTpl<Scalar>;
  using Control = ControlTpl<Scalar>;
  using MatrixXX = Eigen::Matrix<Scalar, kNx, kNx>;
  using MatrixXU = Eigen::Matrix<Scalar, kNx, kNu>;
  using MatrixXP = Eigen::Matrix<Scalar, kNx, kNp>;

  // Throws ParameterError if p is invalid.
  explicit CraneModelTpl(const Params& p = Params()) { setParams(p); }

  const Params& params() const noexcept { return p_; }
  void setParams(const Params& p) {
    validateParams(p);
    p_ = p;
    C1_ = p_.m_cart + p_.m_bridge;
    C2_ = p_.m_cart;
    if (p_.actuator) {
      C1_ += p_.inertia_x;
      C2_ += p_.inertia_y;
    }
    mg_ = p_.m_load * p_.g;
    iC1_ = Scalar(1) / C1_;
    iC2_ = Scalar(1) / C2_;
    inv_v_eps_ = Scalar(1) / p_.v_eps;
  }

  template <typename NewScalar>
  CraneModelTpl<NewScalar> cast() const {
    return CraneModelTpl<NewScalar>(p_.template cast<NewScalar>());
  }

  // Structure of F that the forward sensitivities exploit (tests/test_derivatives.cpp
  // checks it): F does not depend on the rail positions x[0], x[1] (moving the whole
  // crane along the rails changes nothing), and rows 0..3 are the kinematics (32),
  // dx_i/dt = x[4 + i], which u does not enter.
  static constexpr int kTranslationStates = 2;
  static constexpr int kKinematicRows = 4;

  // The model concept (model/concept.hpp): sizes, names, sensors, parameters.
  static constexpr int nx = kNx, nu = kNu, np = kNp, ny = 4;
  static constexpr const char* kName = "seed";
  static constexpr std::array<const char*, nx> stateNames() {
    return {"x_M", "y_M", "alpha_x", "alpha_y", "xdot_M", "ydot_M", "alphadot_x", "alphadot_y"};
  }
  static constexpr std::array<const char*, nu> inputNames() { return {"u_x", "u_y"}; }
  // what the lab crane's encoders measure: the cart positions and the angles of eq. (4)
  static constexpr std::array<const char*, ny> sensorNames() {
    return {"x_M", "y_M", "beta_x", "beta_y"};
  }
  static const std::array<const char*, np>& paramNames() { return crane3d::paramNames(); }
  Eigen::Matrix<Scalar, np, 1> paramVector() const { return p_.vector(); }
  // y = h(x) and H = dh/dx (model/sensors.hpp); DomainError outside the domain
  Measurement sensor(const Eigen::Matrix<double, nx, 1>& x, SensorJacobian* H = nullptr) const {
    return sensorOutput(x, H);
  }
  // InvalidMeasurementError for a y no lab crane's sensors give (model/sensors.hpp)
  static void validateSensor(const Measurement& y) { validateMeasurement(y); }
  // The estimate from one measurement: positions and rope angles from y (inverting eq.
  // (4)), velocities 0 (the EKF's first estimate).
  static Eigen::Matrix<double, nx, 1> initialStateFromSensor(const Measurement& y) {
    const Eigen::Vector2d a = stateFromSensor(y[2], y[3]);
    Eigen::Matrix<double, nx, 1> x;
    x << y[0], y[1], a[0], a[1], 0, 0, 0, 0;
    return x;
  }
  // The rope may not come closer to the horizontal than cos^2 a >= margin
  // (SolverOptions::horizontal_margin): ok, or the status to report.
  static DomainStatus marginStatus(const Data& d, double margin) noexcept {
    if (!(margin > 0)) return DomainStatus{};
    const double s3 = valueOf(d.s3), s4 = valueOf(d.s4);
    const double cos2 = 1.0 - s3 * s3 - s4 * s4;
    if (cos2 >= margin) return DomainStatus{};
    DomainStatus st;
    st.condition = DomainCondition::rope_horizontal;
    st.values = {{s3 * s3 + s4 * s4, margin}};
    return st;
  }

  // Effective moving masses of (18): C1 = m_C + m_F (+ inertia_x), C2 = m_C (+ inertia_y).
  const Scalar& C1() const noexcept { return C1_; }
  const Scalar& C2() const noexcept { return C2_; }

  // ---------------------------------------------------------------------------------
  // F(x, u) into d.f, plus the intermediates calcDiff needs.
  // Precondition (unchecked, for speed): x, u finite and inside the domain above. Outside
  // it the result is NaN or meaningless; use tryCalc / calcChecked when unsure.
  template <class DX, class DU>
  void calc(Data& d, const Eigen::MatrixBase<DX>& x, const Eigen::MatrixBase<DU>& u) const {
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DX, kNx);
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DU, kNu);
    detail::sinCos(Scalar(x[2]), d.s3, d.c3);
    detail::sinCos(Scalar(x[3]), d.s4, d.c4);
    d.th_x = axisTanh(x[4]);
    d.th_y = axisTanh(x[5]);
    calcAlgebraic(d, x, u);
  }

  // The transcendental values of one calc (sin, cos of the rope angles, tanh of the
  // friction), which are two thirds of its cost.
  using Transcendentals = TranscendentalsTpl<Scalar>;
  static Transcendentals transcendentals(const Data& d) noexcept {
    return {d.s3, d.c3, d.s4, d.c4, d.th_x, d.th_y};
  }

  // calc() with the transcendental values a calc at the same x returned: the same F and
  // intermediates bit for bit, for a discrete adjoint that evaluates the forward pass's
  // stage states again.
  template <class DX, class DU>
  void calcFrom(Data& d, const Transcendentals& tr, const Eigen::MatrixBase<DX>& x,
                const Eigen::MatrixBase<DU>& u) const {
    d.s3 = tr.s3;
    d.c3 = tr.c3;
    d.s4 = tr.s4;
    d.c4 = tr.c4;
    d.th_x = tr.th_x;
    d.th_y = tr.th_y;
    calcAlgebraic(d, x, u);
  }

 private:
  // The rest of calc, from the transcendental values in d.
  template <class DX, class DU>
  void calcAlgebraic(Data& d, const Eigen::MatrixBase<DX>& x,
                     const Eigen::MatrixBase<DU>& u) const {
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DX, kNx);
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DU, kNu);
    using std::sqrt;
    const Scalar ss = d.s3 * d.s3 + d.s4 * d.s4;
    // The divisors of (33) first: their divisions then run beside the root's chain instead
    // of ending F's longest one (F inside a Runge-Kutta step is latency-bound).
    d.i7 = Scalar(1) / (p_.rope_length * d.c3);
    d.i8 = Scalar(1) / (p_.rope_length * d.c4);
    d.S = sqrt(ss);              // (34), sin(alpha) by (5)
    d.T = sqrt(Scalar(1) - ss);  // (34), cos(alpha)
    const Scalar fx =
        axisForce(x[4], u[0], p_.c_x, p_.fc_x, p_.gain_x, p_.emf_x, p_.rotor_fc_x, d.th_x);
    const Scalar fy =
        axisForce(x[5], u[1], p_.c_y, p_.fc_y, p_.gain_y, p_.emf_y, p_.rotor_fc_y, d.th_y);
    d.A1 = fx + mg_ * d.s3 * d.T;
    d.A2 = fy + mg_ * d.s4 * d.T;
    d.B1 = p_.m_load * d.s3 * d.S;
    d.B2 = p_.m_load * d.s4 * d.S;

    const Scalar C1sq = C1_ * C1_, C2sq = C2_ * C2_;
    d.N1 = -(d.A1 * d.B1 * C2sq + d.A2 * d.B2 * C1sq);
    d.K = d.A1 * d.A1 * C2sq + d.A2 * d.A2 * C1sq;
    const Scalar E = d.A1 * d.B2 - d.A2 * d.B1;
    d.N2 = d.K - E * E;
    d.D = d.B1 * d.B1 * C2sq + d.B2 * d.B2 * C1sq - C1sq * C2sq;
    d.sqrtN2 = sqrt(d.N2);
    const Scalar q = C1_ * C2_ * d.sqrtN2;
    // Both branches are the same root (their product form is Vieta's); each is the one
    // that adds numbers of equal sign, so neither cancels.
    d.R = (d.N1 <= Scalar(0)) ? Scalar((d.N1 - q) / d.D) : Scalar(d.K / (d.N1 + q));
    d.X = (d.A1 + d.B1 * d.R) * iC1_;  // (29)
    d.Y = (d.A2 + d.B2 * d.R) * iC2_;
    d.G = p_.g * d.T + d.S * d.R;

    const Scalar l = p_.rope_length;
    d.f[0] = x[4];  // (32)
    d.f[1] = x[5];
    d.f[2] = x[6];
    d.f[3] = x[7];
    d.f[4] = d.X;
    d.f[5] = d.Y;
    // (33), written as (16)/(17)
    d.f[6] = (l * x[6] * x[6] * d.s3 - d.X - d.s3 * d.G) * d.i7;
    d.f[7] = (l * x[7] * x[7] * d.s4 - d.Y - d.s4 * d.G) * d.i8;
  }

 public:
  // dF/dx into d.df_dx and dF/du into d.df_du. Precondition: calc(d, x, u) ran last.
  //
  // This is (35)-(44) with dR0 obtained by differentiating P(R0) = 0 implicitly, which
  // is the corrected (49)-(50) in a form that needs no 1/D^2:
  //   dR0 = (C2 X (dA1 + R0 dB1) + C1 Y (dA2 + R0 dB2)) / sqrt(N2).
  // Where printed expressions are 0/0 the limits are used: at S = 0 the factors s_i dS
  // vanish (|s_i s_j| / S <= S); at R0 = 0 (X = Y = 0, so sqrt(N2) = 0) dR0 is taken as
  // 0. At rest (S = 0 too) that is the exact derivative; off rest with X = Y = 0 and
  // S > 0, F has a kink in u (R0 = |.|-like) and this is its symmetric generalised
  // derivative.
  template <class DX, class DU>
  void calcDiff(Data& d, const Eigen::MatrixBase<DX>& x, const Eigen::MatrixBase<DU>& u) const {
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DX, kNx);
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DU, kNu);
    (void)u;
    const Scalar m = p_.m_load;
    const Scalar l = p_.rope_length;
    const Scalar zero(0);
    d.tan3 = d.s3 / d.c3;
    d.tan4 = d.s4 / d.c4;
    axisSlopes(p_.c_x, p_.fc_x, p_.gain_x, p_.emf_x, p_.rotor_fc_x, d.th_x, d.dfx_dv, d.dfx_du);
    axisSlopes(p_.c_y, p_.fc_y, p_.gain_y, p_.emf_y, p_.rotor_fc_y, d.th_y, d.dfy_dv, d.dfy_du);
    // (43), (44)
    const Scalar invS = (d.S > zero) ? Scalar(Scalar(1) / d.S) : zero;
    const Scalar S_3 = d.s3 * d.c3 * invS, S_4 = d.s4 * d.c4 * invS;
    const Scalar invT = Scalar(1) / d.T;
    const Scalar T_3 = -d.s3 * d.c3 * invT, T_4 = -d.s4 * d.c4 * invT;
    // (37)-(42): the non-zero partials of A and B in x3, x4, x5, x6, u
    const Scalar A1_3 = mg_ * (d.c3 * d.T + d.s3 * T_3), A1_4 = mg_ * d.s3 * T_4;
    const Scalar A2_3 = mg_ * d.s4 * T_3, A2_4 = mg_ * (d.c4 * d.T + d.s4 * T_4);
    const Scalar B1_3 = m * (d.c3 * d.S + d.s3 * S_3), B1_4 = m * d.s3 * S_4;
    const Scalar B2_3 = m * d.s4 * S_3, B2_4 = m * (d.c4 * d.S + d.s4 * S_4);
    // corrected (49)
    const Scalar invQ = (d.sqrtN2 > zero) ? Scalar(Scalar(1) / d.sqrtN2) : zero;
    const Scalar k1 = C2_ * d.X * invQ, k2 = C1_ * d.Y * invQ;
    const Scalar R = d.R;
    const Scalar R_3 = k1 * (A1_3 + R * B1_3) + k2 * (A2_3 + R * B2_3);
    const Scalar R_4 = k1 * (A1_4 + R * B1_4) + k2 * (A2_4 + R * B2_4);
    const Scalar R_5 = k1 * d.dfx_dv, R_6 = k2 * d.dfy_dv;
    const Scalar R_u1 = k1 * d.dfx_du, R_u2 = k2 * d.dfy_du;
    // (36)
    const Scalar iC1 = iC1_, iC2 = iC2_;
    const Scalar X_3 = (A1_3 + R * B1_3 + d.B1 * R_3) * iC1;
    const Scalar X_4 = (A1_4 + R * B1_4 + d.B1 * R_4) * iC1;
    const Scalar X_5 = (d.dfx_dv + d.B1 * R_5) * iC1;
    const Scalar X_6 = d.B1 * R_6 * iC1;
    const Scalar X_u1 = (d.dfx_du + d.B1 * R_u1) * iC1;
    const Scalar X_u2 = d.B1 * R_u2 * iC1;
    const Scalar Y_3 = (A2_3 + R * B2_3 + d.B2 * R_3) * iC2;
    const Scalar Y_4 = (A2_4 + R * B2_4 + d.B2 * R_4) * iC2;
    const Scalar Y_5 = d.B2 * R_5 * iC2;
    const Scalar Y_6 = (d.dfy_dv + d.B2 * R_6) * iC2;
    const Scalar Y_u1 = d.B2 * R_u1 * iC2;
    const Scalar Y_u2 = (d.dfy_du + d.B2 * R_u2) * iC2;
    // derivatives of G = g T + S R0 (the bracket of (33))
    const Scalar G_3 = p_.g * T_3 + S_3 * R + d.S * R_3;
    const Scalar G_4 = p_.g * T_4 + S_4 * R + d.S * R_4;
    const Scalar G_5 = d.S * R_5, G_6 = d.S * R_6, G_u1 = d.S * R_u1, G_u2 = d.S * R_u2;

    auto& J = d.df_dx;
    J(4, 2) = X_3;
    J(4, 3) = X_4;
    J(4, 4) = X_5;
    J(4, 5) = X_6;
    J(5, 2) = Y_3;
    J(5, 3) = Y_4;
    J(5, 4) = Y_5;
    J(5, 5) = Y_6;
    // (35): row 7 = -(X_j + s3 G_j) / (l c3) for j != 3, plus the explicit x3 and x7 terms
    const Scalar i7 = d.i7, i8 = d.i8;
    const Scalar w7 = x[6] * x[6], w8 = x[7] * x[7];
    // d/dx3 of (l x7^2 s3 - X - s3 G) / (l c3); the quotient's second part is f7 tan3.
    J(6, 2) = (l * w7 * d.c3 - X_3 - d.c3 * d.G - d.s3 * G_3) * i7 + d.f[6] * d.tan3;
    J(6, 3) = -(X_4 + d.s3 * G_4) * i7;
    J(6, 4) = -(X_5 + d.s3 * G_5) * i7;
    J(6, 5) = -(X_6 + d.s3 * G_6) * i7;
    J(6, 6) = Scalar(2) * x[6] * d.tan3;
    J(7, 2) = -(Y_3 + d.s4 * G_3) * i8;
    J(7, 3) = (l * w8 * d.c4 - Y_4 - d.c4 * d.G - d.s4 * G_4) * i8 + d.f[7] * d.tan4;
    J(7, 4) = -(Y_5 + d.s4 * G_5) * i8;
    J(7, 5) = -(Y_6 + d.s4 * G_6) * i8;
    J(7, 7) = Scalar(2) * x[7] * d.tan4;

    auto& Ju = d.df_du;
    Ju(4, 0) = X_u1;
    Ju(4, 1) = X_u2;
    Ju(5, 0) = Y_u1;
    Ju(5, 1) = Y_u2;
    Ju(6, 0) = -(X_u1 + d.s3 * G_u1) * i7;
    Ju(6, 1) = -(X_u2 + d.s3 * G_u2) * i7;
    Ju(7, 0) = -(Y_u1 + d.s4 * G_u1) * i8;
    Ju(7, 1) = -(Y_u2 + d.s4 * G_u2) * i8;
  }

  // dF/dp into d.df_dp (columns in ParamIndex order). Precondition: calc(d, x, u) ran last.
  // The parameters enter through A, B (m_load, friction, actuator), C1, C2 (masses,
  // reflected inertia) and l; dR0 follows from P(R0) = 0 as in calcDiff, now with
  //   dP/dC1 = -2 C1 C2^2 X^2,  dP/dC2 = -2 C1^2 C2 Y^2.
  template <class DX, class DU>
  void calcDiffParams(Data& d, const Eigen::MatrixBase<DX>& x,
                      const Eigen::MatrixBase<DU>& u) const {
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DX, kNx);
    EIGEN_STATIC_ASSERT_VECTOR_SPECIFIC_SIZE(DU, kNu);
    using Row = Eigen::Matrix<Scalar, 1, kNp>;
    Row dA1 = Row::Zero(), dA2 = Row::Zero(), dB1 = Row::Zero(), dB2 = Row::Zero();
    Row dC1 = Row::Zero(), dC2 = Row::Zero();
    const Scalar vx = x[4], vy = x[5];
    dA1[kMLoad] = p_.g * d.s3 * d.T;
    dA2[kMLoad] = p_.g * d.s4 * d.T;
    dB1[kMLoad] = d.s3 * d.S;
    dB2[kMLoad] = d.s4 * d.S;
    if (p_.friction != FrictionKind::none) {
      dA1[kCx] = -vx;
      dA2[kCy] = -vy;
    }
    if (p_.friction == FrictionKind::coulomb_viscous) {
      dA1[kFcx] = -d.th_x;
      dA2[kFcy] = -d.th_y;
    }
    dC1[kMCart] = Scalar(1);
    dC1[kMBridge] = Scalar(1);
    dC2[kMCart] = Scalar(1);
    if (p_.actuator) {
      dA1[kGainX] = u[0];
      dA2[kGainY] = u[1];
      dA1[kEmfX] = -vx;
      dA2[kEmfY] = -vy;
      dA1[kRotorFcX] = -d.th_x;
      dA2[kRotorFcY] = -d.th_y;
      dC1[kInertiaX] = Scalar(1);
      dC2[kInertiaY] = Scalar(1);
    }
    const Scalar zero(0);
    const Scalar invQ = (d.sqrtN2 > zero) ? Scalar(Scalar(1) / d.sqrtN2) : zero;
    const Row e1 = dA1 + d.R * dB1 - d.X * dC1;  // C1 dX - B1 dR
    const Row e2 = dA2 + d.R * dB2 - d.Y * dC2;
    const Row dR = (C2_ * d.X * invQ) * e1 + (C1_ * d.Y * invQ) * e2;
    const Row dX = (e1 + d.B1 * dR) / C1_;
    const Row dY = (e2 + d.B2 * dR) / C2_;
    const Row dG = d.S * dR;
    const Scalar l = p_.rope_length;
    const Scalar i7 = d.i7, i8 = d.i8;
    d.df_dp.row(4) = dX;
    d.df_dp.row(5) = dY;
    d.df_dp.row(6) = -(dX + d.s3 * dG) * i7;
    d.df_dp.row(7) = -(dY + d.s4 * dG) * i8;
    // l enters (33) only through 1/l: d/dl of -(X + s3 G)/(l c3) is (X + s3 G)/(l^2 c3).
    d.df_dp(6, kRopeLength) = (d.X + d.s3 * d.G) * i7 / l;
    d.df_dp(7, kRopeLength) = (d.Y + d.s4 * d.G) * i8 / l;
  }

  // (dF/dp)^T lam without forming dF/dp: the reverse-mode form of calcDiffParams, for the
  // adjoint's parameter quadrature. Precondition: calc(d, x, u) ran last.
  // lam^T F_p = lam5 dX + lam6 dY + lam7 df7 + lam8 df8 with df7 = -(dX + s3 S dR) / (l c3),
  // dX = (e1 + B1 dR) / C1, dY = (e2 + B2 dR) / C2, dR = k1 e1 + k2 e2 (calcDiffParams),
  // collapses to h1 e1 + h2 e2 plus the rope-length column.
  template <class DX, class DU, class DL>
  Eigen::Matrix<Scalar, kNp, 1> paramGradientDensity(const Data& d, const Eigen::MatrixBase<DX>& x,
                                                     const Eigen::MatrixBase<DU>& u,
                                                     const Eigen::MatrixBase<DL>& lam) const {
    const Reverse r = reverse(d, lam);
    return paramGradientFrom(d, x, u, lam, r);
  }

  // lam^T dF/dx, lam^T dF/du and, if gp is given, lam^T dF/dp in one reverse sweep through
  // calc's intermediates, for the explicit methods' discrete adjoint, which needs exactly
  // these three products per stage. Forming dF/dx and dF/du (calcDiff) and multiplying
  // cost about twice as much. Precondition: calc(d, x, u) ran last (calcDiff need not).
  // It is calcDiff's J^T lam regrouped, with its limits at S = 0 and sqrt(N2) = 0:
  // with h1, h2 the adjoints of A1, A2 (those of B1, B2 are h1 R, h2 R) and
  //   Tbar = m g (h1 s3 + h2 s4) + g Gbar,   Sbar = R (m (h1 s3 + h2 s4) + Gbar),
  // the x3 entry is c3 (h1 (m g T + m R S) + s3 (Sbar / S - Tbar / T)) plus F7's explicit
  // x3 terms (the quotient's), the x5 entry lam_1 + h1 d(u_force + b)/dv, and so on.
  template <class DX, class DU, class DL, class GX, class GU>
  void vectorJacobianProduct(const Data& d, const Eigen::MatrixBase<DX>& x,
                             const Eigen::MatrixBase<DU>& u, const Eigen::MatrixBase<DL>& lam,
                             Eigen::MatrixBase<GX>& gx, Eigen::MatrixBase<GU>& gu,
                             Eigen::Matrix<Scalar, kNp, 1>* gp) const {
    const Scalar zero(0);
    const Scalar m = p_.m_load;
    const Reverse r = reverse(d, lam);
    Scalar dfx_dv, dfx_du, dfy_dv, dfy_du;
    axisSlopes(p_.c_x, p_.fc_x, p_.gain_x, p_.emf_x, p_.rotor_fc_x, d.th_x, dfx_dv, dfx_du);
    axisSlopes(p_.c_y, p_.fc_y, p_.gain_y, p_.emf_y, p_.rotor_fc_y, d.th_y, dfy_dv, dfy_du);
    const Scalar invS = (d.S > zero) ? Scalar(Scalar(1) / d.S) : zero;
    const Scalar invT = Scalar(1) / d.T;
    const Scalar hs = r.h1 * d.s3 + r.h2 * d.s4;
    const Scalar Tbar = mg_ * hs + p_.g * r.gG;
    const Scalar Sbar = d.R * (m * hs + r.gG);
    const Scalar w = Sbar * invS - Tbar * invT;
    const Scalar AB = mg_ * d.T + m * d.R * d.S;  // d(A_i + R B_i)/ds_i through s_i alone
    const Scalar tan3 = d.s3 / d.c3, tan4 = d.s4 / d.c4;
    const Scalar l = p_.rope_length;
    gx[0] = zero;
    gx[1] = zero;
    gx[2] = d.c3 * (r.h1 * AB + d.s3 * w) +
            lam[6] * ((l * x[6] * x[6] * d.c3 - d.c3 * d.G) * r.i7 + d.f[6] * tan3);
    gx[3] = d.c4 * (r.h2 * AB + d.s4 * w) +
            lam[7] * ((l * x[7] * x[7] * d.c4 - d.c4 * d.G) * r.i8 + d.f[7] * tan4);
    gx[4] = lam[0] + r.h1 * dfx_dv;
    gx[5] = lam[1] + r.h2 * dfy_dv;
    gx[6] = lam[2] + lam[6] * Scalar(2) * x[6] * tan3;
    gx[7] = lam[3] + lam[7] * Scalar(2) * x[7] * tan4;
    gu[0] = r.h1 * dfx_du;
    gu[1] = r.h2 * dfy_du;
    if (gp) *gp = paramGradientFrom(d, x, u, lam, r);
  }

  // ---------------------------------------------------------------------------------
  // Adjoint right-hand side for a running cost g(x, u):
  //   lam_dot = -(dF/dx)^T lam - (dg/dx)^T.
  // Precondition: calcDiff(d, x, u) ran last.
  template <class DL, class DG, class DO>
  void adjointRhs(const Data& d, const Eigen::MatrixBase<DL>& lam,
                  const Eigen::MatrixBase<DG>& dg_dx, const Eigen::MatrixBase<DO>& lam_dot) const {
    Eigen::MatrixBase<DO>& out = const_cast<Eigen::MatrixBase<DO>&>(lam_dot);
    // Rows 0-3 of dF/dx are [0 I] (32), so the transposed product is that of rows 4-7 (a
    // 4 x 8 block, unrolled) plus lam_1..4 on the velocity entries: half the products of
    // the full one, which Eigen sent through GEMV, a sixth of the explicit adjoint's work.
    StateTpl<Scalar> v =
        d.df_dx.template bottomRows<4>().transpose().lazyProduct(lam.template tail<4>());
    v.template tail<4>() += lam.template head<4>();
    out = -v - dg_dx;
  }

  // Density of the control gradient: (dF/du)^T lam + (dg/du)^T, integrated over an
  // interval it gives dJ/dU_k. Precondition: calcDiff(d, x, u) ran last.
  template <class DL, class DG>
  Control controlGradientDensity(const Data& d, const Eigen::MatrixBase<DL>& lam,
                                 const Eigen::MatrixBase<DG>& dg_du) const {
    // rows 0-3 of dF/du are zero (32)
    return d.df_du.template bottomRows<4>().transpose().lazyProduct(lam.template tail<4>()) + dg_du;
  }

  // ---------------------------------------------------------------------------------
  // Checked entry points. They never produce NaN: an (x, u) outside the domain is
  // reported, with the offending values, instead of evaluated.
  template <class DX, class DU>
  DomainStatus checkInputs(const Eigen::MatrixBase<DX>& x,
                           const Eigen::MatrixBase<DU>& u) const noexcept {
    DomainStatus st = checkFiniteAndAngles(x, u);
    if (!st) return st;
    // the sines calc takes, so that this check and checkResult's agree to the last bit
    double sx, sy, cx, cy;
    detail::sinCos(valueOf(x[2]), sx, cx);
    detail::sinCos(valueOf(x[3]), sy, cy);
    const double ss = sx * sx + sy * sy;
    if (!(ss < 1.0)) return fail(DomainCondition::rope_horizontal, ss, 0.0);
    return st;
  }

  // The checks that need no evaluation: finite inputs, |alpha| < pi/2.
  template <class DX, class DU>
  DomainStatus checkFiniteAndAngles(const Eigen::MatrixBase<DX>& x,
                                    const Eigen::MatrixBase<DU>& u) const noexcept {
    DomainStatus st;
    // the usual case in one branch; the loops below only name the offending entry
    const double ax = valueOf(x[2]), ay = valueOf(x[3]);
    const double half_pi = 1.5707963267948966;
    if (allFinite(x) && allFinite(u) && std::abs(ax) < half_pi && std::abs(ay) < half_pi) return st;
    for (int i = 0; i < kNx; ++i) {
      const double v = valueOf(x[i]);
      if (!std::isfinite(v)) return fail(DomainCondition::non_finite_state, i, v);
    }
    for (int i = 0; i < kNu; ++i) {
      const double v = valueOf(u[i]);
      if (!std::isfinite(v)) return fail(DomainCondition::non_finite_control, i, v);
    }
    if (!(std::abs(ax) < half_pi && std::abs(ay) < half_pi))
      return fail(DomainCondition::angle_out_of_range, ax, ay);
    return st;
  }

  // Checks what the evaluation tells: sin^2 + sin^2 < 1 (from the sines calc computed),
  // N2 >= 0 (a real root), D < 0 (a unique non-negative root), a finite F. Overflow of the
  // intermediates is reported as such rather than as the NaN comparison it would otherwise turn
  // into.
  DomainStatus checkResult(const Data& d) const noexcept {
    const double sx = valueOf(d.s3), sy = valueOf(d.s4);
    const double ss = sx * sx + sy * sy;
    if (!(ss < 1.0)) return fail(DomainCondition::rope_horizontal, ss, 0.0);
    const double N2 = valueOf(d.N2), D = valueOf(d.D);
    if (!std::isfinite(N2) || !std::isfinite(D))
      return fail(DomainCondition::non_finite_result, -1, std::isfinite(N2) ? D : N2);
    if (!(N2 >= 0.0)) return fail(DomainCondition::negative_discriminant, N2, 0);
    if (!(D < 0.0)) return fail(DomainCondition::degenerate_system, D, 0);
    if (allFinite(d.f)) return DomainStatus{};
    for (int i = 0; i < kNx; ++i)
      if (!std::isfinite(valueOf(d.f[i]))) return fail(DomainCondition::non_finite_result, i, 0);
    return DomainStatus{};
  }

  // calc() behind the domain checks; on failure d.f is left unspecified.
  template <class DX, class DU>
  DomainStatus tryCalc(Data& d, const Eigen::MatrixBase<DX>& x,
                       const Eigen::MatrixBase<DU>& u) const noexcept {
    DomainStatus st = checkFiniteAndAngles(x, u);
    if (!st) return st;
    calc(d, x, u);
    return checkResult(d);
  }

  // calc() + calcDiff() behind the domain checks; the Jacobians are checked finite too.
  template <class DX, class DU>
  DomainStatus tryCalcDiff(Data& d, const Eigen::MatrixBase<DX>& x,
                           const Eigen::MatrixBase<DU>& u) const noexcept {
    DomainStatus st = tryCalc(d, x, u);
    if (!st) return st;
    calcDiff(d, x, u);
    for (int i = 0; i < kNx; ++i) {
      for (int j = 0; j < kNx; ++j)
        if (!std::isfinite(valueOf(d.df_dx(i, j))))
          return fail(DomainCondition::non_finite_result, kNx + i * kNx + j, 0);
      for (int j = 0; j < kNu; ++j)
        if (!std::isfinite(valueOf(d.df_du(i, j))))
          return fail(DomainCondition::non_finite_result, kNx * (kNx + 1) + i * kNu + j, 0);
    }
    return st;
  }

  // calc() + calcDiffParams() behind the domain checks, with dF/dp checked finite: for
  // extreme but valid parameters (a rope of 1e-300 m) or near N2 = 0 the derivative of a
  // finite F can overflow, so a successful tryCalc does not make calcDiffParams finite.
  template <class DX, class DU>
  DomainStatus tryCalcDiffParams(Data& d, const Eigen::MatrixBase<DX>& x,
                                 const Eigen::MatrixBase<DU>& u) const noexcept {
    DomainStatus st = tryCalc(d, x, u);
    if (!st) return st;
    calcDiffParams(d, x, u);
    constexpr int first = kNx * (kNx + 1 + kNu);
    for (int i = 0; i < kNx; ++i)
      for (int j = 0; j < kNp; ++j)
        if (!std::isfinite(valueOf(d.df_dp(i, j))))
          return fail(DomainCondition::non_finite_result, first + i * kNp + j, 0);
    return st;
  }

  // adjointRhs() behind checks of lam and of the result: a costate that is not finite, or
  // one so large that -(dF/dx)^T lam overflows, is reported instead of propagated.
  // Precondition: tryCalcDiff(d, x, u) succeeded last.
  template <class DL, class DG, class DO>
  DomainStatus tryAdjointRhs(const Data& d, const Eigen::MatrixBase<DL>& lam,
                             const Eigen::MatrixBase<DG>& dg_dx,
                             const Eigen::MatrixBase<DO>& lam_dot) const noexcept {
    for (int i = 0; i < kNx; ++i) {
      const double v = valueOf(lam[i]);
      if (!std::isfinite(v)) return fail(DomainCondition::non_finite_costate, i, v);
    }
    adjointRhs(d, lam, dg_dx, lam_dot);
    for (int i = 0; i < kNx; ++i)
      if (!std::isfinite(valueOf(lam_dot[i])))
        return fail(DomainCondition::non_finite_result, i, valueOf(lam_dot[i]));
    return DomainStatus{};
  }

  // Throwing forms: DomainError carries the DomainStatus.
  template <class DX, class DU>
  void calcChecked(Data& d, const Eigen::MatrixBase<DX>& x, const Eigen::MatrixBase<DU>& u) const {
    const DomainStatus st = tryCalc(d, x, u);
    if (!st) throw DomainError(st);
  }
  template <class DX, class DU>
  void calcDiffChecked(Data& d, const Eigen::MatrixBase<DX>& x,
                       const Eigen::MatrixBase<DU>& u) const {
    const DomainStatus st = tryCalcDiff(d, x, u);
    if (!st) throw DomainError(st);
  }

 private:
  // The first part of every reverse sweep through calc: the adjoints of X, Y and G in
  // lam^T F (gX, gY, gG), and through the root R0 of (23) those of A1 and A2 (h1, h2).
  struct Reverse {
    Scalar i7, i8, gG, h1, h2;
  };
  template <class DL>
  Reverse reverse(const Data& d, const Eigen::MatrixBase<DL>& lam) const {
    const Scalar zero(0);
    Reverse r;
    r.i7 = d.i7;
    r.i8 = d.i8;
    const Scalar gX = lam[4] - lam[6] * r.i7, gY = lam[5] - lam[7] * r.i8;
    r.gG = -(lam[6] * r.i7 * d.s3 + lam[7] * r.i8 * d.s4);
    const Scalar invQ = (d.sqrtN2 > zero) ? Scalar(Scalar(1) / d.sqrtN2) : zero;
    const Scalar hR = gX * d.B1 * iC1_ + gY * d.B2 * iC2_ + d.S * r.gG;
    r.h1 = gX * iC1_ + hR * C2_ * d.X * invQ;
    r.h2 = gY * iC2_ + hR * C1_ * d.Y * invQ;
    return r;
  }

  // lam^T dF/dp from the sweep's h1, h2 (see paramGradientDensity).
  template <class DX, class DU, class DL>
  Eigen::Matrix<Scalar, kNp, 1> paramGradientFrom(const Data& d, const Eigen::MatrixBase<DX>& x,
                                                  const Eigen::MatrixBase<DU>& u,
                                                  const Eigen::MatrixBase<DL>& lam,
                                                  const Reverse& r) const {
    const Scalar h1 = r.h1, h2 = r.h2;
    // e1 = dA1 + R dB1 - X dC1 and e2 likewise, column by column (see calcDiffParams)
    Eigen::Matrix<Scalar, kNp, 1> g = Eigen::Matrix<Scalar, kNp, 1>::Zero();
    const Scalar vx = x[4], vy = x[5];
    g[kMCart] = -h1 * d.X - h2 * d.Y;
    g[kMBridge] = -h1 * d.X;
    g[kMLoad] =
        h1 * (p_.g * d.s3 * d.T + d.R * d.s3 * d.S) + h2 * (p_.g * d.s4 * d.T + d.R * d.s4 * d.S);
    if (p_.friction != FrictionKind::none) {
      g[kCx] = -h1 * vx;
      g[kCy] = -h2 * vy;
    }
    if (p_.friction == FrictionKind::coulomb_viscous) {
      g[kFcx] = -h1 * d.th_x;
      g[kFcy] = -h2 * d.th_y;
    }
    if (p_.actuator) {
      g[kGainX] = h1 * u[0];
      g[kGainY] = h2 * u[1];
      g[kEmfX] = -h1 * vx;
      g[kEmfY] = -h2 * vy;
      g[kInertiaX] = -h1 * d.X;
      g[kInertiaY] = -h2 * d.Y;
      g[kRotorFcX] = -h1 * d.th_x;
      g[kRotorFcY] = -h2 * d.th_y;
    }
    const Scalar l = p_.rope_length;
    g[kRopeLength] = (lam[6] * (d.X + d.s3 * d.G) * r.i7 + lam[7] * (d.Y + d.s4 * d.G) * r.i8) / l;
    return g;
  }

  // Whether every entry is finite, without a branch per entry: v * 0 is 0 for finite v
  // and NaN otherwise, and a NaN term makes the sum NaN. These checks run at every F
  // evaluation of the integrators, where one isfinite per entry cost a third as much as
  // the rest of the evaluation's overhead.
  template <class V>
  static bool allFinite(const Eigen::MatrixBase<V>& v) noexcept {
    if constexpr (std::is_same_v<typename V::Scalar, double>) {
      return (v.array() * 0.0).sum() == 0.0;  // Eigen's reduction: vectorised, unrolled
    } else {
      double s = 0.0;
      for (Eigen::Index i = 0; i < v.size(); ++i) s += valueOf(v[i]) * 0.0;
      return s == 0.0;
    }
  }

  static DomainStatus fail(DomainCondition c, double a, double b) noexcept {
    DomainStatus st;
    st.condition = c;
    st.values = {{a, b}};
    return st;
  }

  // tanh(v / v_eps) of one axis where the friction or the actuator uses it, else 0.
  Scalar axisTanh(const Scalar& v) const {
    const bool coulomb = p_.friction == FrictionKind::coulomb_viscous;
    return (coulomb || p_.actuator) ? Scalar(detail::tanhOf(Scalar(v * inv_v_eps_))) : Scalar(0);
  }
  // Input force plus resistance along one axis, u + b(v) of eq. (1), with the actuator
  // (params.hpp) when enabled; th = axisTanh(v).
  Scalar axisForce(const Scalar& v, const Scalar& u, const Scalar& c, const Scalar& fc,
                   const Scalar& gain, const Scalar& emf, const Scalar& rotor_fc,
                   const Scalar& th) const {
    const bool coulomb = p_.friction == FrictionKind::coulomb_viscous;
    Scalar f = p_.actuator ? Scalar(gain * u - emf * v - rotor_fc * th) : u;
    if (p_.friction != FrictionKind::none) f -= c * v;
    if (coulomb) f -= fc * th;
    return f;
  }

  // d(axisForce)/dv and d(axisForce)/du, from the tanh that calc left.
  void axisSlopes(const Scalar& c, const Scalar& fc, const Scalar& gain, const Scalar& emf,
                  const Scalar& rotor_fc, const Scalar& th, Scalar& df_dv, Scalar& df_du) const {
    const Scalar dth = (Scalar(1) - th * th) * inv_v_eps_;
    Scalar dv(0);
    if (p_.friction != FrictionKind::none) dv -= c;
    if (p_.friction == FrictionKind::coulomb_viscous) dv -= fc * dth;
    df_du = Scalar(1);
    if (p_.actuator) {
      dv -= emf + rotor_fc * dth;
      df_du = gain;
    }
    df_dv = dv;
  }

  Params p_;
  Scalar C1_, C2_, iC1_, iC2_, mg_, inv_v_eps_;
};

using CraneModel = CraneModelTpl<double>;
static_assert(requireModel<CraneModel>());
using CraneData = CraneDataTpl<double>;
using State = StateTpl<double>;
using Control = ControlTpl<double>;

}  // namespace crane3d
