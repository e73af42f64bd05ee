// crane3d: an extended Kalman filter on the discrete step x+ = Phi(x, u, dt) and the lab
// sensors y = (x_M, y_M, beta_x, beta_y) (sensors.hpp, eq. (4)). The crane measures
// positions and encoder angles only; the filter infers the four velocities.
//
//   predict  x <- Phi(x, u, dt),  P <- A P A' + Q       (A = dPhi/dx from step())
//   update   K = P H' (H P H' + R)^-1,  x <- x + K (y - h(x)),
//            P <- (I - K H) P (I - K H)' + K R K'      (Joseph form: P stays symmetric
//                                                       positive definite in rounding)
//
// Q and R are diagonal: the standard deviations of the process noise per state and
// interval, and of the sensors. The model mismatch (a heavier payload, a longer rope) is
// what Q has to cover, mostly in the velocities.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <string>

#include "crane3d/errors.hpp"
#include "crane3d/integrate.hpp"
#include "crane3d/sensors.hpp"

namespace crane3d {

using Measurement = Eigen::Matrix<double, 4, 1>;
using SensorJacobian = Eigen::Matrix<double, 4, kNx>;

// h(x) = (x_M, y_M, beta_x, beta_y) and, if H is given, dh/dx. Throws DomainError outside
// the model's domain (sensors.hpp).
inline Measurement sensorOutput(const State& x, SensorJacobian* H = nullptr) {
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

// The discrete step of the controllers (the filter's predict, the MPC's rollouts): DOP853
// at rtol 1e-6, plenty for a plan or an estimate that is replaced every dt; the stability
// bound stays on (their gradients are the step sensitivities, which at rest it bounds).
inline SolverOptions controllerStepOptions() {
  SolverOptions o;
  o.method = Method::dop853;
  o.rtol = 1e-6;
  o.atol = 1e-9;
  return o;
}

struct EkfOptions {
  // process noise per interval [state units]: the velocities carry the model mismatch
  State process_std = (State() << 1e-4, 1e-4, 1e-4, 1e-4, 5e-3, 5e-3, 1e-2, 1e-2).finished();
  // sensors: 0.5 mm encoders on the cart, 0.1 deg on the rope angle
  Measurement measurement_std =
      (Measurement() << 5e-4, 5e-4, 1.7453292519943296e-3, 1.7453292519943296e-3).finished();
  // at the first measurement: positions and angles from it, velocities 0 within this
  State initial_std = (State() << 1e-3, 1e-3, 2e-3, 2e-3, 0.1, 0.1, 0.2, 0.2).finished();
  SolverOptions step = controllerStepOptions();  // the predict step
};

class Ekf {
 public:
  using Covariance = Eigen::Matrix<double, kNx, kNx>;

  Ekf(const CraneModel& model, double dt, const EkfOptions& o = EkfOptions())
      : model_(model), dt_(dt), o_(o) {
    if (!(std::isfinite(dt) && dt > 0))
      throw ControllerSettingError("dt", dt, "must be finite and > 0 [s]");
    auto positive = [](const auto& v, const char* name) {
      for (Eigen::Index i = 0; i < v.size(); ++i)
        if (!(std::isfinite(v[i]) && v[i] > 0))
          throw ControllerSettingError(std::string(name) + "[" + std::to_string(i) + "]", v[i],
                                       "must be finite and > 0");
    };
    positive(o.process_std, "process_std");
    positive(o.measurement_std, "measurement_std");
    positive(o.initial_std, "initial_std");
    detail::validateOptions(o.step);
    reset();
  }

  void reset() {
    initialized_ = false;
    x_.setZero();
    P_ = o_.initial_std.cwiseAbs2().asDiagonal();
    resets_ = 0;
  }
  bool initialized() const noexcept { return initialized_; }

  // Positions and rope angles from y (inverting eq. (4)), velocities 0.
  void initialize(const Measurement& y) {
    validateMeasurement(y);
    const Eigen::Vector2d a = stateFromSensor(y[2], y[3]);
    x_.setZero();
    x_ << y[0], y[1], a[0], a[1], 0, 0, 0, 0;
    P_ = o_.initial_std.cwiseAbs2().asDiagonal();
    initialized_ = true;
  }

  // x <- Phi(x, u, dt), P <- A P A' + Q. A step that fails (the estimate left the domain
  // under u) leaves the filter uninitialised: the next update restarts it from the
  // measurement, and resets() counts it.
  void predict(const Control& u) {
    if (!initialized_) return;
    try {
      const erk::StepResult r =
          step(model_, x_, u, dt_, o_.step, erk::StepSensitivity::state_control);
      x_ = r.x;
      P_ = r.dx_dx * P_ * r.dx_dx.transpose();
      P_.diagonal() += o_.process_std.cwiseAbs2();
    } catch (const std::exception&) {
      initialized_ = false;
      ++resets_;
    }
  }

  // The measurement update; the first measurement (or the first after a reset)
  // initialises instead. Throws InvalidMeasurementError for a bad y, before any change.
  void update(const Measurement& y) {
    validateMeasurement(y);
    if (!initialized_) {
      initialize(y);
      return;
    }
    SensorJacobian H;
    Measurement h;
    try {
      h = sensorOutput(x_, &H);
    } catch (const DomainError&) {
      ++resets_;
      initialize(y);
      return;
    }
    const Eigen::Matrix4d S =
        H * P_ * H.transpose() + Eigen::Matrix4d(o_.measurement_std.cwiseAbs2().asDiagonal());
    const Eigen::LLT<Eigen::Matrix4d> llt(S);
    const Eigen::Matrix<double, kNx, 4> K = llt.solve(H * P_).transpose();
    State xn = x_ + K * (y - h);
    CraneData d;
    if (llt.info() != Eigen::Success || !xn.allFinite() ||
        !model_.tryCalc(d, xn, Control::Zero())) {
      // an update that leaves the domain is no estimate: start again from y
      ++resets_;
      initialize(y);
      return;
    }
    const Covariance IKH = Covariance::Identity() - K * H;
    P_ = IKH * P_ * IKH.transpose() +
         K * o_.measurement_std.cwiseAbs2().asDiagonal() * K.transpose();
    P_ = 0.5 * (P_ + P_.transpose());
    x_ = xn;
  }

  const State& state() const noexcept { return x_; }
  const Covariance& covariance() const noexcept { return P_; }
  long resets() const noexcept { return resets_; }  // restarts from a measurement (see above)
  double dt() const noexcept { return dt_; }
  const CraneModel& model() const noexcept { return model_; }

 private:
  CraneModel model_;
  double dt_;
  EkfOptions o_;
  bool initialized_ = false;
  State x_ = State::Zero();
  Covariance P_ = Covariance::Identity();
  long resets_ = 0;
};

}  // namespace crane3d
