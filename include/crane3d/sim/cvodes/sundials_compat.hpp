// crane3d: the one place that knows which SUNDIALS it is built against (6.4+ or 7.x).
// Everything that differs between the two is here: the context factory, the real and
// boolean types, where the solver's error messages go and the linear solvers' success
// code. The rest of the CVODES back end uses only what this header defines.
//
// Errors: 6.x reports them (and warnings) through a handler set on each CVODES memory,
// which CVodeCreateB copies into the backward problems; 7.x through handlers pushed on the
// context, and warnings through the context's logger (which by default prints errors on
// stderr and warnings on stdout). Both end up in one ErrorSink per context, and nothing is
// printed by either version.
#pragma once

#include <cvodes/cvodes.h>
#include <sundials/sundials_config.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_linearsolver.h>
#include <sundials/sundials_types.h>

#if SUNDIALS_VERSION_MAJOR >= 7
#include <sundials/sundials_errors.h>
#include <sundials/sundials_logger.h>
#endif

#include <memory>
#include <string>
#include <type_traits>

#include "crane3d/sim/types.hpp"  // SolverError

#if SUNDIALS_VERSION_MAJOR < 6 || (SUNDIALS_VERSION_MAJOR == 6 && SUNDIALS_VERSION_MINOR < 4) || \
    SUNDIALS_VERSION_MAJOR > 7
#error "crane3d's CVODES back end needs SUNDIALS 6.4 or later of 6.x, or 7.x"
#endif

namespace crane3d {
namespace detail {
namespace sundials {

constexpr int kMajorVersion = SUNDIALS_VERSION_MAJOR;

using Real = sunrealtype;
using Bool = sunbooleantype;
// The kernels and callbacks map SUNDIALS arrays as Eigen double vectors.
static_assert(std::is_same<Real, double>::value,
              "crane3d needs SUNDIALS built in double precision");

// What a linear solver's initialize, setup, solve and free return on success.
#if SUNDIALS_VERSION_MAJOR >= 7
constexpr int kLinSolSuccess = SUN_SUCCESS;
#else
constexpr int kLinSolSuccess = SUNLS_SUCCESS;
#endif

}  // namespace sundials

// The solver's messages since the last clear(), joined with "; " (the adjoint module reports
// a backward failure twice: the cause, then a summary). Warnings are not kept: they do not
// stop the solver.
struct ErrorSink {
  std::string last;
  void clear() { last.clear(); }
  // Called from inside SUNDIALS: must not throw (a message lost to a failed allocation is
  // better than an exception through C frames).
  void add(const char* module, const char* function, const char* msg) noexcept {
    try {
      std::string m = module ? std::string(module) + "::" : std::string();
      m += function ? function : "";
      m += ": ";
      m += msg ? msg : "";
      last = last.empty() ? std::move(m) : last + "; " + m;
    } catch (...) {
    }
  }
};

namespace sundials {

#if SUNDIALS_VERSION_MAJOR >= 7

inline void contextErrorHandler(int, const char* func, const char*, const char* msg,
                                SUNErrCode code, void* sink, SUNContext) noexcept {
  static_cast<ErrorSink*>(sink)->add(nullptr, func, msg ? msg : SUNGetErrMsg(code));
}

struct LoggerDeleter {
  void operator()(SUNLogger l) const { SUNLogger_Destroy(&l); }
};

// One logger for every context, its error and warning streams sent to the null device: 7.x
// has no portable way to turn a stream off (an empty file name leaves it as it is), and
// opening the null device once per context would cost a file open per integration. The
// contexts do not own it (SUNContext_SetLogger), so freeing them leaves it alone; its
// streams are only written with fprintf, which locks the stream, so threads may share it.
inline SUNLogger quietLogger() {
#ifdef _WIN32
  static const char* const kNull = "NUL";
#else
  static const char* const kNull = "/dev/null";
#endif
  static const std::unique_ptr<SUNLogger_, LoggerDeleter> logger = [] {
    SUNLogger l = nullptr;
    if (SUNLogger_Create(SUN_COMM_NULL, 0, &l) != SUN_SUCCESS || !l)
      throw SolverError(-1, "SUNLogger_Create", 0.0, "could not create a SUNDIALS logger");
    std::unique_ptr<SUNLogger_, LoggerDeleter> owned(l);
    if (SUNLogger_SetErrorFilename(l, kNull) != SUN_SUCCESS ||
        SUNLogger_SetWarningFilename(l, kNull) != SUN_SUCCESS)
      throw SolverError(-1, "SUNLogger_SetWarningFilename", 0.0,
                        std::string("could not send SUNDIALS' log to ") + kNull);
    return owned;
  }();
  return logger.get();
}

#else

inline void memoryErrorHandler(int code, const char* module, const char* function, char* msg,
                               void* sink) noexcept {
  if (code == CV_WARNING) return;
  static_cast<ErrorSink*>(sink)->add(module, function, msg);
}

#endif

}  // namespace sundials

struct ContextDeleter {
  void operator()(SUNContext c) const { SUNContext_Free(&c); }
};
using ContextPtr = std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter>;

// A SUNDIALS context (no MPI). With a sink, the errors of everything created on it that is
// attached with attachErrorSink go to the sink (7.x: everything created on it); the sink must
// outlive the context. Nothing is printed either way.
inline ContextPtr makeContext(ErrorSink* sink = nullptr) {
  SUNContext raw = nullptr;
#if SUNDIALS_VERSION_MAJOR >= 7
  const bool created = SUNContext_Create(SUN_COMM_NULL, &raw) == SUN_SUCCESS && raw;
#else
  const bool created = SUNContext_Create(nullptr, &raw) == 0 && raw;
#endif
  if (!created)
    throw SolverError(-1, "SUNContext_Create", 0.0, "could not create a SUNDIALS context");
  ContextPtr ctx(raw);
#if SUNDIALS_VERSION_MAJOR >= 7
  // the default handler formats every error into the logger; without a sink they are dropped
  if (SUNContext_ClearErrHandlers(raw) != SUN_SUCCESS ||
      (sink && SUNContext_PushErrHandler(raw, &sundials::contextErrorHandler, sink) != SUN_SUCCESS))
    throw SolverError(-1, "SUNContext_PushErrHandler", 0.0,
                      "could not set the SUNDIALS error handler");
  if (SUNContext_SetLogger(raw, sundials::quietLogger()) != SUN_SUCCESS)
    throw SolverError(-1, "SUNContext_SetLogger", 0.0, "could not set the SUNDIALS logger");
#else
  (void)sink;
#endif
  return ctx;
}

// Sends the errors of a CVODES memory (and of the backward problems created from it later)
// to sink; the flag of the call (CV_SUCCESS, or < 0). 7.x: already done by the context.
inline int attachErrorSink(void* cvode_mem, ErrorSink& sink) {
#if SUNDIALS_VERSION_MAJOR >= 7
  (void)cvode_mem;
  (void)sink;
  return CV_SUCCESS;
#else
  return CVodeSetErrHandlerFn(cvode_mem, &sundials::memoryErrorHandler, &sink);
#endif
}

}  // namespace detail
}  // namespace crane3d
