// Fuzz target over the model's checked entry points, the sensors and the integrators.
//
// Invariants: no crash, no sanitizer report, only the documented exceptions
// (ParameterError, DomainError, SolverError, std::invalid_argument), and every output of a
// call that succeeded is finite. A violation aborts with the offending input described on
// stdout, so both libFuzzer and the seeded driver stop at it.
//
// Built as a libFuzzer target (clang, -fsanitize=fuzzer) it defines only
// LLVMFuzzerTestOneInput. Otherwise CRANE3D_FUZZ_DRIVER adds a main() that feeds it
// random inputs from a fixed-seed std::mt19937_64:
//   crane3d_fuzz MODEL_INPUTS INTEGRATIONS [SEED]
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <vector>

#include "crane3d/cvodes.hpp"
#include "crane3d/identification/measurements.hpp"
#include "crane3d/model/crane.hpp"
#include "crane3d/model/sensors.hpp"
#include "crane3d/sim/cost.hpp"
#include "crane3d/sim/ensemble.hpp"

namespace {

using crane3d::Control;
using crane3d::CraneData;
using crane3d::CraneModel;
using crane3d::DomainError;
using crane3d::ParameterError;
using crane3d::Params;
using crane3d::SolverError;
using crane3d::State;

// Reads the fuzzer's bytes as choices and numbers; past the end it yields zeros, so every
// input, however short, describes a complete case.
class Input {
 public:
  Input(const std::uint8_t* data, std::size_t size) : p_(data), end_(data + size) {}

  std::uint8_t byte() { return p_ < end_ ? *p_++ : 0; }
  std::uint32_t u32() {
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v = (v << 8) | byte();
    return v;
  }
  double unit() { return u32() / 4294967296.0; }  // [0, 1)
  double raw() {
    std::uint64_t bits = 0;
    for (int i = 0; i < 8; ++i) bits = (bits << 8) | byte();
    double v;
    std::memcpy(&v, &bits, sizeof v);
    return v;
  }

  // Any double, weighted towards the values that break numerical code.
  double adversarial() {
    static const double special[] = {0.0,
                                     -0.0,
                                     1.0,
                                     -1.0,
                                     std::numeric_limits<double>::quiet_NaN(),
                                     std::numeric_limits<double>::infinity(),
                                     -std::numeric_limits<double>::infinity(),
                                     std::numeric_limits<double>::max(),
                                     -std::numeric_limits<double>::max(),
                                     std::numeric_limits<double>::min(),
                                     std::numeric_limits<double>::denorm_min(),
                                     -std::numeric_limits<double>::denorm_min(),
                                     std::numeric_limits<double>::epsilon(),
                                     1e-300,
                                     1e300,
                                     1e150,
                                     -1e150,
                                     1e20,
                                     -1e20};
    const std::uint8_t k = byte();
    if (k < 64) return special[k % (sizeof special / sizeof special[0])];
    if (k < 96) return raw();
    if (k < 128) return (unit() * 2.0 - 1.0) * std::pow(10.0, unit() * 40.0 - 20.0);
    return (unit() * 2.0 - 1.0) * 10.0;
  }

  // A rope angle: mostly near the edges of the domain, |a| -> pi/2 and the rope-horizontal
  // boundary sin^2 ax + sin^2 ay = 1.
  void angles(double& ax, double& ay) {
    const double half_pi = 1.5707963267948966;
    const std::uint8_t k = byte();
    const double eps = std::pow(10.0, -unit() * 17.0);
    switch (k % 8) {
      case 0:  // near pi/2 on one axis
        ax = (byte() & 1 ? 1 : -1) * (half_pi - eps);
        ay = (unit() * 2 - 1) * 0.1;
        break;
      case 1:
        ax = (unit() * 2 - 1) * 0.1;
        ay = (byte() & 1 ? 1 : -1) * (half_pi - eps);
        break;
      case 2:
      case 3: {  // on, just inside or just outside sin^2 ax + sin^2 ay = 1
        const double s = std::sin(unit() * half_pi);
        const double sy = std::sqrt(std::max(0.0, 1.0 - s * s));
        const double nudge = (k % 8 == 2 ? -1.0 : 1.0) * eps;
        ax = (byte() & 1 ? 1 : -1) * std::asin(std::min(1.0, std::max(-1.0, s)));
        ay = (byte() & 1 ? 1 : -1) * std::asin(std::min(1.0, sy)) + nudge;
        break;
      }
      case 4:
        ax = adversarial();
        ay = adversarial();
        break;
      default:  // inside, anywhere
        ax = (unit() * 2 - 1) * half_pi;
        ay = (unit() * 2 - 1) * half_pi;
    }
  }

  // A parameter value: the default, extreme but valid, or (rarely) invalid.
  double param(double dflt, bool may_be_zero) {
    const std::uint8_t k = byte();
    if (k < 128) return dflt;
    if (k < 192) return dflt * std::pow(10.0, unit() * 8.0 - 4.0);
    switch (k % 8) {
      case 0:
        return std::numeric_limits<double>::denorm_min();
      case 1:
        return 1e-300;
      case 2:
        return 1e300;
      case 3:
        return std::numeric_limits<double>::max();
      case 4:
        return may_be_zero ? 0.0 : std::numeric_limits<double>::min();
      case 5:
        return adversarial();  // often invalid: the constructor must refuse it
      default:
        return dflt * std::pow(10.0, unit() * 40.0 - 20.0);
    }
  }

  bool empty() const { return p_ >= end_; }

 private:
  const std::uint8_t* p_;
  const std::uint8_t* end_;
};

// What the pass saw, for the summary line.
struct Stats {
  long model_ok = 0, df_dp_overflow = 0, integ_ok = 0, integ_rejected = 0, integ_failed = 0;
} g_stats;

// The case being run, printed with a violation.
struct Case {
  Params p;
  State x = State::Zero();
  Control u = Control::Zero();
} g_case;

[[noreturn]] void violation(const char* what, const char* where) {
  std::printf("crane3d_fuzz: invariant violated: %s in %s\n", what, where);
  const Params& p = g_case.p;
  std::printf("  x = [%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g], u = [%.17g %.17g]\n",
              g_case.x[0], g_case.x[1], g_case.x[2], g_case.x[3], g_case.x[4], g_case.x[5],
              g_case.x[6], g_case.x[7], g_case.u[0], g_case.u[1]);
  std::printf("  params: friction %d, actuator %d\n", static_cast<int>(p.friction),
              p.actuator ? 1 : 0);
  for (int i = 0; i < crane3d::kNp; ++i)
    std::printf("    %s = %.17g\n", crane3d::paramNames()[i], p.vector()[i]);
  std::printf("    g = %.17g, v_eps = %.17g\n", p.g, p.v_eps);
  std::fflush(stdout);
  std::abort();
}

template <class M>
void requireFinite(const Eigen::MatrixBase<M>& m, const char* where) {
  if (!m.allFinite()) violation("non-finite output of a successful call", where);
}
void requireFinite(double v, const char* where) {
  if (!std::isfinite(v)) violation("non-finite output of a successful call", where);
}

Params makeParams(Input& in) {
  Params p;
  p.m_cart = in.param(p.m_cart, false);
  p.m_bridge = in.param(p.m_bridge, false);
  p.m_load = in.param(p.m_load, false);
  p.rope_length = in.param(p.rope_length, false);
  p.g = in.param(p.g, false);
  p.c_x = in.param(p.c_x, true);
  p.c_y = in.param(p.c_y, true);
  p.fc_x = in.param(p.fc_x, true);
  p.fc_y = in.param(p.fc_y, true);
  p.v_eps = in.param(p.v_eps, false);
  p.gain_x = in.param(p.gain_x, false);
  p.gain_y = in.param(p.gain_y, false);
  p.emf_x = in.param(p.emf_x, true);
  p.emf_y = in.param(p.emf_y, true);
  p.inertia_x = in.param(p.inertia_x, true);
  p.inertia_y = in.param(p.inertia_y, true);
  p.rotor_fc_x = in.param(p.rotor_fc_x, true);
  p.rotor_fc_y = in.param(p.rotor_fc_y, true);
  const std::uint8_t f = in.byte();
  // Out-of-range enum values too: validateParams must reject them.
  p.friction = static_cast<crane3d::FrictionKind>(f < 250 ? f % 3 : int(f) - 253);
  p.actuator = in.byte() & 1;
  return p;
}

// One (params, x, u) case through every checked model entry point and the sensors.
void fuzzModel(Input& in) {
  const Params p = makeParams(in);
  State x;
  Control u;
  // Mostly ordinary numbers, so that most cases get past the first check.
  auto number = [&in]() { return in.byte() < 176 ? (in.unit() * 2 - 1) * 10.0 : in.adversarial(); };
  for (int i = 0; i < crane3d::kNx; ++i) x[i] = number();
  in.angles(x[2], x[3]);
  u[0] = number();
  u[1] = number();
  g_case = Case{p, x, u};

  // Sensors and payload position depend on the angles (and l) only.
  try {
    Eigen::Matrix2d J;
    const Eigen::Vector2d beta = crane3d::sensorFromState(x[2], x[3], &J);
    requireFinite(beta, "sensorFromState");
    requireFinite(J, "sensorFromState (Jacobian)");
    const Eigen::Vector2d alpha = crane3d::stateFromSensor(beta[0], beta[1], &J);
    requireFinite(alpha, "stateFromSensor (round trip)");
    requireFinite(J, "stateFromSensor (round trip, Jacobian)");
  } catch (const DomainError&) {
  }
  try {
    Eigen::Matrix2d J;
    const Eigen::Vector2d alpha = crane3d::stateFromSensor(x[2], x[3], &J);
    requireFinite(alpha, "stateFromSensor");
    requireFinite(J, "stateFromSensor (Jacobian)");
  } catch (const DomainError&) {
  }
  const double l = std::isfinite(p.rope_length) && p.rope_length > 0 ? p.rope_length : 0.5;
  try {
    Eigen::Matrix<double, 3, crane3d::kNx> J;
    const Eigen::Vector3d pos = crane3d::payloadPosition(x, l, &J);
    requireFinite(pos, "payloadPosition");
    requireFinite(J, "payloadPosition (Jacobian)");
  } catch (const DomainError&) {
  }

  CraneModel model;
  try {
    model.setParams(p);
  } catch (const ParameterError&) {
    return;
  }
  CraneData d;
  if (model.tryCalc(d, x, u)) {
    requireFinite(d.f, "tryCalc");
    model.calcDiffParams(d, x, u);
    // dF/dp can overflow where F does not; the checked form must then say so.
    CraneData dp;
    const crane3d::DomainStatus st = model.tryCalcDiffParams(dp, x, u);
    if (st) {
      requireFinite(dp.df_dp, "tryCalcDiffParams");
      requireFinite(d.df_dp, "calcDiffParams after a successful tryCalc");
    } else {
      ++g_stats.df_dp_overflow;
      if (st.condition != crane3d::DomainCondition::non_finite_result || d.df_dp.allFinite())
        violation("tryCalcDiffParams refused what tryCalc accepted, for no overflow",
                  "tryCalcDiffParams");
    }
  }
  CraneData d2;
  if (model.tryCalcDiff(d2, x, u)) {
    ++g_stats.model_ok;
    requireFinite(d2.f, "tryCalcDiff");
    requireFinite(d2.df_dx, "tryCalcDiff (df_dx)");
    requireFinite(d2.df_du, "tryCalcDiff (df_du)");
  }
  CraneData d3;
  try {
    model.calcChecked(d3, x, u);
    requireFinite(d3.f, "calcChecked");
  } catch (const DomainError&) {
  }
}

// One integration: simulate, evaluateCost or costGradient over a random grid with random
// controls and options, bad ones included. Kept small so a pass of 10^3 stays fast.
void fuzzIntegration(Input& in) {
  // Half the integrations on the lab crane: extreme parameters mostly fail the x0 check.
  const Params p = in.byte() < 128 ? Params() : makeParams(in);
  CraneModel model;
  try {
    model.setParams(p);
  } catch (const ParameterError&) {
    model.setParams(Params());
  }
  const int N = 1 + in.byte() % 6;
  const bool bad = in.byte() < 40;  // a share of cases with deliberately invalid input
  Eigen::VectorXd t(N + 1);
  t[0] = (in.unit() - 0.5) * 10.0;
  for (int k = 1; k <= N; ++k) t[k] = t[k - 1] + std::pow(10.0, in.unit() * 4.0 - 3.5);
  crane3d::RowMatrixX2 U(N, crane3d::kNu);
  const double scale = in.byte() < 200 ? 20.0 : 1e4;
  for (int k = 0; k < N; ++k)
    for (int j = 0; j < crane3d::kNu; ++j) U(k, j) = (in.unit() * 2 - 1) * scale;
  State x0 = State::Zero();
  x0[2] = (in.unit() * 2 - 1) * 0.5;
  x0[3] = (in.unit() * 2 - 1) * 0.5;
  x0[4] = (in.unit() * 2 - 1);
  // The cart positions do not enter F, so any finite value is a valid start; far out the
  // quadratic cost overflows.
  if (in.byte() < 16)
    x0[in.byte() & 1] = (in.byte() & 1 ? 1 : -1) * std::pow(10.0, in.unit() * 308);
  crane3d::SolverOptions o;
  o.method = static_cast<crane3d::Method>(in.byte() % 4);  // bdf, adams, dop853, dopri5
  o.restart_factor = 0.01 + 0.99 * in.unit();
  o.horizontal_margin = in.byte() < 200 ? 1e-6 : in.unit() * 0.5;
  // now and then a memory limit small enough to force the tape rebuild, or to be refused
  if (in.byte() < 20) o.memory_limit = std::pow(10.0, 2.0 + in.unit() * 6.0);
  o.rtol = std::pow(10.0, -3.0 - in.unit() * 7.0);
  o.atol = std::pow(10.0, -4.0 - in.unit() * 8.0);
  // Few steps: a hard case must end in CV_TOO_MUCH_WORK quickly, not run for seconds.
  o.max_steps = 200 + static_cast<long>(in.u32() % 3000);
  o.carry_step = in.byte() & 1;
  o.h_max = in.byte() < 200 ? 0.0 : in.unit();
  o.h_init = in.byte() < 200 ? 0.0 : in.unit() * 1e-3;
  o.checkpoint_steps = in.byte() % 3 == 0 ? 0 : in.byte() % 50;
  o.param_gradient = in.byte() & 1;
  o.fixed_kernels = in.byte() < 220;
  if (in.byte() < 30) {
    State a;
    for (int i = 0; i < crane3d::kNx; ++i) a[i] = std::pow(10.0, -6.0 - in.unit() * 6.0);
    o.atol_state = a;
  }
  Eigen::VectorXd t_eval(in.byte() % 5);
  for (Eigen::Index i = 0; i < t_eval.size(); ++i)
    t_eval[i] = t[0] + (t[N] - t[0]) * (static_cast<double>(i) + in.unit()) /
                           static_cast<double>(t_eval.size());
  if (bad) {
    switch (in.byte() % 13) {
      case 0:
        t[in.byte() % (N + 1)] = in.adversarial();
        break;
      case 1:
        U(in.byte() % N, in.byte() % 2) = in.adversarial();
        break;
      case 2:
        o.rtol = in.adversarial();
        break;
      case 3:
        o.atol = in.adversarial();
        break;
      case 4:
        o.max_steps = -static_cast<long>(in.byte());
        break;
      case 5:
        o.h_init = in.adversarial();
        break;
      case 6:
        o.h_max = in.adversarial();
        break;
      case 7:
        o.checkpoint_steps = -1 - in.byte();
        break;
      case 8:
        o.method = static_cast<crane3d::Method>(4 + in.byte());
        break;
      case 9:
        for (int i = 0; i < crane3d::kNx; ++i) x0[i] = in.adversarial();
        in.angles(x0[2], x0[3]);
        break;
      case 10:
        if (t_eval.size()) t_eval[in.byte() % t_eval.size()] = in.adversarial();
        break;
      case 11:
        if (in.byte() & 1)
          o.restart_factor = in.adversarial();
        else
          o.horizontal_margin = in.adversarial();
        break;
      default:
        if (N > 1) std::swap(t[0], t[N]);
    }
  }
  g_case = Case{p, x0, U.row(0).transpose()};
  Eigen::Matrix<double, crane3d::kNx, 1> q;
  for (int i = 0; i < crane3d::kNx; ++i) q[i] = in.unit() * 10.0;
  State ref = State::Zero();
  ref[0] = in.unit();
  const crane3d::QuadraticCost cost(
      q.asDiagonal().toDenseMatrix(), 1e-3 * Eigen::Matrix2d::Identity(),
      100.0 * Eigen::Matrix<double, crane3d::kNx, crane3d::kNx>::Identity(), ref);
  const int which = in.byte() % 7;
  try {
    if (which == 6) {
      // the fuzzed crane beside the lab crane, on threads: a failure is an entry, a result
      // is finite
      const CraneModel lab;
      const std::vector<const CraneModel*> ms = {&model, &lab};
      const crane3d::EnsembleJacobian r = crane3d::ensembleFinalJacobian(ms, x0, t, U, o);
      for (std::size_t i = 0; i < ms.size(); ++i)
        if (!r.failures[i]) {
          requireFinite(r.x_final.row(static_cast<Eigen::Index>(i)), "ensemble (x_final)");
          requireFinite(r.dx_dU[i], "ensemble (dx_dU)");
        }
    } else if (which >= 4) {
      // sampled measurements at the dense-output times (often unsorted, repeated or
      // outside the grid on purpose), some outputs, data with adversarial entries
      std::vector<crane3d::Output> outs;
      const int mask = 1 + in.byte() % 63;
      for (int j = 0; j < crane3d::kNumOutputs; ++j)
        if (mask & (1 << j)) outs.push_back(static_cast<crane3d::Output>(j));
      const auto m = static_cast<Eigen::Index>(outs.size());
      crane3d::RowMatrixXd y(t_eval.size(), m);
      for (Eigen::Index i = 0; i < y.size(); ++i)
        y.data()[i] = in.byte() % 16 == 0 ? in.adversarial() : in.unit() - 0.5;
      Eigen::VectorXd w = Eigen::VectorXd::Ones(m);
      if (m > 0 && in.byte() % 8 == 0) w[in.byte() % m] = in.adversarial();
      const crane3d::Measurements meas(t_eval, y, outs, w);
      if (which == 4) {
        crane3d::JacobianColumns cols;
        cols.x0 = in.byte() & 1;
        if (in.byte() & 1) cols.params = {in.byte() % crane3d::kNp};
        const crane3d::ResidualResult r =
            crane3d::measurementResiduals(model, x0, t, U, meas, o, in.byte() & 1, cols);
        requireFinite(r.r, "measurementResiduals (r)");
        requireFinite(r.dr_dx0, "measurementResiduals (dr_dx0)");
        requireFinite(r.dr_dp, "measurementResiduals (dr_dp)");
      } else {
        const crane3d::CostGradient r = crane3d::measurementCostGradient(model, x0, t, U, meas, o);
        requireFinite(r.J, "measurementCostGradient (J)");
        requireFinite(r.dJ_dU, "measurementCostGradient (dJ_dU)");
        requireFinite(r.dJ_dp, "measurementCostGradient (dJ_dp)");
      }
    } else if (which == 3) {
      // the discrete step over the first interval, with every sensitivity on request
      const auto sens = static_cast<crane3d::erk::StepSensitivity>(in.byte() % 3);
      const crane3d::erk::StepResult r =
          crane3d::step(model, x0, U.row(0).transpose(), t[1] - t[0], o, sens);
      requireFinite(r.x, "step (x)");
      requireFinite(r.dx_dx, "step (dx_dx)");
      requireFinite(r.dx_du, "step (dx_du)");
      requireFinite(r.dx_dp, "step (dx_dp)");
    } else if (which == 0) {
      const crane3d::Trajectory r = crane3d::simulate(model, x0, t, U, o, t_eval);
      requireFinite(r.x, "simulate (x)");
      requireFinite(r.x_eval, "simulate (x_eval)");
    } else if (which == 1) {
      const crane3d::CostResult r = crane3d::evaluateCost(model, x0, t, U, cost, o);
      requireFinite(r.J, "evaluateCost (J)");
      requireFinite(r.x, "evaluateCost (x)");
    } else {
      const crane3d::CostGradient r = crane3d::costGradient(model, x0, t, U, cost, o);
      requireFinite(r.J, "costGradient (J)");
      requireFinite(r.dJ_dU, "costGradient (dJ_dU)");
      requireFinite(r.dJ_dx0, "costGradient (dJ_dx0)");
      requireFinite(r.dJ_dp, "costGradient (dJ_dp)");
      requireFinite(r.x, "costGradient (x)");
    }
    ++g_stats.integ_ok;
  } catch (const std::invalid_argument&) {  // ParameterError is one too
    ++g_stats.integ_rejected;
  } catch (const DomainError&) {
    ++g_stats.integ_rejected;
  } catch (const SolverError&) {  // and IntegrationDomainError
    ++g_stats.integ_failed;
  } catch (const crane3d::MemoryLimitError&) {  // refused before integrating
    ++g_stats.integ_rejected;
  }
}

}  // namespace

// The first byte picks the kind of case: 1 in 64 is an integration, the rest the model.
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  Input in(data + 1, size - 1);
  if (data[0] % 64 == 0)
    fuzzIntegration(in);
  else
    fuzzModel(in);
  return 0;
}

#ifdef CRANE3D_FUZZ_DRIVER
#include <chrono>
#include <random>
#include <string>

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::printf("usage: %s MODEL_INPUTS INTEGRATIONS [SEED]\n", argv[0]);
    return 2;
  }
  const long n_model = std::stol(argv[1]);
  const long n_integ = std::stol(argv[2]);
  const unsigned long long seed = argc == 4 ? std::stoull(argv[3]) : 20261214ULL;
  std::mt19937_64 rng(seed);
  std::vector<std::uint8_t> buf(256);
  auto run = [&](long count, bool integration) {
    for (long i = 0; i < count; ++i) {
      for (std::size_t j = 0; j < buf.size(); j += 8) {
        const std::uint64_t r = rng();
        std::memcpy(buf.data() + j, &r, 8);
      }
      // The first byte picks the kind of case (see LLVMFuzzerTestOneInput); a random
      // length exercises the zeros past the end of short inputs.
      const std::uint8_t pick = static_cast<std::uint8_t>(rng() % 63 + 1);
      buf[0] = integration ? 0 : pick;
      const std::size_t size = 1 + rng() % (buf.size() - 1);
      LLVMFuzzerTestOneInput(buf.data(), size);
    }
  };
  const auto t0 = std::chrono::steady_clock::now();
  run(n_model, false);
  const auto t1 = std::chrono::steady_clock::now();
  run(n_integ, true);
  const auto t2 = std::chrono::steady_clock::now();
  const auto secs = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
  std::printf("crane3d_fuzz: seed %llu, %ld model inputs in %.1f s, %ld integrations in %.1f s\n",
              seed, n_model, secs(t0, t1), n_integ, secs(t1, t2));
  std::printf(
      "  model: %ld in the domain (%ld with an overflowing dF/dp, reported); "
      "integrations: %ld succeeded, %ld rejected up front, %ld solver failures\n",
      g_stats.model_ok, g_stats.df_dp_overflow, g_stats.integ_ok, g_stats.integ_rejected,
      g_stats.integ_failed);
  return 0;
}
#endif
