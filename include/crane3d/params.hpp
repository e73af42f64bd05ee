// crane3d: physical parameters of the crane, its friction and (optionally) its actuators.
//
// Defaults describe the laboratory 3D crane used throughout the project. Every field
// has its unit next to it; the seed's symbol is given where the seed has one.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <string>

#include "crane3d/errors.hpp"

namespace crane3d {

constexpr int kNx = 8;   // state size, eq. (31)
constexpr int kNu = 2;   // control size, eq. (31)
constexpr int kNp = 16;  // identified parameters, see ParamIndex

// The resistance b(v) of eq. (1) along one axis (added to the input force, so it
// opposes motion). A friction law is a replaceable part: pick one per model.
//   none:             b(v) = 0
//   viscous:          b(v) = -c v
//   coulomb_viscous:  b(v) = -(c v + fc tanh(v / v_eps))   (Coulomb smoothed over v_eps)
enum class FrictionKind : int { none = 0, viscous = 1, coulomb_viscous = 2 };

// Order of the parameter vector used by df_dp. Actuator entries are only active when
// ParamsTpl::actuator is true (otherwise their columns of df_dp are zero).
enum ParamIndex : int {
  kMCart = 0,
  kMBridge,
  kMLoad,
  kRopeLength,
  kCx,
  kCy,
  kFcx,
  kFcy,
  kGainX,
  kGainY,
  kEmfX,
  kEmfY,
  kInertiaX,
  kInertiaY,
  kRotorFcX,
  kRotorFcY,
};

inline const std::array<const char*, kNp>& paramNames() {
  static const std::array<const char*, kNp> names{
      {"m_cart", "m_bridge", "m_load", "rope_length", "c_x", "c_y", "fc_x", "fc_y", "gain_x",
       "gain_y", "emf_x", "emf_y", "inertia_x", "inertia_y", "rotor_fc_x", "rotor_fc_y"}};
  return names;
}

// The plain value of a scalar (double, float, or an automatic-differentiation scalar).
inline double valueOf(double x) {
  return x;
}
inline double valueOf(float x) {
  return static_cast<double>(x);
}
inline double valueOf(long double x) {
  return static_cast<double>(x);
}
template <class T>
double valueOf(const T& x) {
  return static_cast<double>(x.value());
}

template <typename Scalar>
struct ParamsTpl {
  // --- mechanics (seed eqs. 1-18) ---
  Scalar m_cart = Scalar(1.155);     // [kg]   m_C: cart (trolley), moves along y and x
  Scalar m_bridge = Scalar(2.2);     // [kg]   m_F: bridge, moves along x only
  Scalar m_load = Scalar(1.0);       // [kg]   m: payload
  Scalar rope_length = Scalar(0.5);  // [m]    l: constant rope length
  Scalar g = Scalar(9.81);           // [m/s^2]

  // --- resistance b_x(xdot_M), b_y(ydot_M) of eq. (1) ---
  FrictionKind friction = FrictionKind::coulomb_viscous;
  Scalar c_x = Scalar(100.0);   // [N s/m] viscous coefficient, x (bridge + cart)
  Scalar c_y = Scalar(82.0);    // [N s/m] viscous coefficient, y (cart)
  Scalar fc_x = Scalar(5.0);    // [N]     Coulomb level, x
  Scalar fc_y = Scalar(7.5);    // [N]     Coulomb level, y
  Scalar v_eps = Scalar(0.01);  // [m/s]   smoothing speed of tanh(v / v_eps)

  // --- actuator model (seed, last section), off by default ---
  // With actuator = true the controls u are normalised motor signals (dimensionless,
  // typically in [-1, 1]) instead of forces. Per axis a DC motor driven through a
  // pulley gives the force
  //     u_force = gain * s - emf * v - rotor_fc * tanh(v / v_eps)
  // (armature inductance neglected: its time constant is far below the pendulum's),
  // and its rotor's inertia, reflected through the pulley (J / r^2), adds to the moving
  // mass: C1 = m_cart + m_bridge + inertia_x, C2 = m_cart + inertia_y in eq. (18).
  // The defaults are order-of-magnitude values for a laboratory crane, not identified
  // data: identify them (df_dp has their columns) before relying on them.
  bool actuator = false;
  Scalar gain_x = Scalar(40.0);     // [N]     stall force at signal 1, x
  Scalar gain_y = Scalar(25.0);     // [N]     stall force at signal 1, y
  Scalar emf_x = Scalar(20.0);      // [N s/m] back-EMF damping, x
  Scalar emf_y = Scalar(15.0);      // [N s/m] back-EMF damping, y
  Scalar inertia_x = Scalar(0.6);   // [kg]    reflected rotor inertia, x
  Scalar inertia_y = Scalar(0.3);   // [kg]    reflected rotor inertia, y
  Scalar rotor_fc_x = Scalar(1.0);  // [N]     rotor (brush, bearing) Coulomb friction, x
  Scalar rotor_fc_y = Scalar(0.8);  // [N]     rotor Coulomb friction, y

  // The identified parameters in ParamIndex order.
  Eigen::Matrix<Scalar, kNp, 1> vector() const {
    Eigen::Matrix<Scalar, kNp, 1> p;
    p << m_cart, m_bridge, m_load, rope_length, c_x, c_y, fc_x, fc_y, gain_x, gain_y, emf_x, emf_y,
        inertia_x, inertia_y, rotor_fc_x, rotor_fc_y;
    return p;
  }

  template <class Derived>
  void setVector(const Eigen::MatrixBase<Derived>& p) {
    static_assert(Derived::SizeAtCompileTime == kNp, "parameter vector must have kNp entries");
    Scalar* fields[kNp] = {&m_cart,    &m_bridge,  &m_load,     &rope_length, &c_x,   &c_y,
                           &fc_x,      &fc_y,      &gain_x,     &gain_y,      &emf_x, &emf_y,
                           &inertia_x, &inertia_y, &rotor_fc_x, &rotor_fc_y};
    for (int i = 0; i < kNp; ++i) *fields[i] = p[i];
  }

  template <typename NewScalar>
  ParamsTpl<NewScalar> cast() const {
    ParamsTpl<NewScalar> o;
    o.m_cart = NewScalar(m_cart);
    o.m_bridge = NewScalar(m_bridge);
    o.m_load = NewScalar(m_load);
    o.rope_length = NewScalar(rope_length);
    o.g = NewScalar(g);
    o.friction = friction;
    o.c_x = NewScalar(c_x);
    o.c_y = NewScalar(c_y);
    o.fc_x = NewScalar(fc_x);
    o.fc_y = NewScalar(fc_y);
    o.v_eps = NewScalar(v_eps);
    o.actuator = actuator;
    o.gain_x = NewScalar(gain_x);
    o.gain_y = NewScalar(gain_y);
    o.emf_x = NewScalar(emf_x);
    o.emf_y = NewScalar(emf_y);
    o.inertia_x = NewScalar(inertia_x);
    o.inertia_y = NewScalar(inertia_y);
    o.rotor_fc_x = NewScalar(rotor_fc_x);
    o.rotor_fc_y = NewScalar(rotor_fc_y);
    return o;
  }
};

using Params = ParamsTpl<double>;

// Throws ParameterError naming the first invalid field. Only the fields that the chosen
// friction law and actuator setting use are constrained beyond being finite.
template <typename Scalar>
void validateParams(const ParamsTpl<Scalar>& p) {
  auto need = [](const char* name, const Scalar& v, bool ok, const char* requirement) {
    const double x = valueOf(v);
    if (!std::isfinite(x)) throw ParameterError(name, x, "must be finite");
    if (!ok) throw ParameterError(name, x, requirement);
  };
  auto positive = [&](const char* name, const Scalar& v) {
    need(name, v, valueOf(v) > 0.0, "must be > 0");
  };
  auto nonnegative = [&](const char* name, const Scalar& v) {
    need(name, v, valueOf(v) >= 0.0, "must be >= 0");
  };
  positive("m_cart", p.m_cart);
  positive("m_bridge", p.m_bridge);
  positive("m_load", p.m_load);
  positive("rope_length", p.rope_length);
  positive("g", p.g);
  const int kind = static_cast<int>(p.friction);
  if (kind < 0 || kind > 2)
    throw ParameterError("friction", kind, "must be none, viscous or coulomb_viscous");
  nonnegative("c_x", p.c_x);
  nonnegative("c_y", p.c_y);
  nonnegative("fc_x", p.fc_x);
  nonnegative("fc_y", p.fc_y);
  positive("v_eps", p.v_eps);
  positive("gain_x", p.gain_x);
  positive("gain_y", p.gain_y);
  nonnegative("emf_x", p.emf_x);
  nonnegative("emf_y", p.emf_y);
  nonnegative("inertia_x", p.inertia_x);
  nonnegative("inertia_y", p.inertia_y);
  nonnegative("rotor_fc_x", p.rotor_fc_x);
  nonnegative("rotor_fc_y", p.rotor_fc_y);
}

}  // namespace crane3d
