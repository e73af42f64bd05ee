// crane3d: the elementary functions the models' hot paths call: sin and cos of one angle
// in one call, and a tanh that stays exact near 0 and saturates without overflow. Generic
// scalars (float, AutoDiff, SIMD packs) take the std / ADL versions.
#pragma once

#include <cmath>

namespace crane3d {

namespace detail {
// sin and cos of one angle in one call where the platform has it. Without
// -fno-math-errno compilers keep std::sin and std::cos as two calls, and they are a
// fifth of the cost of F.
template <typename Scalar>
inline void sinCos(const Scalar& a, Scalar& s, Scalar& c) {
  using std::cos;
  using std::sin;
  s = sin(a);
  c = cos(a);
}
// tanh of a double in fdlibm's two ranges (glibc's tanh is fdlibm's): without the
// library's wrapper the friction's two tanh per F cost a third fewer instructions
// (callgrind).
// Other scalar types (automatic differentiation) use their own tanh.
template <typename Scalar>
inline Scalar tanhOf(const Scalar& x) {
  using std::tanh;
  return tanh(x);
}
inline double tanhOf(const double& x) {
  const double a = std::abs(x);
  if (!(a < 22.0)) return std::isnan(x) ? x : std::copysign(1.0, x);  // |tanh| rounds to 1
  if (a < 0x1p-55) return x * (1.0 + x);
  double z;
  if (a >= 1.0) {
    // exp where fdlibm takes expm1: for a >= 1 nothing cancels (2 / (e^2a + 1) <= 0.24),
    // the error stays within fdlibm's 2 ulp (tested), and the shorter call ends a chain
    // that F inside a Runge-Kutta step waits for (7% of a DOP853 cost, measured)
    z = 1.0 - 2.0 / (std::exp(2.0 * a) + 1.0);
  } else {
    const double t = std::expm1(-2.0 * a);
    z = -t / (t + 2.0);
  }
  return std::copysign(z, x);
}
// For |a| <= pi/4, where the rope angles of a working crane are, sin and cos of a double
// are their Taylor polynomials to degree 17 and 16 (truncation below 1e-19), evaluated in
// Estrin's scheme, and cos with 1 - a^2/2 compensated as fdlibm's kernel does. Against
// long double sinl/cosl on 20M random angles the error is below 0.83 ulp (glibc's own bound
// is 1 ulp) and 98% of the values equal glibc's bit for bit; it takes about 30 instructions
// where glibc's sincos, with its range reduction and dispatch, takes about 98, and the two
// calls were a quarter of F's instructions (callgrind). Larger angles go to the library.
inline void sinCosSmall(double a, double& s, double& c) {
  const double z = a * a, z2 = z * z, z4 = z2 * z2;
  constexpr double s3 = -1.0 / 6, s5 = 1.0 / 120, s7 = -1.0 / 5040, s9 = 1.0 / 362880,
                   s11 = -1.0 / 39916800, s13 = 1.0 / 6227020800.0, s15 = -1.0 / 1307674368000.0,
                   s17 = 1.0 / 355687428096000.0;
  constexpr double c4 = 1.0 / 24, c6 = -1.0 / 720, c8 = 1.0 / 40320, c10 = -1.0 / 3628800,
                   c12 = 1.0 / 479001600, c14 = -1.0 / 87178291200.0, c16 = 1.0 / 20922789888000.0;
  const double ps =
      (s3 + z * s5) + z2 * (s7 + z * s9) + z4 * ((s11 + z * s13) + z2 * (s15 + z * s17));
  s = a + (a * z) * ps;
  const double pc = (c4 + z * c6) + z2 * (c8 + z * c10) + z4 * (c12 + z * c14 + z2 * c16);
  const double hz = 0.5 * z, w = 1.0 - hz;
  c = w + (((1.0 - w) - hz) + z2 * pc);
}
inline void sinCos(const double& a, double& s, double& c) {
  if (std::abs(a) <= 0.7853981633974483) {
    sinCosSmall(a, s, c);
    return;
  }
#if defined(__GNUC__) && !defined(__APPLE__)
  __builtin_sincos(a, &s, &c);
#else
  s = std::sin(a);
  c = std::cos(a);
#endif
}
#if defined(__GNUC__) && !defined(__APPLE__)
inline void sinCos(const float& a, float& s, float& c) {
  __builtin_sincosf(a, &s, &c);
}
#endif
}  // namespace detail

}  // namespace crane3d
