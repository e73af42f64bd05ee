// crane3d: closed-loop simulation of a sampled controller, on the crane or any model
// (simulateClosedLoop is a template on it; ClosedLoopOptions and ClosedLoopResult are the
// crane's ClosedLoopOptionsOf / ClosedLoopResultOf).
//
// Every dt the controller is called as u = controller(t_k, y) on the measurement of the
// lab crane's encoders, y = (x_M, y_M, beta_x, beta_y) (sensors.hpp, eq. (4)), optionally
// with Gaussian noise and a delay of whole samples; the plant is then advanced by the
// discrete-time model crane3d::step with u held over [t_k, t_k + dt). This is the loop of
// a digital controller with a zero-order hold, and the one crane3d.simulate_closed_loop
// runs in Python.
//
// Errors: std::invalid_argument (dt, T, noise or delay out of range), DomainError (x0
// outside the model's domain), ControllerError (the controller returned a non-finite or
// wrongly sized control, unless on_bad_control = hold), ClosedLoopDomainError (the plant
// left the domain during step k); an exception thrown by the controller propagates
// unchanged. Nothing is printed.
#pragma once

#include <Eigen/Core>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>

#include "crane3d/control/ekf.hpp"
#include "crane3d/model/errors.hpp"
#include "crane3d/sim/integrate.hpp"

namespace crane3d {

using RowMatrixX4 = Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor>;

// What to do when the controller returns a non-finite or wrongly sized control.
enum class BadControl {
  raise,  // throw ControllerError
  hold,   // keep the last good control (zero force before the first one), and count it
};

// The measurement noise of a model's sensors: the standard deviation of sensor i. By
// default one per sensor (zero: none); its options are a base of ClosedLoopOptionsOf.
template <class Model>
struct SensorNoise {
  struct Options {
    SensorOf<Model> noise_std = SensorOf<Model>::Zero();  // per sensor, in its units
  };
  static double std(const Options& o, int i) { return o.noise_std[i]; }
  static void validate(const Options& o) {
    for (int i = 0; i < Model::ny; ++i)
      if (!(std::isfinite(o.noise_std[i]) && o.noise_std[i] >= 0))
        throw std::invalid_argument("noise_std[" + std::to_string(i) +
                                    "] must be finite and >= 0, got " +
                                    detail::exactNumber(o.noise_std[i]));
  }
};
// The crane's: one level for the two cart encoders, one for the two rope-angle encoders.
template <>
struct SensorNoise<CraneModel> {
  struct Options {
    double noise_position = 0.0;  // std of the noise on x_M, y_M [m]
    double noise_angle = 0.0;     // std of the noise on beta_x, beta_y [rad]
  };
  static double std(const Options& o, int i) { return i < 2 ? o.noise_position : o.noise_angle; }
  static void validate(const Options& o) {
    if (!(std::isfinite(o.noise_position) && o.noise_position >= 0))
      throw std::invalid_argument("noise_position must be finite and >= 0, got " +
                                  detail::exactNumber(o.noise_position));
    if (!(std::isfinite(o.noise_angle) && o.noise_angle >= 0))
      throw std::invalid_argument("noise_angle must be finite and >= 0, got " +
                                  detail::exactNumber(o.noise_angle));
  }
};

template <class Model>
struct ClosedLoopOptionsOf : SensorNoise<Model>::Options {
  SolverOptions solver;    // of crane3d::step (method, tolerances)
  long delay_steps = 0;    // the controller sees the measurement of delay_steps earlier
  std::uint64_t seed = 0;  // of the std::mt19937_64 that draws the noise
  BadControl on_bad_control = BadControl::raise;
};
using ClosedLoopOptions = ClosedLoopOptionsOf<CraneModel>;

// t (K + 1), x (K + 1) x nx at the samples, u and y (the measurements the controller was
// given) K rows each, solve_times (K) the wall time of each controller call [s].
template <class Model>
struct ClosedLoopResultOf {
  Eigen::VectorXd t;
  StateMatrixOf<Model> x;
  ControlMatrixOf<Model> u;
  RowsOf<Model::ny> y;
  Eigen::VectorXd solve_times;
  long held_controls = 0;  // bad controls replaced by the last good one (hold)
};
using ClosedLoopResult = ClosedLoopResultOf<CraneModel>;

// The plant left the model's domain during the step from sample `step`: an
// IntegrationDomainError whose time() is on the closed loop's clock.
class ClosedLoopDomainError : public IntegrationDomainError {
 public:
  ClosedLoopDomainError(long step, double t_step, const IntegrationDomainError& e)
      : IntegrationDomainError(e.flag(), e.flagName(), t_step + e.time(), e.status()),
        step_(step),
        message_("closed-loop step " + std::to_string(step) + ": " +
                 IntegrationDomainError::what()) {}
  long step() const noexcept { return step_; }
  const char* what() const noexcept override { return message_.c_str(); }

 private:
  long step_;
  std::string message_;
};

namespace detail {
// The number of samples in [0, T]: T / dt rounded down, with room for the rounding of a
// T that is meant as a multiple of dt (6 / 0.05 is 119.99999999999999).
inline long closedLoopSamples(double dt, double T) {
  if (!(std::isfinite(dt) && dt > 0))
    throw std::invalid_argument("dt must be finite and > 0, got " + exactNumber(dt));
  if (!(std::isfinite(T) && T >= dt))
    throw std::invalid_argument("T must be finite and >= dt = " + exactNumber(dt) + ", got " +
                                exactNumber(T));
  const double k = std::floor(T / dt * (1 + 1e-12));
  if (!(k < 1e9)) throw std::invalid_argument("T / dt = " + exactNumber(k) + " samples: too many");
  return static_cast<long>(k);
}

template <class Model>
void validateClosedLoop(const ClosedLoopOptionsOf<Model>& o) {
  SensorNoise<Model>::validate(o);
  if (o.delay_steps < 0)
    throw std::invalid_argument("delay_steps must be >= 0, got " + std::to_string(o.delay_steps));
}

}  // namespace detail

// Runs the loop for K = floor(T / dt) samples from x0. `controller` is any callable
// controller(double t, const SensorOf<Model>& y) returning a container with size() and
// operator[] (Eigen::Vector2d, Eigen::VectorXd, std::array<double, 2>, ...) of the model's
// nu entries. y is the model's sensor(x). Noise: each sample's measurement draws ny
// standard normals in the sensors' order (the crane: x_M, y_M, beta_x, beta_y), scaled by
// each sensor's level (the crane: noise_position, noise_angle; none are drawn when all are
// zero). Delay d: at sample k the controller sees the (noisy) measurement of sample
// k - d; before the first d samples have passed it sees that of sample 0, as a sensor
// buffer filled with the first reading would give it.
template <class Model, class Controller>
ClosedLoopResultOf<Model> simulateClosedLoop(
    const Model& model, const StateOf<Model>& x0, Controller&& controller, double dt, double T,
    const ClosedLoopOptionsOf<Model>& opts = ClosedLoopOptionsOf<Model>()) {
  constexpr int nx = Model::nx, nu = Model::nu, ny = Model::ny;
  using StateT = StateOf<Model>;
  using ControlT = ControlOf<Model>;
  using SensorT = SensorOf<Model>;
  using Noise = SensorNoise<Model>;
  const long K = detail::closedLoopSamples(dt, T);
  detail::validateClosedLoop<Model>(opts);
  detail::validateOptions(opts.solver, nx);
  for (int i = 0; i < nx; ++i)
    if (!std::isfinite(x0[i])) throw DomainError(detail::nonFinite(i, x0[i]));

  ClosedLoopResultOf<Model> r;
  r.t.resize(K + 1);
  r.x.resize(K + 1, nx);
  r.u.resize(K, nu);
  r.y.resize(K, ny);
  r.solve_times.resize(K);
  // the measurements taken so far: a delayed controller reads one of them
  RowsOf<ny> taken(K, ny);
  std::mt19937_64 rng(opts.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  bool noisy = false;
  for (int i = 0; i < ny; ++i) noisy = noisy || Noise::std(opts, i) > 0;

  StateT x = x0;
  ControlT u_last = ControlT::Zero();
  for (long k = 0; k < K; ++k) {
    const double t = static_cast<double>(k) * dt;
    r.t[k] = t;
    r.x.row(k) = x.transpose();
    SensorT y = model.sensor(x);
    if (noisy) {
      for (int i = 0; i < ny; ++i) y[i] += Noise::std(opts, i) * normal(rng);
    }
    taken.row(k) = y.transpose();
    const SensorT seen = taken.row(k >= opts.delay_steps ? k - opts.delay_steps : 0).transpose();
    r.y.row(k) = seen.transpose();

    const auto start = std::chrono::steady_clock::now();
    const auto out = controller(t, seen);
    r.solve_times[k] =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    const long size = static_cast<long>(out.size());
    const double nan = std::numeric_limits<double>::quiet_NaN();
    ControlT u;
    bool good = size == nu;
    for (int i = 0; i < nu; ++i) {
      u[i] = size > i ? static_cast<double>(out[i]) : nan;
      good = good && std::isfinite(u[i]);
    }
    if (good) {
      u_last = u;
    } else if (opts.on_bad_control == BadControl::hold) {
      u = u_last;
      ++r.held_controls;
    } else {
      throw ControllerError(k, t, size, std::vector<double>(u.data(), u.data() + nu),
                            Model::inputNames());
    }
    r.u.row(k) = u.transpose();

    try {
      x = step(model, x, u, dt, opts.solver).x;
    } catch (const IntegrationDomainError& e) {
      throw ClosedLoopDomainError(k, t, e);
    }
  }
  r.t[K] = static_cast<double>(K) * dt;
  r.x.row(K) = x.transpose();
  return r;
}

}  // namespace crane3d
