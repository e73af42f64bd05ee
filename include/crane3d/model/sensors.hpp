// crane3d: what the laboratory crane measures, and where the payload is.
//
// The state uses the rope angles a_x, a_y (31); the encoders measure b_x, b_y, related
// by eq. (4):  sin a_x = cos a_y sin b_x,  a_y = b_y.  Both directions are defined on
// the model's domain sin^2 a_x + sin^2 a_y < 1 (equivalently |sin a_x| < cos a_y).
// The payload hangs at the cart position plus l [sin a_x, sin a_y, -cos a] (10), (34),
// with the cart on the plane z = 0.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <string>

#include "crane3d/model/errors.hpp"
#include "crane3d/model/params.hpp"

namespace crane3d {

namespace detail {
inline DomainStatus anglesStatus(double ax, double ay, double ss) {
  DomainStatus st;
  const double half_pi = 1.5707963267948966;
  if (!std::isfinite(ax) || !std::isfinite(ay) || !(std::abs(ax) < half_pi) ||
      !(std::abs(ay) < half_pi)) {
    st.condition = DomainCondition::angle_out_of_range;
    st.values = {{ax, ay}};
  } else if (!(ss < 1.0)) {
    st.condition = DomainCondition::rope_horizontal;
    st.values = {{ss, 0.0}};
  }
  return st;
}

inline DomainStatus nonFinite(int i, double v) {
  DomainStatus st;
  st.condition = DomainCondition::non_finite_state;
  st.values = {{static_cast<double>(i), v}};
  return st;
}

// An output entry overflowed. Index: the position's entries 0..2, then 3 + the row-major
// index into the Jacobian.
inline DomainStatus overflow(int i, double v) {
  DomainStatus st;
  st.condition = DomainCondition::non_finite_result;
  st.values = {{static_cast<double>(i), v}};
  return st;
}
}  // namespace detail

// (a_x, a_y) -> (b_x, b_y). J_beta_alpha, if given, receives d(b)/d(a).
// Throws DomainError outside the domain.
template <typename Scalar>
Eigen::Matrix<Scalar, 2, 1> sensorFromState(const Scalar& ax, const Scalar& ay,
                                            Eigen::Matrix<Scalar, 2, 2>* J_beta_alpha = nullptr) {
  using std::atan2;
  using std::cos;
  using std::sin;
  using std::sqrt;
  const Scalar s3 = sin(ax), c3 = cos(ax), s4 = sin(ay), c4 = cos(ay);
  const Scalar ss = s3 * s3 + s4 * s4;
  const DomainStatus st = detail::anglesStatus(valueOf(ax), valueOf(ay), valueOf(ss));
  if (!st) throw DomainError(st);
  // sin b_x = s3 / c4 and cos b_x = sqrt(c4^2 - s3^2) / c4, so b_x = atan2(s3, sqrt(q))
  // with q = (c4 - s3)(c4 + s3): unlike asin(s3 / c4), whose argument rounds past 1 next to
  // the domain edge, it is defined everywhere, and the factored q keeps sin b_x = s3 / c4 to
  // rounding even where c4 is small (1 - ss would carry the rounding of ss). q < 0 is
  // rounding at the edge itself, where b_x = +-pi/2.
  const Scalar q = (c4 - s3) * (c4 + s3);
  Scalar bx = atan2(s3, q > Scalar(0) ? Scalar(sqrt(q)) : Scalar(0));
  // Right at the edge bx rounds to the double nearest pi/2, which the range check of
  // stateFromSensor excludes; the largest double below it keeps the two composable.
  const double b_max = 1.5707963267948963;
  if (valueOf(bx) > b_max) bx = Scalar(b_max);
  if (valueOf(bx) < -b_max) bx = Scalar(-b_max);
  Eigen::Matrix<Scalar, 2, 1> beta;
  beta << bx, ay;
  if (J_beta_alpha) {
    const Scalar T = sqrt(Scalar(1) - ss);  // cos(a): the domain check guarantees T > 0
    *J_beta_alpha << c3 / T, s3 * s4 / (c4 * T), Scalar(0), Scalar(1);
  }
  return beta;
}

// (b_x, b_y) -> (a_x, a_y). J_alpha_beta, if given, receives d(a)/d(b).
// Every finite |b_x|, |b_y| < pi/2 maps into the domain.
template <typename Scalar>
Eigen::Matrix<Scalar, 2, 1> stateFromSensor(const Scalar& bx, const Scalar& by,
                                            Eigen::Matrix<Scalar, 2, 2>* J_alpha_beta = nullptr) {
  using std::asin;
  using std::cos;
  using std::sin;
  // only the range of the encoder angles can fail: (4) maps them into the domain
  const DomainStatus st = detail::anglesStatus(valueOf(bx), valueOf(by), 0.0);
  if (!st) throw DomainError(st);
  const Scalar sx = sin(bx), cx = cos(bx), sy = sin(by), cy = cos(by);
  const Scalar s3 = cy * sx;
  const Scalar ax = asin(s3);
  Eigen::Matrix<Scalar, 2, 1> alpha;
  alpha << ax, by;
  if (J_alpha_beta) {
    const Scalar c3 = cos(ax);
    *J_alpha_beta << cy * cx / c3, -sy * sx / c3, Scalar(0), Scalar(1);
  }
  return alpha;
}

// World position of the payload for state x and rope length l. J_pos_x, if given,
// receives d(position)/dx (3 x 8). Throws DomainError outside the domain, for a non-finite
// cart position, and when an output overflows (an absurd l).
template <typename Scalar, class DX>
Eigen::Matrix<Scalar, 3, 1> payloadPosition(const Eigen::MatrixBase<DX>& x, const Scalar& l,
                                            Eigen::Matrix<Scalar, 3, kNx>* J_pos_x = nullptr) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const Scalar s3 = sin(Scalar(x[2])), c3 = cos(Scalar(x[2]));
  const Scalar s4 = sin(Scalar(x[3])), c4 = cos(Scalar(x[3]));
  const Scalar ss = s3 * s3 + s4 * s4;
  const DomainStatus st = detail::anglesStatus(valueOf(x[2]), valueOf(x[3]), valueOf(ss));
  if (!st) throw DomainError(st);
  for (int i = 0; i < 2; ++i)
    if (!std::isfinite(valueOf(x[i]))) throw DomainError(detail::nonFinite(i, valueOf(x[i])));
  const Scalar T = sqrt(Scalar(1) - ss);
  Eigen::Matrix<Scalar, 3, 1> pos;
  pos << x[0] + l * s3, x[1] + l * s4, -l * T;
  for (int i = 0; i < 3; ++i)
    if (!std::isfinite(valueOf(pos[i]))) throw DomainError(detail::overflow(i, valueOf(pos[i])));
  if (J_pos_x) {
    J_pos_x->setZero();
    (*J_pos_x)(0, 0) = Scalar(1);
    (*J_pos_x)(1, 1) = Scalar(1);
    (*J_pos_x)(0, 2) = l * c3;
    (*J_pos_x)(1, 3) = l * c4;
    (*J_pos_x)(2, 2) = l * s3 * c3 / T;
    (*J_pos_x)(2, 3) = l * s4 * c4 / T;
    // l / T overflows for an absurd rope length right at the rope-horizontal boundary
    for (int j = 2; j < 4; ++j)
      if (!std::isfinite(valueOf((*J_pos_x)(2, j))))
        throw DomainError(detail::overflow(3 + 2 * kNx + j, valueOf((*J_pos_x)(2, j))));
  }
  return pos;
}

// The lab crane's sensor vector: the cart positions and the encoder angles of eq. (4).
using Measurement = Eigen::Matrix<double, 4, 1>;
using SensorJacobian = Eigen::Matrix<double, 4, kNx>;

// h(x) = (x_M, y_M, beta_x, beta_y) and, if H is given, dh/dx. Throws DomainError outside
// the model's domain (anglesStatus above).
inline Measurement sensorOutput(const Eigen::Matrix<double, kNx, 1>& x,
                                SensorJacobian* H = nullptr) {
  Eigen::Matrix2d J;
  const Eigen::Vector2d beta = sensorFromState(x[2], x[3], H ? &J : nullptr);
  Measurement y;
  y << x[0], x[1], beta[0], beta[1];
  if (H) {
    H->setZero();
    (*H)(0, 0) = 1.0;
    (*H)(1, 1) = 1.0;
    H->block<2, 2>(2, 2) = J;
  }
  return y;
}

// Throws InvalidMeasurementError for a NaN/Inf entry or an encoder angle |beta| >= pi/2.
// The largest |value| a controller takes for a position [m] or a rate: no crane's rails run
// a thousand kilometres, and past ~1e150 the quadratic costs and covariances overflow to
// inf and NaN without a word, so a value beyond it is a unit or wiring error, said as one.
constexpr double kMaxControllerMagnitude = 1e6;

// the crane's sensor vector: finite, positions within that bound, encoder angles in range
inline void validateMeasurement(const Measurement& y) {
  for (int i = 0; i < 4; ++i)
    if (!std::isfinite(y[i])) throw InvalidMeasurementError(i, y[i], "is not finite");
  for (int i = 0; i < 2; ++i)
    if (!(std::abs(y[i]) <= kMaxControllerMagnitude))
      throw InvalidMeasurementError(i, y[i], "is beyond the 1e6 m a crane's position can be");
  for (int i = 2; i < 4; ++i)
    if (!(std::abs(y[i]) < 1.5707963267948966))
      throw InvalidMeasurementError(i, y[i], "is outside the encoder range |beta| < pi/2");
}

}  // namespace crane3d
