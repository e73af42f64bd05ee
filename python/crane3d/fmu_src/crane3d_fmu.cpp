// crane3d as an FMI 2.0 FMU (Model Exchange and Co-Simulation in one binary).
//
// Compiled by `crane3d fmu` (python/crane3d/fmu.py) against the header-only core, with a
// generated crane3d_fmu_config.h that holds the GUID and the parameter defaults baked into
// the modelDescription.xml written next to it. Value references, fixed here and in fmu.py:
//   Real     0..7    the states x_M, y_M, alpha_x, alpha_y, xdot_M, ydot_M, alphadot_x,
//                    alphadot_y (x_M, y_M are outputs as well)
//            8..15   their derivatives der(...)
//            16, 17  inputs u_x, u_y
//            18, 19  outputs beta_x, beta_y (the encoder angles of eq. 4)
//            20..    the real Params fields, in the order of kParamNames
//   Integer  kVrFriction   friction (enumeration none / viscous / coulomb_viscous)
//   Boolean  kVrActuator   actuator
// Model Exchange: the derivatives are F(x, u) of CraneModel. Co-Simulation: fmi2DoStep
// integrates with the core's DOP853 (integration/erk.hpp), the input held over the step and
// the step-size controller carried from one communication step to the next, as
// crane3d::simulate does from one control interval to the next.
//
// Every failure (invalid parameter, state outside the model's domain, integration failure,
// a call out of sequence) is fmi2Error with a message through the host's logger; no
// exception crosses the C interface.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <string>

#include "crane3d/crane3d.hpp"
#include "crane3d/integration/erk.hpp"
#include "crane3d_fmu_config.h"
#include "fmi2Functions.h"

namespace {

using crane3d::Control;
using crane3d::CraneData;
using crane3d::CraneModel;
using crane3d::DomainStatus;
using crane3d::kNu;
using crane3d::kNx;
using crane3d::Params;
using crane3d::State;

constexpr fmi2ValueReference kVrState = 0;
constexpr fmi2ValueReference kVrDer = kVrState + kNx;
constexpr fmi2ValueReference kVrInput = kVrDer + kNx;
constexpr fmi2ValueReference kVrBeta = kVrInput + kNu;
constexpr fmi2ValueReference kVrParam = kVrBeta + 2;
constexpr int kNumParams = static_cast<int>(sizeof(kParamNames) / sizeof(kParamNames[0]));
constexpr fmi2ValueReference kVrFriction = kVrParam + kNumParams;
constexpr fmi2ValueReference kVrActuator = kVrFriction + 1;

const char* const kStateNames[kNx] = {"x_M",    "y_M",    "alpha_x",    "alpha_y",
                                      "xdot_M", "ydot_M", "alphadot_x", "alphadot_y"};

// The FMI 2.0 state machine, reduced to what decides which calls are legal here.
enum class Phase { instantiated, initialization, running, terminated, error };

// The integrator and what it refers to: built at fmi2ExitInitializationMode, never moved.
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
  fmi2CallbackFunctions cb{};
  bool cosim = false;
  bool logging = false;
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

// A failure that becomes fmi2Error with this message.
struct FmuError {
  std::string message;
};

std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void logMessage(const Instance* in, fmi2Status status, const char* category,
                const std::string& msg) {
  if (!in->cb.logger) return;
  // errors are always reported; anything else only with debug logging on
  if (status != fmi2Error && status != fmi2Fatal && !in->logging) return;
  // the logger takes a printf format: a literal '%' must be doubled
  std::string text;
  text.reserve(msg.size());
  for (char ch : msg) {
    text += ch;
    if (ch == '%') text += '%';
  }
  in->cb.logger(in->cb.componentEnvironment, in->name.c_str(), status, category, text.c_str());
}

// Runs body, turning every exception into fmi2Error with a logged message. A failure that
// leaves the instance inconsistent (doStep, initialisation) moves it to the error phase.
template <class F>
fmi2Status guarded(fmi2Component c, const char* fn, bool fatal_for_instance, F&& body) {
  if (!c) return fmi2Error;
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
    logMessage(in, fmi2Error, "logStatusError", std::string(fn) + ": " + msg);
  } catch (...) {
  }
  return fmi2Error;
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
      return "error (after an earlier fmi2Error: call fmi2Reset or fmi2FreeInstance)";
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

std::string variableName(fmi2ValueReference vr) {
  if (vr < kVrDer) return kStateNames[vr - kVrState];
  if (vr < kVrInput) return std::string("der(") + kStateNames[vr - kVrDer] + ")";
  if (vr == kVrInput) return "u_x";
  if (vr == kVrInput + 1) return "u_y";
  if (vr == kVrBeta) return "beta_x";
  if (vr == kVrBeta + 1) return "beta_y";
  if (vr < kVrFriction) return kParamNames[vr - kVrParam];
  return "value reference " + std::to_string(vr);
}

// The value of one Real variable; F and beta are evaluated once per fmi2GetReal call.
struct Evaluated {
  bool f = false, beta = false;
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
};

double getReal(Instance& in, fmi2ValueReference vr, Evaluated& done) {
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

void setReal(Instance& in, fmi2ValueReference vr, double v) {
  const std::string name = variableName(vr);
  if (vr >= kVrFriction) fail("no Real variable has value reference " + std::to_string(vr));
  if (!std::isfinite(v)) fail(name + " = " + number(v) + " must be finite");
  if (vr < kVrDer) {
    if (!beforeRunning(in))
      fail(name + " is a state: set it before fmi2ExitInitializationMode" +
           std::string(in.cosim ? "" : " (or with fmi2SetContinuousStates)"));
    in.x[static_cast<int>(vr - kVrState)] = v;
  } else if (vr < kVrInput) {
    fail(name + " is computed by the FMU and cannot be set");
  } else if (vr < kVrBeta) {
    in.u[static_cast<int>(vr - kVrInput)] = v;
  } else if (vr < kVrParam) {
    fail(name + " is an output and cannot be set");
  } else {
    if (!beforeRunning(in))
      fail(name + " is a fixed parameter: set it before fmi2ExitInitializationMode");
    setParam(in, static_cast<int>(vr - kVrParam), v);
  }
}

// The initial state, checked as crane3d::simulate checks x0 (domain, and for the
// integrator the rope's margin from the horizontal).
void checkInitialState(Instance& in) {
  evaluate(in, false);
  if (in.cosim) {
    const crane3d::SolverOptions o;
    requireDomain(crane3d::detail::horizontalMargin(in.data, o.horizontal_margin),
                  "the initial state");
  }
}

}  // namespace

extern "C" {

const char* fmi2GetTypesPlatform(void) {
  return fmi2TypesPlatform;
}

const char* fmi2GetVersion(void) {
  return fmi2Version;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String /*fmuResourceLocation*/,
                              const fmi2CallbackFunctions* functions, fmi2Boolean /*visible*/,
                              fmi2Boolean loggingOn) {
  if (!functions) return nullptr;
  auto early = [&](const char* msg) {
    if (functions->logger)
      functions->logger(functions->componentEnvironment, instanceName ? instanceName : "crane3d",
                        fmi2Error, "logStatusError", msg);
    return nullptr;
  };
  if (!instanceName) return early("fmi2Instantiate: instanceName is NULL");
  if (!fmuGUID || std::strcmp(fmuGUID, kGuid) != 0)
    return early(
        "fmi2Instantiate: the GUID does not match this binary's (modelDescription.xml and "
        "binary come from different builds)");
  if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)
    return early("fmi2Instantiate: fmuType must be fmi2ModelExchange or fmi2CoSimulation");
  try {
    auto in = std::make_unique<Instance>();
    in->name = instanceName;
    in->cb = *functions;
    in->cosim = fmuType == fmi2CoSimulation;
    in->logging = loggingOn != fmi2False;
    return in.release();
  } catch (...) {
    return early("fmi2Instantiate: out of memory");
  }
}

void fmi2FreeInstance(fmi2Component c) {
  delete static_cast<Instance*>(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  return guarded(c, "fmi2SetDebugLogging", false, [&](Instance& in) {
    requireArray(categories, nCategories, "categories");
    for (size_t i = 0; i < nCategories; ++i) {
      const char* cat = categories[i];
      if (!cat || (std::strcmp(cat, "logStatusError") != 0 &&
                   std::strcmp(cat, "logStatusWarning") != 0 && std::strcmp(cat, "logAll") != 0))
        fail(std::string("unknown log category '") + (cat ? cat : "NULL") +
             "' (known: logStatusError, logStatusWarning, logAll)");
    }
    in.logging = loggingOn != fmi2False;
    return fmi2OK;
  });
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean /*stopTimeDefined*/,
                               fmi2Real /*stopTime*/) {
  return guarded(c, "fmi2SetupExperiment", false, [&](Instance& in) {
    if (in.phase != Phase::instantiated)
      fail(std::string("must be called right after fmi2Instantiate, not in phase ") +
           phaseName(in.phase));
    if (!std::isfinite(startTime)) fail("startTime = " + number(startTime) + " must be finite");
    if (toleranceDefined) {
      if (!(std::isfinite(tolerance) && tolerance > 0 && tolerance <= 0.1))
        fail("tolerance = " + number(tolerance) + " must be in (0, 0.1]");
      // below what double precision delivers the controller would only grind
      in.rtol = std::max(tolerance, 1e-14);
    }
    in.t = startTime;
    return fmi2OK;
  });
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  return guarded(c, "fmi2EnterInitializationMode", false, [&](Instance& in) {
    if (in.phase != Phase::instantiated)
      fail(std::string("not allowed in phase ") + phaseName(in.phase));
    in.phase = Phase::initialization;
    return fmi2OK;
  });
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  return guarded(c, "fmi2ExitInitializationMode", true, [&](Instance& in) {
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
    return fmi2OK;
  });
}

fmi2Status fmi2Terminate(fmi2Component c) {
  return guarded(c, "fmi2Terminate", false, [&](Instance& in) {
    if (in.phase != Phase::running && in.phase != Phase::error)
      fail(std::string("not allowed in phase ") + phaseName(in.phase));
    in.phase = Phase::terminated;
    return fmi2OK;
  });
}

fmi2Status fmi2Reset(fmi2Component c) {
  return guarded(c, "fmi2Reset", false, [&](Instance& in) {
    in.resetValues();
    return fmi2OK;
  });
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
  return guarded(c, "fmi2GetReal", false, [&](Instance& in) {
    requireArray(vr, nvr, "vr");
    requireArray(value, nvr, "value");
    Evaluated done;
    for (size_t i = 0; i < nvr; ++i) value[i] = getReal(in, vr[i], done);
    return fmi2OK;
  });
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
  return guarded(c, "fmi2GetInteger", false, [&](Instance& in) {
    requireArray(vr, nvr, "vr");
    requireArray(value, nvr, "value");
    for (size_t i = 0; i < nvr; ++i) {
      if (vr[i] != kVrFriction)
        fail("no Integer variable has value reference " + std::to_string(vr[i]));
      value[i] = static_cast<fmi2Integer>(in.params.friction);
    }
    return fmi2OK;
  });
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
  return guarded(c, "fmi2GetBoolean", false, [&](Instance& in) {
    requireArray(vr, nvr, "vr");
    requireArray(value, nvr, "value");
    for (size_t i = 0; i < nvr; ++i) {
      if (vr[i] != kVrActuator)
        fail("no Boolean variable has value reference " + std::to_string(vr[i]));
      value[i] = in.params.actuator ? fmi2True : fmi2False;
    }
    return fmi2OK;
  });
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String /*value*/[]) {
  return guarded(c, "fmi2GetString", false, [&](Instance&) -> fmi2Status {
    if (nvr == 0) return fmi2OK;
    requireArray(vr, nvr, "vr");
    fail("no String variable has value reference " + std::to_string(vr[0]));
  });
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
  return guarded(c, "fmi2SetReal", false, [&](Instance& in) {
    requireNotFailed(in);
    requireArray(vr, nvr, "vr");
    requireArray(value, nvr, "value");
    for (size_t i = 0; i < nvr; ++i) setReal(in, vr[i], value[i]);
    return fmi2OK;
  });
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
  return guarded(c, "fmi2SetInteger", false, [&](Instance& in) {
    requireNotFailed(in);
    requireArray(vr, nvr, "vr");
    requireArray(value, nvr, "value");
    for (size_t i = 0; i < nvr; ++i) {
      if (vr[i] != kVrFriction)
        fail("no Integer variable has value reference " + std::to_string(vr[i]));
      if (!beforeRunning(in))
        fail("friction is a fixed parameter: set it before fmi2ExitInitializationMode");
      if (value[i] < 0 || value[i] > 2)
        fail("friction = " + std::to_string(value[i]) +
             " must be 0 (none), 1 (viscous) or 2 (coulomb_viscous)");
      in.params.friction = static_cast<crane3d::FrictionKind>(value[i]);
      in.model.reset();
    }
    return fmi2OK;
  });
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
  return guarded(c, "fmi2SetBoolean", false, [&](Instance& in) {
    requireNotFailed(in);
    requireArray(vr, nvr, "vr");
    requireArray(value, nvr, "value");
    for (size_t i = 0; i < nvr; ++i) {
      if (vr[i] != kVrActuator)
        fail("no Boolean variable has value reference " + std::to_string(vr[i]));
      if (!beforeRunning(in))
        fail("actuator is a fixed parameter: set it before fmi2ExitInitializationMode");
      in.params.actuator = value[i] != fmi2False;
      in.model.reset();
    }
    return fmi2OK;
  });
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String /*value*/[]) {
  return guarded(c, "fmi2SetString", false, [&](Instance&) -> fmi2Status {
    if (nvr == 0) return fmi2OK;
    requireArray(vr, nvr, "vr");
    fail("no String variable has value reference " + std::to_string(vr[0]));
  });
}

// The FMU state is not exposed (canGetAndSetFMUstate="false").
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate*) {
  return guarded(c, "fmi2GetFMUstate", false, [](Instance&) -> fmi2Status {
    fail("not supported (canGetAndSetFMUstate=false)");
  });
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate) {
  return guarded(c, "fmi2SetFMUstate", false, [](Instance&) -> fmi2Status {
    fail("not supported (canGetAndSetFMUstate=false)");
  });
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate*) {
  return guarded(c, "fmi2FreeFMUstate", false, [](Instance&) -> fmi2Status {
    fail("not supported (canGetAndSetFMUstate=false)");
  });
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate, size_t*) {
  return guarded(c, "fmi2SerializedFMUstateSize", false, [](Instance&) -> fmi2Status {
    fail("not supported (canSerializeFMUstate=false)");
  });
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate, fmi2Byte[], size_t) {
  return guarded(c, "fmi2SerializeFMUstate", false, [](Instance&) -> fmi2Status {
    fail("not supported (canSerializeFMUstate=false)");
  });
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte[], size_t, fmi2FMUstate*) {
  return guarded(c, "fmi2DeSerializeFMUstate", false, [](Instance&) -> fmi2Status {
    fail("not supported (canSerializeFMUstate=false)");
  });
}

// Partial derivatives of the states, their derivatives and beta with respect to the states
// and inputs: the analytic dF/dx, dF/du of CraneModel::calcDiff and d(beta)/d(alpha) of
// sensorFromState.
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
  return guarded(c, "fmi2GetDirectionalDerivative", false, [&](Instance& in) {
    requireNotFailed(in);
    requireArray(vUnknown_ref, nUnknown, "vUnknown_ref");
    requireArray(vKnown_ref, nKnown, "vKnown_ref");
    requireArray(dvKnown, nKnown, "dvKnown");
    requireArray(dvUnknown, nUnknown, "dvUnknown");
    Eigen::Matrix<double, kNx, 1> dx = Eigen::Matrix<double, kNx, 1>::Zero();
    Eigen::Vector2d du = Eigen::Vector2d::Zero();
    for (size_t j = 0; j < nKnown; ++j) {
      const fmi2ValueReference vr = vKnown_ref[j];
      if (!std::isfinite(dvKnown[j]))
        fail("dvKnown[" + std::to_string(j) + "] = " + number(dvKnown[j]) + " must be finite");
      if (vr < kVrDer)
        dx[static_cast<int>(vr)] += dvKnown[j];
      else if (vr >= kVrInput && vr < kVrBeta)
        du[static_cast<int>(vr - kVrInput)] += dvKnown[j];
      else
        fail("known " + variableName(vr) + " is neither a state nor an input");
    }
    bool need_f = false, need_beta = false;
    for (size_t i = 0; i < nUnknown; ++i) {
      const fmi2ValueReference vr = vUnknown_ref[i];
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
    for (size_t i = 0; i < nUnknown; ++i) {
      const fmi2ValueReference vr = vUnknown_ref[i];
      if (vr < kVrDer) {
        dvUnknown[i] = dx[static_cast<int>(vr)];
      } else if (vr < kVrInput) {
        const int r = static_cast<int>(vr - kVrDer);
        dvUnknown[i] = in.data.df_dx.row(r).dot(dx) + in.data.df_du.row(r).dot(du);
      } else {
        const int r = static_cast<int>(vr - kVrBeta);
        dvUnknown[i] = Jb(r, 0) * dx[2] + Jb(r, 1) * dx[3];
      }
    }
    return fmi2OK;
  });
}

// ---- Model Exchange -------------------------------------------------------------------------

fmi2Status fmi2EnterEventMode(fmi2Component c) {
  return guarded(c, "fmi2EnterEventMode", false, [&](Instance& in) {
    requireNotFailed(in);
    return fmi2OK;
  });
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
  return guarded(c, "fmi2NewDiscreteStates", false, [&](Instance& in) {
    requireNotFailed(in);
    if (!info) fail("fmi2EventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
  });
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
  return guarded(c, "fmi2EnterContinuousTimeMode", false, [&](Instance& in) {
    requireNotFailed(in);
    return fmi2OK;
  });
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                                       fmi2Boolean* enterEventMode,
                                       fmi2Boolean* terminateSimulation) {
  return guarded(c, "fmi2CompletedIntegratorStep", false, [&](Instance& in) {
    requireNotFailed(in);
    if (!enterEventMode || !terminateSimulation) fail("an output argument is NULL");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
  });
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
  return guarded(c, "fmi2SetTime", false, [&](Instance& in) {
    requireNotFailed(in);
    if (!std::isfinite(time)) fail("time = " + number(time) + " must be finite");
    in.t = time;
    return fmi2OK;
  });
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  return guarded(c, "fmi2SetContinuousStates", false, [&](Instance& in) {
    requireNotFailed(in);
    if (in.cosim) fail("a Model Exchange function, called on a Co-Simulation instance");
    if (nx != static_cast<size_t>(kNx))
      fail("nx = " + std::to_string(nx) + ", the FMU has 8 states");
    requireArray(x, nx, "x");
    for (int i = 0; i < kNx; ++i) in.x[i] = x[i];  // checked where they are used
    return fmi2OK;
  });
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
  return guarded(c, "fmi2GetDerivatives", false, [&](Instance& in) {
    requireNotFailed(in);
    if (nx != static_cast<size_t>(kNx))
      fail("nx = " + std::to_string(nx) + ", the FMU has 8 states");
    requireArray(derivatives, nx, "derivatives");
    evaluate(in, false);
    for (int i = 0; i < kNx; ++i) derivatives[i] = in.data.f[i];
    return fmi2OK;
  });
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real[], size_t ni) {
  return guarded(c, "fmi2GetEventIndicators", false, [&](Instance&) {
    if (ni != 0) fail("ni = " + std::to_string(ni) + ", the FMU has no event indicators");
    return fmi2OK;
  });
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  return guarded(c, "fmi2GetContinuousStates", false, [&](Instance& in) {
    if (nx != static_cast<size_t>(kNx))
      fail("nx = " + std::to_string(nx) + ", the FMU has 8 states");
    requireArray(x, nx, "x");
    for (int i = 0; i < kNx; ++i) x[i] = in.x[i];
    return fmi2OK;
  });
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
  return guarded(c, "fmi2GetNominalsOfContinuousStates", false, [&](Instance&) {
    if (nx != static_cast<size_t>(kNx))
      fail("nx = " + std::to_string(nx) + ", the FMU has 8 states");
    requireArray(x_nominal, nx, "x_nominal");
    for (size_t i = 0; i < nx; ++i) x_nominal[i] = 1.0;
    return fmi2OK;
  });
}

// ---- Co-Simulation --------------------------------------------------------------------------

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                       const fmi2Integer[], const fmi2Real[]) {
  return guarded(c, "fmi2SetRealInputDerivatives", false, [](Instance&) -> fmi2Status {
    fail("not supported (canInterpolateInputs=false: the input is held over each step)");
  });
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference[], size_t,
                                        const fmi2Integer[], fmi2Real[]) {
  return guarded(c, "fmi2GetRealOutputDerivatives", false, [](Instance&) -> fmi2Status {
    fail("not supported (maxOutputDerivativeOrder=0)");
  });
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/) {
  return guarded(c, "fmi2DoStep", false, [&](Instance& in) {
    if (!in.cosim) fail("a Co-Simulation function, called on a Model Exchange instance");
    if (in.phase != Phase::running)
      fail(std::string("not allowed in phase ") + phaseName(in.phase));
    const double t0 = currentCommunicationPoint, h = communicationStepSize;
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
    return fmi2OK;
  });
}

fmi2Status fmi2CancelStep(fmi2Component c) {
  return guarded(c, "fmi2CancelStep", false, [](Instance&) -> fmi2Status {
    fail("not supported: fmi2DoStep always completes before returning");
  });
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind, fmi2Status*) {
  return guarded(c, "fmi2GetStatus", false, [](Instance&) -> fmi2Status {
    fail("not supported: fmi2DoStep is never asynchronous");
  });
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
  return guarded(c, "fmi2GetRealStatus", false, [&](Instance& in) {
    if (s != fmi2LastSuccessfulTime || !value)
      fail("only fmi2LastSuccessfulTime is available, into a non-NULL value");
    *value = in.t;
    return fmi2OK;
  });
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind, fmi2Integer*) {
  return guarded(c, "fmi2GetIntegerStatus", false,
                 [](Instance&) -> fmi2Status { fail("no integer status is available"); });
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
  return guarded(c, "fmi2GetBooleanStatus", false, [&](Instance&) {
    if (s != fmi2Terminated || !value)
      fail("only fmi2Terminated is available, into a non-NULL value");
    *value = fmi2False;  // the FMU never asks to end the simulation
    return fmi2OK;
  });
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind, fmi2String*) {
  return guarded(c, "fmi2GetStringStatus", false,
                 [](Instance&) -> fmi2Status { fail("no string status is available"); });
}

}  // extern "C"
