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
//
// EkfOf<M> runs on any model of model/concept.hpp whose sensor map h(x) (M::sensor) it
// inverts for its first estimate (M::initialStateFromSensor); M::validateSensor, if the
// model has it, checks a measurement first. Ekf is the crane's.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <string>
#include <type_traits>

#include "crane3d/model/errors.hpp"
#include "crane3d/model/sensors.hpp"
#include "crane3d/sim/integrate.hpp"

namespace crane3d {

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

// A model's default noise levels. None for a model that does not specialise this: its
// options are NaN until set, which the filter's constructor refuses by name.
template <class Model>
struct EkfDefaults {
  static StateOf<Model> process_std() { return StateOf<Model>::Constant(std::nan("")); }
  static SensorOf<Model> measurement_std() { return SensorOf<Model>::Constant(std::nan("")); }
  static StateOf<Model> initial_std() { return StateOf<Model>::Constant(std::nan("")); }
};
template <>
struct EkfDefaults<CraneModel> {
  // process noise per interval [state units]: the velocities carry the model mismatch
  static State process_std() {
    return (State() << 1e-4, 1e-4, 1e-4, 1e-4, 5e-3, 5e-3, 1e-2, 1e-2).finished();
  }
  // sensors: 0.5 mm encoders on the cart, 0.1 deg on the rope angle
  static Measurement measurement_std() {
    return (Measurement() << 5e-4, 5e-4, 1.7453292519943296e-3, 1.7453292519943296e-3).finished();
  }
  // at the first measurement: positions and angles from it, velocities 0 within this
  static State initial_std() {
    return (State() << 1e-3, 1e-3, 2e-3, 2e-3, 0.1, 0.1, 0.2, 0.2).finished();
  }
};

template <class Model>
struct EkfOptionsOf {
  StateOf<Model> process_std = EkfDefaults<Model>::process_std();
  SensorOf<Model> measurement_std = EkfDefaults<Model>::measurement_std();
  StateOf<Model> initial_std = EkfDefaults<Model>::initial_std();
  SolverOptions step = controllerStepOptions();  // the predict step
};
using EkfOptions = EkfOptionsOf<CraneModel>;

namespace detail {
template <class M, class = void>
struct HasValidateSensor : std::false_type {};
template <class M>
struct HasValidateSensor<M, std::void_t<decltype(std::declval<const M&>().validateSensor(
                                std::declval<const SensorOf<M>&>()))>> : std::true_type {};
}  // namespace detail

template <class Model>
class EkfOf {
 public:
  using State = StateOf<Model>;
  using Control = ControlOf<Model>;
  using Measurement = SensorOf<Model>;
  using Options = EkfOptionsOf<Model>;
  using Covariance = Eigen::Matrix<double, Model::nx, Model::nx>;
  static constexpr int ny = Model::ny;

  EkfOf(const Model& model, double dt, const Options& o = Options())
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
    detail::validateOptions(o.step, Model::nx);
    reset();
  }

  void reset() {
    initialized_ = false;
    x_.setZero();
    P_ = o_.initial_std.cwiseAbs2().asDiagonal();
    resets_ = 0;
  }
  bool initialized() const noexcept { return initialized_; }

  // The model's estimate from one measurement (the crane: positions and rope angles from
  // y, inverting eq. (4), velocities 0).
  void initialize(const Measurement& y) {
    validate(y);
    x_ = model_.initialStateFromSensor(y);
    P_ = o_.initial_std.cwiseAbs2().asDiagonal();
    initialized_ = true;
  }

  // Throws InvalidMeasurementError for a bad y: the model's check, or finite entries.
  void validate(const Measurement& y) const {
    if constexpr (detail::HasValidateSensor<Model>::value) {
      model_.validateSensor(y);
    } else {
      for (int i = 0; i < ny; ++i)
        if (!std::isfinite(y[i])) throw InvalidMeasurementError(i, y[i], "is not finite");
    }
  }

  // x <- Phi(x, u, dt), P <- A P A' + Q. A step that fails (the estimate left the domain
  // under u) leaves the filter uninitialised: the next update restarts it from the
  // measurement, and resets() counts it.
  void predict(const Control& u) {
    if (!initialized_) return;
    try {
      const StepResultOf<Model> r =
          step(model_, x_, u, dt_, o_.step, StepSensitivity::state_control);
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
    validate(y);
    if (!initialized_) {
      initialize(y);
      return;
    }
    Eigen::Matrix<double, ny, Model::nx> H;
    Measurement h;
    try {
      h = model_.sensor(x_, &H);
    } catch (const DomainError&) {
      ++resets_;
      initialize(y);
      return;
    }
    using SensorCov = Eigen::Matrix<double, ny, ny>;
    const SensorCov S =
        H * P_ * H.transpose() + SensorCov(o_.measurement_std.cwiseAbs2().asDiagonal());
    const Eigen::LLT<SensorCov> llt(S);
    const Eigen::Matrix<double, Model::nx, ny> K = llt.solve(H * P_).transpose();
    State xn = x_ + K * (y - h);
    typename Model::Data d;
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
  const Model& model() const noexcept { return model_; }

 private:
  Model model_;
  double dt_;
  Options o_;
  bool initialized_ = false;
  State x_ = State::Zero();
  Covariance P_ = Covariance::Identity();
  long resets_ = 0;
};
using Ekf = EkfOf<CraneModel>;

}  // namespace crane3d
