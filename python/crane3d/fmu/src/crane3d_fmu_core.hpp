// crane3d FMU: what the FMI 2.0 and FMI 3.0 interfaces (fmi2.cpp, fmi3.cpp) share: the
// instance and its phases, the checks, the variables' get and set, evaluation, the Model
// Exchange state functions, directional derivatives and the Co-Simulation step. Each
// interface function is a thin wrapper of one operation here. Included by exactly one
// translation unit of an FMU build, after the generated crane3d_fmu_config.h.
//
// The value references (kVrState ... kVrTime) and the state names come from that header,
// written from crane3d/fmu/layout.py, the one table modelDescription.xml is written from
// too; the static_asserts below hold it to the contiguous ranges the code here relies on.
// Every failure (invalid parameter, state outside the model's domain, integration failure,
// a call out of sequence) is an FmuError or a core exception, which guarded() turns into
// the error status with a message through the host's logger: no exception crosses the C
// interface.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <functional>
#include <memory>
#include <new>
#include <string>

#include "crane3d/crane3d.hpp"
#include "crane3d/sim/erk/integrator.hpp"
#include "crane3d_fmu_config.h"

namespace {

using Vr = unsigned int;  // fmi2ValueReference and fmi3ValueReference alike

using crane3d::Control;
using crane3d::CraneData;
using crane3d::CraneModel;
using crane3d::DomainStatus;
using crane3d::kNu;
using crane3d::kNx;
using crane3d::Params;
using crane3d::State;

constexpr int kNumParams = static_cast<int>(sizeof(kParamNames) / sizeof(kParamNames[0]));
static_assert(kLayoutStates == kNx && kLayoutInputs == kNu, "layout.py and the model's sizes");
static_assert(sizeof(kStateNames) / sizeof(kStateNames[0]) == kNx, "one name per state");
static_assert(kVrDer == kVrState + kNx && kVrInput == kVrDer + kNx, "states, then derivatives");
static_assert(kVrBeta == kVrInput + kNu && kVrParam == kVrBeta + 2, "inputs, then beta_x, beta_y");
static_assert(kVrFriction == kVrParam + kNumParams, "the real parameters, then friction");
static_assert(kVrActuator == kVrFriction + 1 && kVrTime == kVrActuator + 1, "actuator, time");

// The FMI state machine, reduced to what decides which calls are legal here.
enum class Phase { instantiated, initialization, running, terminated, error };

// The integrator and what it refers to: built when initialisation ends, never moved.
struct Stepper {
  CraneModel model;
  crane3d::SolverOptions opts;
  crane3d::erk::Integrator<crane3d::erk::Dop853Tableau> integ;
  crane3d::erk::Checkpoint cp;
  bool started = false;

  Stepper(const Params& p, const crane3d::SolverOptions& o)
      : model(p), opts(o), integ(model, opts, nullptr) {}
};

struct Instance {
  std::string name;
  // the host's logger (set by the FMI layer): status in the numbering both FMI versions share
  std::function<void(int status, const char* category, const char* message)> log;
  bool cosim = false;
  bool logging = false;
  bool has_time = false;  // FMI 3.0: time is a variable (kVrTime)
  Phase phase = Phase::instantiated;

  Params params;
  State x = State::Zero();
  Control u = Control::Zero();
  double t = 0.0;
  double rtol = kDefaultTolerance;

  std::unique_ptr<CraneModel> model;  // for the current params; rebuilt when they change
  std::unique_ptr<Stepper> stepper;   // Co-Simulation only
  CraneData data;

  Instance() { resetValues(); }

  void resetValues() {
    params = Params();
    for (int i = 0; i < kNumParams; ++i) params.setField(kParamNames[i], kParamDefaults[i]);
    params.friction = static_cast<crane3d::FrictionKind>(kFrictionDefault);
    params.actuator = kActuatorDefault != 0;
    x.setZero();
    u.setZero();
    t = 0.0;
    rtol = kDefaultTolerance;
    model.reset();
    stepper.reset();
    phase = Phase::instantiated;
  }
};

// A failure that becomes fmi2Error / fmi3Error with this message.
struct FmuError {
  std::string message;
};

std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

constexpr int kStatusError = 3;  // fmi2Error == fmi3Error
constexpr int kStatusFatal = 4;

void logMessage(const Instance* in, int status, const char* category, const std::string& msg) {
  if (!in->log) return;
  // errors are always reported; anything else only with debug logging on
  if (status != kStatusError && status != kStatusFatal && !in->logging) return;
  in->log(status, category, msg.c_str());
}

// Runs body, turning every exception into the error status with a logged message. A failure
// that leaves the instance inconsistent (initialisation) moves it to the error phase.
template <class Status, class F>
Status guarded(void* c, const char* fn, bool fatal_for_instance, Status error, F&& body) {
  if (!c) return error;
  auto* in = static_cast<Instance*>(c);
  std::string msg;
  try {
    return body(*in);
  } catch (const FmuError& e) {
    msg = e.message;
  } catch (const std::bad_alloc&) {
    msg = "out of memory";
  } catch (const std::exception& e) {
    msg = e.what();
  } catch (...) {
    msg = "unknown error";
  }
  if (fatal_for_instance) in->phase = Phase::error;
  try {
    logMessage(in, kStatusError, "logStatusError", std::string(fn) + ": " + msg);
  } catch (...) {
  }
  return error;
}

[[noreturn]] void fail(const std::string& msg) {
  throw FmuError{msg};
}

const char* phaseName(Phase p) {
  switch (p) {
    case Phase::instantiated:
      return "instantiated";
    case Phase::initialization:
      return "initialization mode";
    case Phase::running:
      return "simulation";
    case Phase::terminated:
      return "terminated";
    case Phase::error:
      return "error (after an earlier error: call Reset or FreeInstance)";
  }
  return "unknown";
}

void requireNotFailed(const Instance& in) {
  if (in.phase == Phase::error || in.phase == Phase::terminated)
    fail(std::string("not allowed in phase ") + phaseName(in.phase));
}

bool beforeRunning(const Instance& in) {
  return in.phase == Phase::instantiated || in.phase == Phase::initialization;
}

void requireArray(const void* p, size_t n, const char* what) {
  if (n > 0 && !p) fail(std::string(what) + " is NULL");
}

const CraneModel& currentModel(Instance& in) {
  if (!in.model) in.model = std::make_unique<CraneModel>(in.params);  // ParameterError
  return *in.model;
}

void requireDomain(const DomainStatus& st, const char* what) {
  if (!st) fail(std::string(what) + " is outside the model's domain: " + st.message());
}

// F(x, u) into in.data (and the Jacobians with diff), the domain checked.
void evaluate(Instance& in, bool diff) {
  const CraneModel& m = currentModel(in);
  const DomainStatus st =
      diff ? m.tryCalcDiff(in.data, in.x, in.u) : m.tryCalc(in.data, in.x, in.u);
  requireDomain(st, "the state");
}

Eigen::Vector2d beta(const Instance& in, Eigen::Matrix2d* J) {
  try {
    return crane3d::sensorFromState(in.x[2], in.x[3], J);
  } catch (const crane3d::DomainError& e) {
    fail(std::string("beta_x, beta_y: the state is outside the model's domain: ") + e.what());
  }
}

std::string variableName(Vr vr) {
  if (vr < kVrDer) return kStateNames[vr - kVrState];
  if (vr < kVrInput) return std::string("der(") + kStateNames[vr - kVrDer] + ")";
  if (vr == kVrInput) return "u_x";
  if (vr == kVrInput + 1) return "u_y";
  if (vr == kVrBeta) return "beta_x";
  if (vr == kVrBeta + 1) return "beta_y";
  if (vr < kVrFriction) return kParamNames[vr - kVrParam];
  return "value reference " + std::to_string(vr);
}

// The value of one Real variable; F and beta are evaluated once per Get call.
struct Evaluated {
  bool f = false, beta = false;
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
};

double getReal(Instance& in, Vr vr, Evaluated& done) {
  if (vr == kVrTime && in.has_time) return in.t;
  if (vr < kVrDer) return in.x[static_cast<int>(vr - kVrState)];
  if (vr < kVrInput) {
    if (!done.f) evaluate(in, false);
    done.f = true;
    return in.data.f[static_cast<int>(vr - kVrDer)];
  }
  if (vr < kVrBeta) return in.u[static_cast<int>(vr - kVrInput)];
  if (vr < kVrParam) {
    if (!done.beta) done.b = beta(in, nullptr);
    done.beta = true;
    return done.b[static_cast<int>(vr - kVrBeta)];
  }
  if (vr < kVrFriction) return in.params.field(kParamNames[vr - kVrParam]);
  fail("no Real variable has value reference " + std::to_string(vr));
}

void setParam(Instance& in, int i, double v) {
  const char* name = kParamNames[i];
  bool known = false;
  crane3d::visitFields(in.params, [&](const crane3d::FieldInfo& f, double& field) {
    if (known || std::strcmp(f.name, name) != 0) return;
    known = true;
    crane3d::checkField(f, v);  // ParameterError names the field and the value
    field = v;
  });
  if (!known) fail(std::string("unknown parameter ") + name);
  in.model.reset();
}

void setReal(Instance& in, Vr vr, double v) {
  if (vr == kVrTime && in.has_time) fail("time is the independent variable and cannot be set");
  const std::string name = variableName(vr);
  if (vr >= kVrFriction) fail("no Real variable has value reference " + std::to_string(vr));
  if (!std::isfinite(v)) fail(name + " = " + number(v) + " must be finite");
  if (vr < kVrDer) {
    if (!beforeRunning(in))
      fail(name + " is a state: set it before ExitInitializationMode" +
           std::string(in.cosim ? "" : " (or with SetContinuousStates)"));
    in.x[static_cast<int>(vr - kVrState)] = v;
  } else if (vr < kVrInput) {
    fail(name + " is computed by the FMU and cannot be set");
  } else if (vr < kVrBeta) {
    in.u[static_cast<int>(vr - kVrInput)] = v;
  } else if (vr < kVrParam) {
    fail(name + " is an output and cannot be set");
  } else {
    if (!beforeRunning(in))
      fail(name + " is a fixed parameter: set it before ExitInitializationMode");
    setParam(in, static_cast<int>(vr - kVrParam), v);
  }
}

// The initial state, checked as crane3d::simulate checks x0 (domain, and the rope's
// margin from the horizontal), in Model Exchange as in Co-Simulation: the host's
// integrator meets the same singular angles there as the FMU's own.
void checkInitialState(Instance& in) {
  evaluate(in, false);
  const crane3d::SolverOptions o;
  requireDomain(crane3d::detail::horizontalMargin(in.data, o.horizontal_margin),
                "the initial state");
}

// ---- the operations both FMI versions expose -------------------------------------------------

void setFriction(Instance& in, long long v) {
  if (!beforeRunning(in))
    fail("friction is a fixed parameter: set it before ExitInitializationMode");
  if (v < 0 || v > 2)
    fail("friction = " + std::to_string(v) +
         " must be 0 (none), 1 (viscous) or 2 (coulomb_viscous)");
  in.params.friction = static_cast<crane3d::FrictionKind>(v);
  in.model.reset();
}

void setActuator(Instance& in, bool v) {
  if (!beforeRunning(in))
    fail("actuator is a fixed parameter: set it before ExitInitializationMode");
  in.params.actuator = v;
  in.model.reset();
}

void setTolerance(Instance& in, bool defined, double tolerance, double start) {
  if (!std::isfinite(start)) fail("startTime = " + number(start) + " must be finite");
  if (defined) {
    if (!(std::isfinite(tolerance) && tolerance > 0 && tolerance <= 0.1))
      fail("tolerance = " + number(tolerance) + " must be in (0, 0.1]");
    // below what double precision delivers the controller would only grind
    in.rtol = std::max(tolerance, 1e-14);
  }
  in.t = start;
}

void exitInitialization(Instance& in) {
  if (in.phase != Phase::initialization)
    fail(std::string("not allowed in phase ") + phaseName(in.phase));
  currentModel(in);  // ParameterError for an invalid parameter set
  checkInitialState(in);
  if (in.cosim) {
    crane3d::SolverOptions o;
    o.method = crane3d::Method::dop853;
    o.rtol = in.rtol;
    o.atol = in.rtol * 1e-2;  // the ratio of the package's defaults (1e-8, 1e-10)
    in.stepper = std::make_unique<Stepper>(in.params, o);
  }
  in.phase = Phase::running;
}

// Partial derivatives of the states, their derivatives and beta with respect to the states
// and inputs: the analytic dF/dx, dF/du of CraneModel::calcDiff and d(beta)/d(alpha) of
// sensorFromState.
void directionalDerivative(Instance& in, const Vr* unknowns, size_t n_unknown, const Vr* knowns,
                           size_t n_known, const double* seed, double* out) {
  requireNotFailed(in);
  requireArray(unknowns, n_unknown, "the unknowns");
  requireArray(knowns, n_known, "the knowns");
  requireArray(seed, n_known, "the seed");
  requireArray(out, n_unknown, "the output");
  Eigen::Matrix<double, kNx, 1> dx = Eigen::Matrix<double, kNx, 1>::Zero();
  Eigen::Vector2d du = Eigen::Vector2d::Zero();
  for (size_t j = 0; j < n_known; ++j) {
    const Vr vr = knowns[j];
    if (!std::isfinite(seed[j]))
      fail("seed[" + std::to_string(j) + "] = " + number(seed[j]) + " must be finite");
    if (vr < kVrDer)
      dx[static_cast<int>(vr)] += seed[j];
    else if (vr >= kVrInput && vr < kVrBeta)
      du[static_cast<int>(vr - kVrInput)] += seed[j];
    else
      fail("known " + variableName(vr) + " is neither a state nor an input");
  }
  bool need_f = false, need_beta = false;
  for (size_t i = 0; i < n_unknown; ++i) {
    const Vr vr = unknowns[i];
    if (vr >= kVrDer && vr < kVrInput)
      need_f = true;
    else if (vr == kVrBeta || vr == kVrBeta + 1)
      need_beta = true;
    else if (vr >= kVrDer)
      fail("unknown " + variableName(vr) + " is neither a state, a derivative nor an output");
  }
  if (need_f) evaluate(in, true);
  Eigen::Matrix2d Jb = Eigen::Matrix2d::Zero();
  if (need_beta) beta(in, &Jb);
  for (size_t i = 0; i < n_unknown; ++i) {
    const Vr vr = unknowns[i];
    if (vr < kVrDer) {
      out[i] = dx[static_cast<int>(vr)];
    } else if (vr < kVrInput) {
      const int r = static_cast<int>(vr - kVrDer);
      out[i] = in.data.df_dx.row(r).dot(dx) + in.data.df_du.row(r).dot(du);
    } else {
      const int r = static_cast<int>(vr - kVrBeta);
      out[i] = Jb(r, 0) * dx[2] + Jb(r, 1) * dx[3];
    }
  }
}

// One communication step: the input held over [t0, t0 + h], DOP853 with the controller
// carried over from the last step.
void doStep(Instance& in, double t0, double h) {
  if (!in.cosim) fail("a Co-Simulation function, called on a Model Exchange instance");
  if (in.phase != Phase::running) fail(std::string("not allowed in phase ") + phaseName(in.phase));
  if (!(std::isfinite(h) && h > 0))
    fail("communicationStepSize = " + number(h) + " must be finite and > 0");
  if (!(std::abs(t0 - in.t) <= 1e-9 * std::max(1.0, std::abs(in.t))))
    fail("currentCommunicationPoint = " + number(t0) + " is not the FMU's time " + number(in.t));
  if (!in.u.allFinite()) fail("the inputs u_x, u_y must be finite");
  Stepper& s = *in.stepper;
  const double t1 = t0 + h;
  if (!s.started) {
    s.cp.h = s.integ.initialStep(t0, t1, in.x, in.u, 0);
    s.started = true;
  }
  // the budget of SolverOptions::max_steps holds per communication step
  s.integ.step_budget = s.integ.stats.steps + s.integ.stats.err_test_fails + s.opts.max_steps;
  double q = 0.0;
  try {
    s.integ.interval(0, t0, t1, in.u, in.x, q, s.cp, nullptr, crane3d::erk::NoDense{});
  } catch (...) {
    in.phase = Phase::error;  // x is left somewhere inside the step
    throw;
  }
  in.t = t1;
}

// ---- each FMI call's body, for both versions ---------------------------------------------------
// The array arguments are named as FMI 3.0 names them; FMI 2.0's vr / value are the same.

void setDebugLogging(Instance& in, bool on, size_t n, const char* const categories[]) {
  requireArray(categories, n, "categories");
  for (size_t i = 0; i < n; ++i) {
    const char* cat = categories[i];
    if (!cat || (std::strcmp(cat, "logStatusError") != 0 &&
                 std::strcmp(cat, "logStatusWarning") != 0 && std::strcmp(cat, "logAll") != 0))
      fail(std::string("unknown log category '") + (cat ? cat : "NULL") +
           "' (known: logStatusError, logStatusWarning, logAll)");
  }
  in.logging = on;
}

void enterInitialization(Instance& in) {
  if (in.phase != Phase::instantiated)
    fail(std::string("not allowed in phase ") + phaseName(in.phase));
  in.phase = Phase::initialization;
}

void terminate(Instance& in) {
  if (in.phase != Phase::running && in.phase != Phase::error)
    fail(std::string("not allowed in phase ") + phaseName(in.phase));
  in.phase = Phase::terminated;
}

void requireArrays(const Vr vr[], size_t nvr, const void* values) {
  requireArray(vr, nvr, "valueReferences");
  requireArray(values, nvr, "values");
}

void getReals(Instance& in, const Vr vr[], size_t nvr, double values[]) {
  requireArrays(vr, nvr, values);
  Evaluated done;
  for (size_t i = 0; i < nvr; ++i) values[i] = getReal(in, vr[i], done);
}

void setReals(Instance& in, const Vr vr[], size_t nvr, const double values[]) {
  requireNotFailed(in);
  requireArrays(vr, nvr, values);
  for (size_t i = 0; i < nvr; ++i) setReal(in, vr[i], values[i]);
}

// friction, the one enumeration: an Integer in FMI 2.0, an Int64 in FMI 3.0
template <class Int>
void getFrictions(const Instance& in, const Vr vr[], size_t nvr, Int values[], const char* type) {
  requireArrays(vr, nvr, values);
  for (size_t i = 0; i < nvr; ++i) {
    if (vr[i] != kVrFriction)
      fail(std::string("no ") + type + " variable has value reference " + std::to_string(vr[i]));
    values[i] = static_cast<Int>(in.params.friction);
  }
}

template <class Int>
void setFrictions(Instance& in, const Vr vr[], size_t nvr, const Int values[], const char* type) {
  requireNotFailed(in);
  requireArrays(vr, nvr, values);
  for (size_t i = 0; i < nvr; ++i) {
    if (vr[i] != kVrFriction)
      fail(std::string("no ") + type + " variable has value reference " + std::to_string(vr[i]));
    setFriction(in, static_cast<long long>(values[i]));
  }
}

// actuator, the one Boolean (an int in FMI 2.0, a bool in FMI 3.0)
template <class Bool>
void getActuators(const Instance& in, const Vr vr[], size_t nvr, Bool values[]) {
  requireArrays(vr, nvr, values);
  for (size_t i = 0; i < nvr; ++i) {
    if (vr[i] != kVrActuator)
      fail("no Boolean variable has value reference " + std::to_string(vr[i]));
    values[i] = static_cast<Bool>(in.params.actuator);
  }
}

template <class Bool>
void setActuators(Instance& in, const Vr vr[], size_t nvr, const Bool values[]) {
  requireNotFailed(in);
  requireArrays(vr, nvr, values);
  for (size_t i = 0; i < nvr; ++i) {
    if (vr[i] != kVrActuator)
      fail("no Boolean variable has value reference " + std::to_string(vr[i]));
    setActuator(in, static_cast<bool>(values[i]));
  }
}

// ---- Model Exchange ---------------------------------------------------------------------------

void requireStates(size_t nx) {
  if (nx != static_cast<size_t>(kNx))
    fail("nContinuousStates = " + std::to_string(nx) + ", the FMU has 8 states");
}

void setContinuousStates(Instance& in, const double x[], size_t nx) {
  requireNotFailed(in);
  if (in.cosim) fail("a Model Exchange function, called on a Co-Simulation instance");
  requireStates(nx);
  requireArray(x, nx, "continuousStates");
  for (int i = 0; i < kNx; ++i) in.x[i] = x[i];  // checked where they are used
}

void getDerivatives(Instance& in, double derivatives[], size_t nx) {
  requireNotFailed(in);
  requireStates(nx);
  requireArray(derivatives, nx, "derivatives");
  evaluate(in, false);
  for (int i = 0; i < kNx; ++i) derivatives[i] = in.data.f[i];
}

void getContinuousStates(const Instance& in, double x[], size_t nx) {
  requireStates(nx);
  requireArray(x, nx, "continuousStates");
  for (int i = 0; i < kNx; ++i) x[i] = in.x[i];
}

void getNominals(double nominals[], size_t nx) {
  requireStates(nx);
  requireArray(nominals, nx, "nominals");
  for (size_t i = 0; i < nx; ++i) nominals[i] = 1.0;
}

void requireNoEventIndicators(size_t ni) {
  if (ni != 0) fail("nEventIndicators = " + std::to_string(ni) + ", the FMU has none");
}

void setTime(Instance& in, double time) {
  requireNotFailed(in);
  if (!std::isfinite(time)) fail("time = " + number(time) + " must be finite");
  in.t = time;
}

// No events: the integrator step never asks for event mode or the end of the simulation.
template <class Bool>
void completedIntegratorStep(const Instance& in, Bool* enterEventMode, Bool* terminateSimulation) {
  requireNotFailed(in);
  if (!enterEventMode || !terminateSimulation) fail("an output argument is NULL");
  *enterEventMode = Bool(false);
  *terminateSimulation = Bool(false);
}

}  // namespace
