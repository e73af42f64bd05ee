// crane3d: physical parameters of the crane, its friction and (optionally) its actuators.
//
// Defaults describe the laboratory 3D crane used throughout the project. Every field
// has its unit next to it; the seed's symbol is given where the seed has one.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstring>
#include <string>

#include "crane3d/model/errors.hpp"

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

// How a field is constrained beyond being finite.
enum class Constraint : int { positive, nonnegative };

// What visitFields tells about a field: its name (as in C++, Python and the docs), unit,
// the seed's symbol (or ""), a one-line meaning, its constraint, and its column in df_dp
// (ParamIndex, or -1 for the fields that are not identified).
struct FieldInfo {
  const char* name;
  const char* unit;
  const char* symbol;
  const char* doc;
  Constraint constraint;
  int index;
};

template <class P, class V>
void visitFields(P& p, V&& v);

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

  // The identified parameters in ParamIndex order (the fields visitFields gives an index).
  Eigen::Matrix<Scalar, kNp, 1> vector() const {
    Eigen::Matrix<Scalar, kNp, 1> p;
    visitFields(*this, [&p](const FieldInfo& f, const Scalar& v) {
      if (f.index >= 0) p[f.index] = v;
    });
    return p;
  }

  template <class Derived>
  void setVector(const Eigen::MatrixBase<Derived>& p) {
    static_assert(Derived::SizeAtCompileTime == kNp, "parameter vector must have kNp entries");
    visitFields(*this, [&p](const FieldInfo& f, Scalar& v) {
      if (f.index >= 0) v = p[f.index];
    });
  }

  template <typename NewScalar>
  ParamsTpl<NewScalar> cast() const {
    ParamsTpl<NewScalar> o;
    o.friction = friction;
    o.actuator = actuator;
    visitFields(o, [this](const FieldInfo& f, NewScalar& v) { v = NewScalar(field(f.name)); });
    return o;
  }

  // The value of the real field called name (the caller guarantees it exists).
  const Scalar& field(const char* name) const {
    const Scalar* found = nullptr;
    visitFields(*this, [&](const FieldInfo& f, const Scalar& v) {
      if (!found && std::strcmp(f.name, name) == 0) found = &v;
    });
    return *found;
  }

  // Sets the real field called name; false (and no change) if there is none.
  bool setField(const char* name, const Scalar& value) {
    bool found = false;
    visitFields(*this, [&](const FieldInfo& f, Scalar& v) {
      if (!found && std::strcmp(f.name, name) == 0) {
        v = value;
        found = true;
      }
    });
    return found;
  }

  // Exact equality of every field, settings included (NaN never compares equal).
  bool operator==(const ParamsTpl& o) const {
    bool same = friction == o.friction && actuator == o.actuator;
    visitFields(*this,
                [&](const FieldInfo& f, const Scalar& v) { same = same && v == o.field(f.name); });
    return same;
  }
  bool operator!=(const ParamsTpl& o) const { return !(*this == o); }
};

using Params = ParamsTpl<double>;

// One entry per real-valued field, in declaration order: the single description from
// which validation, equality, cast, vector()/setVector(), the Python properties, the stubs
// and the parameter table of docs/model.md are all produced. The visitor is called as
// v(const FieldInfo&, member) with the member as const or mutable as p is.
template <class P, class V>
void visitFields(P& p, V&& v) {
  using C = Constraint;
  v(FieldInfo{"m_cart", "kg", "m_C", "cart (trolley), moves along x and y", C::positive, kMCart},
    p.m_cart);
  v(FieldInfo{"m_bridge", "kg", "m_F", "bridge, moves along x", C::positive, kMBridge}, p.m_bridge);
  v(FieldInfo{"m_load", "kg", "m", "payload", C::positive, kMLoad}, p.m_load);
  v(FieldInfo{"rope_length", "m", "l", "rope length", C::positive, kRopeLength}, p.rope_length);
  v(FieldInfo{"g", "m/s^2", "g", "gravity", C::positive, -1}, p.g);
  v(FieldInfo{"c_x", "N s/m", "", "viscous friction coefficient, x", C::nonnegative, kCx}, p.c_x);
  v(FieldInfo{"c_y", "N s/m", "", "viscous friction coefficient, y", C::nonnegative, kCy}, p.c_y);
  v(FieldInfo{"fc_x", "N", "", "Coulomb friction level, x", C::nonnegative, kFcx}, p.fc_x);
  v(FieldInfo{"fc_y", "N", "", "Coulomb friction level, y", C::nonnegative, kFcy}, p.fc_y);
  v(FieldInfo{"v_eps", "m/s", "", "Coulomb smoothing speed of tanh(v / v_eps)", C::positive, -1},
    p.v_eps);
  v(FieldInfo{"gain_x", "N", "", "actuator stall force at signal 1, x", C::positive, kGainX},
    p.gain_x);
  v(FieldInfo{"gain_y", "N", "", "actuator stall force at signal 1, y", C::positive, kGainY},
    p.gain_y);
  v(FieldInfo{"emf_x", "N s/m", "", "actuator back-EMF damping, x", C::nonnegative, kEmfX},
    p.emf_x);
  v(FieldInfo{"emf_y", "N s/m", "", "actuator back-EMF damping, y", C::nonnegative, kEmfY},
    p.emf_y);
  v(FieldInfo{"inertia_x", "kg", "", "reflected rotor inertia J / r^2, x", C::nonnegative,
              kInertiaX},
    p.inertia_x);
  v(FieldInfo{"inertia_y", "kg", "", "reflected rotor inertia J / r^2, y", C::nonnegative,
              kInertiaY},
    p.inertia_y);
  v(FieldInfo{"rotor_fc_x", "N", "", "rotor Coulomb friction, x", C::nonnegative, kRotorFcX},
    p.rotor_fc_x);
  v(FieldInfo{"rotor_fc_y", "N", "", "rotor Coulomb friction, y", C::nonnegative, kRotorFcY},
    p.rotor_fc_y);
}

// The identified parameters in ParamIndex order: the columns of df_dp.
inline const std::array<const char*, kNp>& paramNames() {
  static const std::array<const char*, kNp> names = [] {
    std::array<const char*, kNp> n{};
    const Params p;
    visitFields(p, [&n](const FieldInfo& f, const double&) {
      if (f.index >= 0) n[static_cast<std::size_t>(f.index)] = f.name;
    });
    return n;
  }();
  return names;
}

inline const char* frictionName(FrictionKind k) noexcept {
  switch (k) {
    case FrictionKind::none:
      return "none";
    case FrictionKind::viscous:
      return "viscous";
    case FrictionKind::coulomb_viscous:
      return "coulomb_viscous";
  }
  return "unknown";
}

// Throws ParameterError for anything but the three names of frictionName.
inline FrictionKind frictionFromName(const std::string& s) {
  for (FrictionKind k : {FrictionKind::none, FrictionKind::viscous, FrictionKind::coulomb_viscous})
    if (s == frictionName(k)) return k;
  throw ParameterError("friction", std::nan(""),
                       "must be 'none', 'viscous' or 'coulomb_viscous', got '" + s + "'");
}

inline const char* constraintText(Constraint c) noexcept {
  return c == Constraint::positive ? "> 0" : ">= 0";
}

// Throws ParameterError if value violates f's constraint (every field must be finite).
inline void checkField(const FieldInfo& f, double value) {
  if (!std::isfinite(value)) throw ParameterError(f.name, value, "must be finite");
  const bool ok = f.constraint == Constraint::positive ? value > 0.0 : value >= 0.0;
  if (!ok)
    throw ParameterError(f.name, value, std::string("must be ") + constraintText(f.constraint));
}

// Throws ParameterError naming the first invalid field. Every field is constrained, also
// those the chosen friction law or actuator setting leaves unused, so switching a setting
// never exposes an invalid value.
template <typename Scalar>
void validateParams(const ParamsTpl<Scalar>& p) {
  const int kind = static_cast<int>(p.friction);
  if (kind < 0 || kind > 2)
    throw ParameterError("friction", kind, "must be none, viscous or coulomb_viscous");
  visitFields(p, [](const FieldInfo& f, const Scalar& v) { checkField(f, valueOf(v)); });
}

}  // namespace crane3d
