// Shared helpers for the tests: parameter sets, a sampler of in-domain states, automatic
// differentiation and central differences, and an independent transcription of the
// seed's auxiliaries (34) used to judge the model from outside.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <string>
#include <unsupported/Eigen/AutoDiff>
#include <vector>

#include "crane3d/crane3d.hpp"
#include "crane3d/sim/types.hpp"

namespace testing {

using crane3d::CraneData;
using crane3d::CraneModel;
using crane3d::Params;
using Vec8 = Eigen::Matrix<double, 8, 1>;
using Vec2 = Eigen::Matrix<double, 2, 1>;
using Mat8 = Eigen::Matrix<double, 8, 8>;

struct NamedParams {
  std::string name;
  Params p;
  double max_angle;  // sampling range of |alpha| [rad]
};

// The parameter sets the issue names, plus one per friction law and the actuator.
inline std::vector<NamedParams> parameterSets() {
  std::vector<NamedParams> sets;
  sets.push_back({"lab", Params{}, 1.2});
  Params nofric;
  nofric.friction = crane3d::FrictionKind::none;
  sets.push_back({"frictionless", nofric, 1.2});
  Params visc;
  visc.friction = crane3d::FrictionKind::viscous;
  sets.push_back({"viscous", visc, 1.2});
  Params heavy;
  heavy.m_load = 2.0 * heavy.m_cart;
  sets.push_back({"heavy payload", heavy, 1.2});
  Params rope;
  rope.rope_length = 2.0;
  sets.push_back({"rope 2 m", rope, 1.2});
  Params act;
  act.actuator = true;
  sets.push_back({"actuator", act, 1.2});
  return sets;
}

struct Sample {
  Vec8 x;
  Vec2 u;
};

// Uniform draws of angles, velocities and controls; states outside the model's domain
// (judged by the model's own check, which is tested separately) are redrawn.
class Sampler {
 public:
  explicit Sampler(unsigned seed, double max_angle = 1.2) : rng_(seed), max_angle_(max_angle) {}

  Sample draw(const CraneModel& model) {
    CraneData d;
    for (;;) {
      Sample s;
      s.x << uni(-2, 2), uni(-2, 2), uni(-max_angle_, max_angle_), uni(-max_angle_, max_angle_),
          uni(-1.5, 1.5), uni(-1.5, 1.5), uni(-4, 4), uni(-4, 4);
      const double umax = model.params().actuator ? 1.2 : 40.0;
      s.u << uni(-umax, umax), uni(-umax, umax);
      const double ss = std::pow(std::sin(s.x[2]), 2) + std::pow(std::sin(s.x[3]), 2);
      if (ss > 0.97) continue;  // keep T = cos(alpha) away from 0
      if (model.tryCalc(d, s.x, s.u).ok()) return s;
    }
  }
  double uni(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }

 private:
  std::mt19937_64 rng_;
  double max_angle_;
};

// ---- automatic differentiation through the same templated F ------------------------
constexpr int kNxu = 10;
using AD = Eigen::AutoDiffScalar<Eigen::Matrix<double, kNxu, 1>>;
using ADp = Eigen::AutoDiffScalar<Eigen::Matrix<double, crane3d::kNp, 1>>;

struct AdJacobians {
  Vec8 f;
  Mat8 df_dx;
  Eigen::Matrix<double, 8, 2> df_du;
};

inline AdJacobians adJacobians(const Params& p, const Vec8& x, const Vec2& u) {
  const crane3d::CraneModelTpl<AD> model(p.cast<AD>());
  crane3d::CraneDataTpl<AD> d;
  Eigen::Matrix<AD, 8, 1> xa;
  Eigen::Matrix<AD, 2, 1> ua;
  for (int i = 0; i < 8; ++i) xa[i] = AD(x[i], kNxu, i);
  for (int i = 0; i < 2; ++i) ua[i] = AD(u[i], kNxu, 8 + i);
  model.calc(d, xa, ua);
  AdJacobians out;
  for (int i = 0; i < 8; ++i) {
    out.f[i] = d.f[i].value();
    for (int j = 0; j < 8; ++j) out.df_dx(i, j) = d.f[i].derivatives()[j];
    for (int j = 0; j < 2; ++j) out.df_du(i, j) = d.f[i].derivatives()[8 + j];
  }
  return out;
}

inline Eigen::Matrix<double, 8, crane3d::kNp> adParamJacobian(const Params& p, const Vec8& x,
                                                              const Vec2& u) {
  crane3d::ParamsTpl<ADp> pa = p.cast<ADp>();
  Eigen::Matrix<ADp, crane3d::kNp, 1> pv = pa.vector();
  for (int i = 0; i < crane3d::kNp; ++i) pv[i] = ADp(pv[i].value(), crane3d::kNp, i);
  pa.setVector(pv);
  const crane3d::CraneModelTpl<ADp> model(pa);
  crane3d::CraneDataTpl<ADp> d;
  model.calc(d, x.cast<ADp>(), u.cast<ADp>());
  Eigen::Matrix<double, 8, crane3d::kNp> J;
  for (int i = 0; i < 8; ++i) J.row(i) = d.f[i].derivatives().transpose();
  return J;
}

// ---- central differences -----------------------------------------------------------
// Step h_j = step * max(1, |z_j|); truncation error O(h^2 f''') and rounding O(eps/h)
// balance near step = 1e-5 to 1e-6 for these O(1)-O(100) functions.
template <class Fun>
Eigen::MatrixXd centralJacobian(Fun&& fun, const Eigen::VectorXd& z, double step = 1e-6) {
  const Eigen::VectorXd f0 = fun(z);
  Eigen::MatrixXd J(f0.size(), z.size());
  for (int j = 0; j < z.size(); ++j) {
    const double h = step * std::max(1.0, std::abs(z[j]));
    Eigen::VectorXd zp = z, zm = z;
    zp[j] += h;
    zm[j] -= h;
    J.col(j) = (fun(zp) - fun(zm)) / (2 * h);
  }
  return J;
}

inline Vec8 evalF(const CraneModel& model, const Vec8& x, const Vec2& u) {
  CraneData d;
  model.calc(d, x, u);
  return d.f;
}

// Largest |a - b| relative to max(|b|_max, floor), so entries that are 0 in one and tiny in
// the other are judged against the matrix's own scale.
inline double relErr(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double floor = 1.0) {
  const double scale = std::max(b.cwiseAbs().maxCoeff(), floor);
  return (a - b).cwiseAbs().maxCoeff() / scale;
}

// ---- an independent transcription of (34), written from the seed, not from the code --
struct Aux {
  double A1, A2, B1, B2, C1, C2, S, T;
};

inline double frictionRef(const Params& p, double v, double c, double fc) {
  switch (p.friction) {
    case crane3d::FrictionKind::none:
      return 0.0;
    case crane3d::FrictionKind::viscous:
      return -c * v;
    case crane3d::FrictionKind::coulomb_viscous:
      return -(c * v + fc * std::tanh(v / p.v_eps));
  }
  return 0.0;
}

inline Aux auxRef(const Params& p, const Vec8& x, const Vec2& u) {
  Aux a{};
  const double sx = std::sin(x[2]), sy = std::sin(x[3]);
  a.S = std::sqrt(sx * sx + sy * sy);
  a.T = std::sqrt(1 - sx * sx - sy * sy);
  double fx = u[0] + frictionRef(p, x[4], p.c_x, p.fc_x);
  double fy = u[1] + frictionRef(p, x[5], p.c_y, p.fc_y);
  a.C1 = p.m_cart + p.m_bridge;
  a.C2 = p.m_cart;
  if (p.actuator) {  // params.hpp: u_force = gain s - emf v - rotor_fc tanh(v / v_eps)
    fx += (p.gain_x - 1) * u[0] - p.emf_x * x[4] - p.rotor_fc_x * std::tanh(x[4] / p.v_eps);
    fy += (p.gain_y - 1) * u[1] - p.emf_y * x[5] - p.rotor_fc_y * std::tanh(x[5] / p.v_eps);
    a.C1 += p.inertia_x;
    a.C2 += p.inertia_y;
  }
  const double mg = p.m_load * p.g;
  a.A1 = fx + mg * sx * a.T;
  a.A2 = fy + mg * sy * a.T;
  a.B1 = p.m_load * sx * a.S;
  a.B2 = p.m_load * sy * a.S;
  return a;
}

// Fixed steps h: tolerances so loose that no step is rejected, h_max = h_init = h and no
// shrink at the interval starts, no stability bound. The steps are then independent of the
// inputs (frozen).
inline crane3d::SolverOptions fixedSteps(crane3d::Method m, double h) {
  crane3d::SolverOptions o;
  o.method = m;
  o.rtol = 1e6;
  o.atol = 1e6;
  o.h_init = h;
  o.h_max = h;
  o.restart_factor = 1.0;
  o.horizontal_margin = 0.0;
  o.stability_bound = 0.0;
  return o;
}

}  // namespace testing
