// crane3d as an FMI 3.0 FMU (Model Exchange and Co-Simulation in one binary): the FMI 3.0
// interface over crane3d_fmu_core.hpp, which the FMI 2.0 one (fmi2.cpp) shares; each
// function here is a thin wrapper of it, besides what FMI 3.0 alone has.
//
// Model Exchange: after initialisation the FMU is in Event Mode (there are no events: every
// update is empty), then in Continuous-Time Mode with F(x, u) as the state derivatives.
// Co-Simulation (event mode not used): fmi3DoStep integrates with the core's DOP853, the
// input held over the step, never returning early. Everything FMI 3.0 adds beyond that
// (clocks, arrays, binary and string variables, configuration mode, FMU states, adjoint
// derivatives, scheduled execution) is refused with fmi3Error and a logged message.
#include "crane3d_fmu_core.hpp"
#include "fmi3Functions.h"

namespace {

template <class F>
fmi3Status guarded(fmi3Instance c, const char* fn, bool fatal_for_instance, F&& body) {
  return guarded<fmi3Status>(c, fn, fatal_for_instance, fmi3Error, std::forward<F>(body));
}

// A call whose body returns nothing: fmi3OK unless it throws (guarded() turns that into the
// error status with the message logged).
template <class F>
fmi3Status call(fmi3Instance c, const char* fn, F&& body) {
  return guarded(c, fn, false, [&](Instance& in) {
    body(in);
    return fmi3OK;
  });
}

fmi3Status unsupported(fmi3Instance c, const char* fn, const char* why) {
  return guarded(c, fn, false, [&](Instance&) -> fmi3Status { fail(why); });
}

void requireScalars(size_t nvr, size_t nValues) {
  if (nValues != nvr)
    fail("nValues = " + std::to_string(nValues) + " for " + std::to_string(nvr) +
         " value references: every variable of this FMU is a scalar");
}

fmi3Instance instantiate(fmi3String instanceName, fmi3String token, bool cosim,
                         fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                         fmi3LogMessageCallback logMessage) {
  auto early = [&](const char* msg) {
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", msg);
    return nullptr;
  };
  if (!instanceName) return early("fmi3Instantiate: instanceName is NULL");
  if (!token || std::strcmp(token, kGuid) != 0)
    return early(
        "fmi3Instantiate: the instantiationToken does not match this binary's "
        "(modelDescription.xml and binary come from different builds)");
  try {
    auto in = std::make_unique<Instance>();
    in->name = instanceName;
    in->cosim = cosim;
    in->logging = loggingOn;
    in->has_time = true;
    if (logMessage)
      in->log = [logMessage, env](int status, const char* category, const char* message) {
        logMessage(env, static_cast<fmi3Status>(status), category, message);
      };
    return in.release();
  } catch (...) {
    return early("fmi3Instantiate: out of memory");
  }
}

}  // namespace

extern "C" {

const char* fmi3GetVersion(void) {
  return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
  return call(c, "fmi3SetDebugLogging",
              [&](Instance& in) { setDebugLogging(in, loggingOn, nCategories, categories); });
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String /*resourcePath*/, fmi3Boolean /*visible*/,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
  return instantiate(instanceName, instantiationToken, false, loggingOn, instanceEnvironment,
                     logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String /*resourcePath*/,
    fmi3Boolean /*visible*/, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean /*earlyReturnAllowed*/, const fmi3ValueReference /*requiredIntermediate*/[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback /*intermediateUpdate*/) {
  if (eventModeUsed || nRequiredIntermediateVariables > 0) {
    if (logMessage)
      logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                 "fmi3InstantiateCoSimulation: the FMU has no events and no intermediate "
                 "variables (eventModeUsed and requiredIntermediateVariables must be off)");
    return nullptr;
  }
  return instantiate(instanceName, instantiationToken, true, loggingOn, instanceEnvironment,
                     logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String /*instanceName*/, fmi3String /*instantiationToken*/, fmi3String /*resourcePath*/,
    fmi3Boolean /*visible*/, fmi3Boolean /*loggingOn*/, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback, fmi3LockPreemptionCallback,
    fmi3UnlockPreemptionCallback) {
  if (logMessage)
    logMessage(instanceEnvironment, fmi3Error, "logStatusError",
               "fmi3InstantiateScheduledExecution: the FMU offers Model Exchange and "
               "Co-Simulation only");
  return nullptr;
}

void fmi3FreeInstance(fmi3Instance c) {
  delete static_cast<Instance*>(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean /*stopTimeDefined*/, fmi3Float64 /*stopTime*/) {
  return guarded(c, "fmi3EnterInitializationMode", false, [&](Instance& in) {
    if (in.phase != Phase::instantiated)
      fail(std::string("not allowed in phase ") + phaseName(in.phase));
    setTolerance(in, toleranceDefined, tolerance, startTime);
    enterInitialization(in);
    return fmi3OK;
  });
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
  return guarded(c, "fmi3ExitInitializationMode", true, [&](Instance& in) {
    exitInitialization(in);
    return fmi3OK;
  });
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
  return call(c, "fmi3EnterEventMode", [&](Instance& in) { requireNotFailed(in); });
}

fmi3Status fmi3Terminate(fmi3Instance c) {
  return call(c, "fmi3Terminate", [&](Instance& in) { terminate(in); });
}

fmi3Status fmi3Reset(fmi3Instance c) {
  return call(c, "fmi3Reset", [&](Instance& in) { in.resetValues(); });
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
  return call(c, "fmi3GetFloat64", [&](Instance& in) {
    requireScalars(nvr, nValues);
    getReals(in, vr, nvr, values);
  });
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
  return call(c, "fmi3SetFloat64", [&](Instance& in) {
    requireScalars(nvr, nValues);
    setReals(in, vr, nvr, values);
  });
}

// friction is an enumeration: Int64 in FMI 3.0
fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int64 values[], size_t nValues) {
  return call(c, "fmi3GetInt64", [&](Instance& in) {
    requireScalars(nvr, nValues);
    getFrictions(in, vr, nvr, values, "Int64 or Enumeration");
  });
}

fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int64 values[], size_t nValues) {
  return call(c, "fmi3SetInt64", [&](Instance& in) {
    requireScalars(nvr, nValues);
    setFrictions(in, vr, nvr, values, "Int64 or Enumeration");
  });
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
  return call(c, "fmi3GetBoolean", [&](Instance& in) {
    requireScalars(nvr, nValues);
    getActuators(in, vr, nvr, values);
  });
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
  return call(c, "fmi3SetBoolean", [&](Instance& in) {
    requireScalars(nvr, nValues);
    setActuators(in, vr, nvr, values);
  });
}

// The types the FMU has no variable of: only an empty request succeeds.
#define CRANE3D_NO_VARIABLES(Name, Value)                                                      \
  fmi3Status fmi3Get##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, Value[], \
                           size_t) {                                                           \
    return guarded(c, "fmi3Get" #Name, false, [&](Instance&) {                                 \
      if (nvr > 0 && vr)                                                                       \
        fail("no " #Name " variable has value reference " + std::to_string(vr[0]));            \
      if (nvr > 0) fail("valueReferences is NULL");                                            \
      return fmi3OK;                                                                           \
    });                                                                                        \
  }                                                                                            \
  fmi3Status fmi3Set##Name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,          \
                           const Value[], size_t) {                                            \
    return guarded(c, "fmi3Set" #Name, false, [&](Instance&) {                                 \
      if (nvr > 0 && vr)                                                                       \
        fail("no " #Name " variable has value reference " + std::to_string(vr[0]));            \
      if (nvr > 0) fail("valueReferences is NULL");                                            \
      return fmi3OK;                                                                           \
    });                                                                                        \
  }

CRANE3D_NO_VARIABLES(Float32, fmi3Float32)
CRANE3D_NO_VARIABLES(Int8, fmi3Int8)
CRANE3D_NO_VARIABLES(UInt8, fmi3UInt8)
CRANE3D_NO_VARIABLES(Int16, fmi3Int16)
CRANE3D_NO_VARIABLES(UInt16, fmi3UInt16)
CRANE3D_NO_VARIABLES(Int32, fmi3Int32)
CRANE3D_NO_VARIABLES(UInt32, fmi3UInt32)
CRANE3D_NO_VARIABLES(UInt64, fmi3UInt64)
CRANE3D_NO_VARIABLES(String, fmi3String)
#undef CRANE3D_NO_VARIABLES

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference[], size_t nvr, size_t[],
                         fmi3Binary[], size_t) {
  return nvr == 0 && c ? fmi3OK : unsupported(c, "fmi3GetBinary", "the FMU has no Binary variable");
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference[], size_t nvr, const size_t[],
                         const fmi3Binary[], size_t) {
  return nvr == 0 && c ? fmi3OK : unsupported(c, "fmi3SetBinary", "the FMU has no Binary variable");
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference[], size_t nvr, fmi3Clock[]) {
  return nvr == 0 && c ? fmi3OK : unsupported(c, "fmi3GetClock", "the FMU has no clock");
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference[], size_t nvr, const fmi3Clock[]) {
  return nvr == 0 && c ? fmi3OK : unsupported(c, "fmi3SetClock", "the FMU has no clock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference, size_t*) {
  return unsupported(c, "fmi3GetNumberOfVariableDependencies",
                     "not provided: the dependencies are in modelDescription.xml");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference, size_t[],
                                       fmi3ValueReference[], size_t[], fmi3DependencyKind[],
                                       size_t) {
  return unsupported(c, "fmi3GetVariableDependencies",
                     "not provided: the dependencies are in modelDescription.xml");
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState*) {
  return unsupported(c, "fmi3GetFMUState", "not supported (canGetAndSetFMUState=false)");
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState) {
  return unsupported(c, "fmi3SetFMUState", "not supported (canGetAndSetFMUState=false)");
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState*) {
  return unsupported(c, "fmi3FreeFMUState", "not supported (canGetAndSetFMUState=false)");
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState, size_t*) {
  return unsupported(c, "fmi3SerializedFMUStateSize", "not supported (canSerializeFMUState=false)");
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState, fmi3Byte[], size_t) {
  return unsupported(c, "fmi3SerializeFMUState", "not supported (canSerializeFMUState=false)");
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte[], size_t, fmi3FMUState*) {
  return unsupported(c, "fmi3DeserializeFMUState", "not supported (canSerializeFMUState=false)");
}

// From the analytic Jacobian (directionalDerivative in crane3d_fmu_core.hpp).
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
  return guarded(c, "fmi3GetDirectionalDerivative", false, [&](Instance& in) {
    if (nSeed != nKnowns || nSensitivity != nUnknowns)
      fail("nSeed must equal nKnowns and nSensitivity nUnknowns (all variables are scalars)");
    directionalDerivative(in, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
    return fmi3OK;
  });
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference[], size_t,
                                    const fmi3ValueReference[], size_t, const fmi3Float64[], size_t,
                                    fmi3Float64[], size_t) {
  return unsupported(c, "fmi3GetAdjointDerivative",
                     "not supported (providesAdjointDerivatives=false)");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
  return unsupported(c, "fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
  return unsupported(c, "fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference[], size_t, fmi3Float64[],
                                  fmi3IntervalQualifier[]) {
  return unsupported(c, "fmi3GetIntervalDecimal", "the FMU has no clock");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference[], size_t, fmi3UInt64[],
                                   fmi3UInt64[], fmi3IntervalQualifier[]) {
  return unsupported(c, "fmi3GetIntervalFraction", "the FMU has no clock");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference[], size_t, fmi3Float64[]) {
  return unsupported(c, "fmi3GetShiftDecimal", "the FMU has no clock");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference[], size_t, fmi3UInt64[],
                                fmi3UInt64[]) {
  return unsupported(c, "fmi3GetShiftFraction", "the FMU has no clock");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference[], size_t,
                                  const fmi3Float64[]) {
  return unsupported(c, "fmi3SetIntervalDecimal", "the FMU has no clock");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference[], size_t,
                                   const fmi3UInt64[], const fmi3UInt64[]) {
  return unsupported(c, "fmi3SetIntervalFraction", "the FMU has no clock");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference[], size_t,
                               const fmi3Float64[]) {
  return unsupported(c, "fmi3SetShiftDecimal", "the FMU has no clock");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference[], size_t,
                                const fmi3UInt64[], const fmi3UInt64[]) {
  return unsupported(c, "fmi3SetShiftFraction", "the FMU has no clock");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
  return call(c, "fmi3EvaluateDiscreteStates", [&](Instance& in) { requireNotFailed(in); });
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime) {
  return guarded(c, "fmi3UpdateDiscreteStates", false, [&](Instance& in) {
    requireNotFailed(in);
    // no discrete states, no events: nothing ever changes here
    for (fmi3Boolean* b :
         {discreteStatesNeedUpdate, terminateSimulation, nominalsOfContinuousStatesChanged,
          valuesOfContinuousStatesChanged, nextEventTimeDefined})
      if (b) *b = false;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
  });
}

// ---- Model Exchange -------------------------------------------------------------------------

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
  return call(c, "fmi3EnterContinuousTimeMode", [&](Instance& in) { requireNotFailed(in); });
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c,
                                       fmi3Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                                       fmi3Boolean* enterEventMode,
                                       fmi3Boolean* terminateSimulation) {
  return call(c, "fmi3CompletedIntegratorStep", [&](Instance& in) {
    completedIntegratorStep(in, enterEventMode, terminateSimulation);
  });
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
  return call(c, "fmi3SetTime", [&](Instance& in) { setTime(in, time); });
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
  return call(c, "fmi3SetContinuousStates", [&](Instance& in) { setContinuousStates(in, x, nx); });
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
  return call(c, "fmi3GetContinuousStateDerivatives",
              [&](Instance& in) { getDerivatives(in, derivatives, nx); });
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64[], size_t ni) {
  return call(c, "fmi3GetEventIndicators", [&](Instance&) { requireNoEventIndicators(ni); });
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
  return call(c, "fmi3GetContinuousStates", [&](Instance& in) { getContinuousStates(in, x, nx); });
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
  return call(c, "fmi3GetNominalsOfContinuousStates",
              [&](Instance&) { getNominals(nominals, nx); });
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t* n) {
  return guarded(c, "fmi3GetNumberOfEventIndicators", false, [&](Instance&) {
    if (!n) fail("nEventIndicators is NULL");
    *n = 0;
    return fmi3OK;
  });
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t* n) {
  return guarded(c, "fmi3GetNumberOfContinuousStates", false, [&](Instance&) {
    if (!n) fail("nContinuousStates is NULL");
    *n = static_cast<size_t>(kNx);
    return fmi3OK;
  });
}

// ---- Co-Simulation --------------------------------------------------------------------------

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
  return call(c, "fmi3EnterStepMode", [&](Instance& in) { requireNotFailed(in); });
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference[], size_t,
                                    const fmi3Int32[], fmi3Float64[], size_t) {
  return unsupported(c, "fmi3GetOutputDerivatives", "not supported (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean /*noSetFMUStatePriorToCurrentPoint*/,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
  return guarded(c, "fmi3DoStep", false, [&](Instance& in) {
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
      fail("an output argument is NULL");
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = in.t;
    doStep(in, currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = in.t;
    return fmi3OK;
  });
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference, fmi3Float64) {
  return unsupported(c, "fmi3ActivateModelPartition", "the FMU offers no Scheduled Execution");
}

}  // extern "C"
