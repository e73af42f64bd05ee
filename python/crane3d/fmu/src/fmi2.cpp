// crane3d as an FMI 2.0 FMU (Model Exchange and Co-Simulation in one binary).
//
// Compiled by `crane3d fmu` (python/crane3d/fmu/build.py) against the header-only core, with
// a generated crane3d_fmu_config.h that holds the GUID, the parameter defaults and the value
// references of the modelDescription.xml written next to it; everything the FMI versions
// share is in crane3d_fmu_core.hpp, and each function here is a thin wrapper of it.
// Model Exchange: the derivatives are F(x, u) of CraneModel. Co-Simulation: fmi2DoStep
// integrates with the core's DOP853 (integration/erk.hpp), the input held over the step and
// the step-size controller carried from one communication step to the next, as
// crane3d::simulate does from one control interval to the next.
#include "crane3d_fmu_core.hpp"
#include "fmi2Functions.h"

namespace {

template <class F>
fmi2Status guarded(fmi2Component c, const char* fn, bool fatal_for_instance, F&& body) {
  return guarded<fmi2Status>(c, fn, fatal_for_instance, fmi2Error, std::forward<F>(body));
}

// A call whose body returns nothing: fmi2OK unless it throws (guarded() turns that into the
// error status with the message logged).
template <class F>
fmi2Status call(fmi2Component c, const char* fn, F&& body) {
  return guarded(c, fn, false, [&](Instance& in) {
    body(in);
    return fmi2OK;
  });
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
    const fmi2CallbackFunctions cb = *functions;
    const std::string name = in->name;
    if (cb.logger)
      in->log = [cb, name](int status, const char* category, const char* message) {
        // the logger takes a printf format: a literal '%' must be doubled
        std::string text;
        for (const char* p = message; *p; ++p) {
          text += *p;
          if (*p == '%') text += '%';
        }
        cb.logger(cb.componentEnvironment, name.c_str(), static_cast<fmi2Status>(status), category,
                  text.c_str());
      };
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
  return call(c, "fmi2SetDebugLogging", [&](Instance& in) {
    setDebugLogging(in, loggingOn != fmi2False, nCategories, categories);
  });
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean /*stopTimeDefined*/,
                               fmi2Real /*stopTime*/) {
  return guarded(c, "fmi2SetupExperiment", false, [&](Instance& in) {
    if (in.phase != Phase::instantiated)
      fail(std::string("must be called right after fmi2Instantiate, not in phase ") +
           phaseName(in.phase));
    setTolerance(in, toleranceDefined != fmi2False, tolerance, startTime);
    return fmi2OK;
  });
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  return call(c, "fmi2EnterInitializationMode", [&](Instance& in) { enterInitialization(in); });
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  return guarded(c, "fmi2ExitInitializationMode", true, [&](Instance& in) {
    exitInitialization(in);
    return fmi2OK;
  });
}

fmi2Status fmi2Terminate(fmi2Component c) {
  return call(c, "fmi2Terminate", [&](Instance& in) { terminate(in); });
}

fmi2Status fmi2Reset(fmi2Component c) {
  return call(c, "fmi2Reset", [&](Instance& in) { in.resetValues(); });
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
  return call(c, "fmi2GetReal", [&](Instance& in) { getReals(in, vr, nvr, value); });
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
  return call(c, "fmi2GetInteger",
              [&](Instance& in) { getFrictions(in, vr, nvr, value, "Integer"); });
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
  return call(c, "fmi2GetBoolean", [&](Instance& in) { getActuators(in, vr, nvr, value); });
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
  return call(c, "fmi2SetReal", [&](Instance& in) { setReals(in, vr, nvr, value); });
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
  return call(c, "fmi2SetInteger",
              [&](Instance& in) { setFrictions(in, vr, nvr, value, "Integer"); });
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
  return call(c, "fmi2SetBoolean", [&](Instance& in) { setActuators(in, vr, nvr, value); });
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

// From the analytic Jacobian (directionalDerivative in crane3d_fmu_core.hpp).
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
  return call(c, "fmi2GetDirectionalDerivative", [&](Instance& in) {
    directionalDerivative(in, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
  });
}

// ---- Model Exchange -------------------------------------------------------------------------

fmi2Status fmi2EnterEventMode(fmi2Component c) {
  return call(c, "fmi2EnterEventMode", [&](Instance& in) { requireNotFailed(in); });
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
  return call(c, "fmi2EnterContinuousTimeMode", [&](Instance& in) { requireNotFailed(in); });
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                                       fmi2Boolean* enterEventMode,
                                       fmi2Boolean* terminateSimulation) {
  return call(c, "fmi2CompletedIntegratorStep", [&](Instance& in) {
    completedIntegratorStep(in, enterEventMode, terminateSimulation);
  });
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
  return call(c, "fmi2SetTime", [&](Instance& in) { setTime(in, time); });
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  return call(c, "fmi2SetContinuousStates", [&](Instance& in) { setContinuousStates(in, x, nx); });
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
  return call(c, "fmi2GetDerivatives", [&](Instance& in) { getDerivatives(in, derivatives, nx); });
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real[], size_t ni) {
  return call(c, "fmi2GetEventIndicators", [&](Instance&) { requireNoEventIndicators(ni); });
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  return call(c, "fmi2GetContinuousStates", [&](Instance& in) { getContinuousStates(in, x, nx); });
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
  return call(c, "fmi2GetNominalsOfContinuousStates",
              [&](Instance&) { getNominals(x_nominal, nx); });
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
  return call(c, "fmi2DoStep",
              [&](Instance& in) { doStep(in, currentCommunicationPoint, communicationStepSize); });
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
