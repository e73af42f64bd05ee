// crane3d: error types shared by the model, the sensors and the integrators.
//
// Two kinds of bad input are distinguished because callers act on them differently:
//  - ParameterError: a model constant is invalid (non-positive mass, NaN, ...). The model
//    refuses to be built, so no evaluation can ever see it.
//  - DomainError: a state or control is outside the set where the seed's equations
//    define a unique acceleration. It carries a DomainStatus (a machine-readable
//    condition and the offending values) so a controller can react without parsing text.
#pragma once

#include <array>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace crane3d {

// Why an (x, u) pair was rejected. The numbering is part of the public interface.
enum class DomainCondition : int {
  ok = 0,
  non_finite_state,       // some x_i is NaN or Inf (value: index i, x_i)
  non_finite_control,     // some u_i is NaN or Inf (value: index i, u_i)
  angle_out_of_range,     // |alpha_x| or |alpha_y| >= pi/2 (value: alpha_x, alpha_y)
  rope_horizontal,        // sin^2(ax) + sin^2(ay) >= 1: cos(alpha) = T is not real (value: sum)
  degenerate_system,      // D >= 0 in eq. (48): (18) has no unique non-negative root (value: D)
  negative_discriminant,  // N2 < 0 in eq. (48): (18) has no real root (value: N2)
  non_finite_result,      // the evaluation overflowed (values: index of the first bad entry,
                          // -1 for the intermediates N2/D, and the bad value)
  non_finite_costate,     // some lam_i given to the adjoint is NaN or Inf (value: index i, lam_i)
};

inline const char* conditionName(DomainCondition c) noexcept {
  switch (c) {
    case DomainCondition::ok:
      return "ok";
    case DomainCondition::non_finite_state:
      return "non_finite_state";
    case DomainCondition::non_finite_control:
      return "non_finite_control";
    case DomainCondition::angle_out_of_range:
      return "angle_out_of_range";
    case DomainCondition::rope_horizontal:
      return "rope_horizontal";
    case DomainCondition::degenerate_system:
      return "degenerate_system";
    case DomainCondition::negative_discriminant:
      return "negative_discriminant";
    case DomainCondition::non_finite_result:
      return "non_finite_result";
    case DomainCondition::non_finite_costate:
      return "non_finite_costate";
  }
  return "unknown";
}

// The outcome of a domain check: cheap to copy, no allocation, usable without exceptions.
struct DomainStatus {
  DomainCondition condition = DomainCondition::ok;
  std::array<double, 2> values{{0.0, 0.0}};  // meaning depends on the condition (see enum)

  bool ok() const noexcept { return condition == DomainCondition::ok; }
  explicit operator bool() const noexcept { return ok(); }

  std::string message() const {
    char buf[200];
    switch (condition) {
      case DomainCondition::ok:
        return "ok";
      case DomainCondition::non_finite_state:
        std::snprintf(buf, sizeof buf, "state entry x[%d] is not finite (%g)",
                      static_cast<int>(values[0]), values[1]);
        break;
      case DomainCondition::non_finite_control:
        std::snprintf(buf, sizeof buf, "control entry u[%d] is not finite (%g)",
                      static_cast<int>(values[0]), values[1]);
        break;
      case DomainCondition::angle_out_of_range:
        std::snprintf(buf, sizeof buf,
                      "rope angles must satisfy |alpha| < pi/2: alpha_x = %.17g, alpha_y = %.17g",
                      values[0], values[1]);
        break;
      case DomainCondition::rope_horizontal:
        if (values[1] > 0)  // an integrator's margin (SolverOptions::horizontal_margin)
          std::snprintf(buf, sizeof buf,
                        "sin^2(alpha_x) + sin^2(alpha_y) = %.17g is within horizontal_margin = "
                        "%g of 1, the horizontal rope where the angles are singular (eq. 5)",
                        values[0], values[1]);
        else
          std::snprintf(buf, sizeof buf,
                        "sin^2(alpha_x) + sin^2(alpha_y) = %.17g must be < 1 (eq. 5)", values[0]);
        break;
      case DomainCondition::degenerate_system:
        std::snprintf(buf, sizeof buf,
                      "D = %.17g must be < 0 (eq. 48): the payload is too heavy for the cart "
                      "at this angle, the accelerations of (18) are not unique",
                      values[0]);
        break;
      case DomainCondition::negative_discriminant:
        std::snprintf(buf, sizeof buf, "N2 = %.17g must be >= 0 (eq. 48): (18) has no real root",
                      values[0]);
        break;
      case DomainCondition::non_finite_result:
        if (values[0] < 0)
          std::snprintf(buf, sizeof buf,
                        "the intermediates of (48) overflowed (%g): inputs far too large",
                        values[1]);
        else
          std::snprintf(buf, sizeof buf, "result entry %d is not finite (overflow near D = 0?)",
                        static_cast<int>(values[0]));
        break;
      case DomainCondition::non_finite_costate:
        std::snprintf(buf, sizeof buf, "costate entry lam[%d] is not finite (%g)",
                      static_cast<int>(values[0]), values[1]);
        break;
    }
    return std::string(conditionName(condition)) + ": " + buf;
  }
};

class DomainError : public std::domain_error {
 public:
  explicit DomainError(const DomainStatus& status)
      : std::domain_error(status.message()), status_(status) {}
  const DomainStatus& status() const noexcept { return status_; }
  DomainCondition condition() const noexcept { return status_.condition; }

 private:
  DomainStatus status_;
};

namespace detail {
// A double in an error message, to the last bit (the value can be pasted back).
inline std::string exactNumber(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}
}  // namespace detail

class ParameterError : public std::invalid_argument {
 public:
  ParameterError(const std::string& field, double value, const std::string& requirement)
      : std::invalid_argument("parameter '" + field + "' = " + detail::exactNumber(value) + " " +
                              requirement),
        field_(field),
        value_(value) {}
  const std::string& field() const noexcept { return field_; }
  double value() const noexcept { return value_; }

 private:
  std::string field_;
  double value_;
};

// A controller of a closed-loop simulation (closed_loop.hpp) returned no usable control:
// a non-finite entry or the wrong number of entries. Carries the sample index k, its time
// t_k, the size returned and the first two entries (NaN where absent).
class ControllerError : public std::invalid_argument {
 public:
  // the crane's: two inputs (u_x, u_y)
  ControllerError(long step, double time, long size, std::array<double, 2> values)
      : ControllerError(step, time, size, std::vector<double>(values.begin(), values.end()),
                        std::array<const char*, 2>{{"u_x", "u_y"}}) {}
  // any model's: the first nu values returned (NaN where there were fewer), and its input
  // names
  template <std::size_t NU>
  ControllerError(long step, double time, long size, std::vector<double> values,
                  const std::array<const char*, NU>& names)
      : std::invalid_argument(describe(step, time, size, values, names)),
        step_(step),
        time_(time),
        size_(size),
        values_(std::move(values)) {}
  long step() const noexcept { return step_; }
  double time() const noexcept { return time_; }
  long size() const noexcept { return size_; }
  const std::vector<double>& values() const noexcept { return values_; }

 private:
  template <std::size_t NU>
  static std::string describe(long step, double time, long size, const std::vector<double>& v,
                              const std::array<const char*, NU>& names) {
    const std::string where =
        "controller at step " + std::to_string(step) + " (t = " + detail::exactNumber(time) + ")";
    std::string list;
    for (std::size_t i = 0; i < NU; ++i) list += (i ? ", " : "") + std::string(names[i]);
    if (size != static_cast<long>(NU))
      return where + " returned " + std::to_string(size) + " entries, expected " +
             std::to_string(NU) + " (" + list + ")";
    std::string u;
    for (std::size_t i = 0; i < v.size(); ++i) u += (i ? ", " : "") + detail::exactNumber(v[i]);
    return where + " returned a non-finite control u = (" + u + ")";
  }
  long step_;
  double time_;
  long size_;
  std::vector<double> values_;
};

// A controller or estimator setting that cannot work (a horizon < 1, dt <= 0, bounds with
// u_min > u_max, a negative or non-finite weight): refused when the controller is built
// or the setting changed. field() names the setting, value() is the offending entry.
class ControllerSettingError : public std::invalid_argument {
 public:
  ControllerSettingError(const std::string& field, double value, const std::string& requirement)
      : std::invalid_argument("controller setting '" + field + "' = " + detail::exactNumber(value) +
                              " " + requirement),
        field_(field),
        value_(value) {}
  const std::string& field() const noexcept { return field_; }
  double value() const noexcept { return value_; }

 private:
  std::string field_;
  double value_;
};

// A measurement handed to an estimator that cannot be one: a NaN or Inf entry, or a sensor
// angle outside |beta| < pi/2. index() is the entry of y = (x_M, y_M, beta_x, beta_y).
class InvalidMeasurementError : public std::invalid_argument {
 public:
  InvalidMeasurementError(int index, double value, const std::string& why)
      : std::invalid_argument("measurement y[" + std::to_string(index) +
                              "] = " + detail::exactNumber(value) + " " + why),
        index_(index),
        value_(value) {}
  int index() const noexcept { return index_; }
  double value() const noexcept { return value_; }

 private:
  int index_;
  double value_;
};

}  // namespace crane3d
