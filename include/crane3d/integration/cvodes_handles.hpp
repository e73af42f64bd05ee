// crane3d: RAII owners of the SUNDIALS C objects, the error sink and the small shims
// over the SUNDIALS 6.x C API that the CVODES back end uses. Nothing here knows the model.
#pragma once

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <Eigen/Core>
#include <cstdlib>
#include <memory>
#include <new>
#include <string>
#include <type_traits>

#include "crane3d/integration/types.hpp"
#include "crane3d/sundials_fixed.hpp"

namespace crane3d {
namespace detail {

// ---- RAII for the SUNDIALS C objects ----------------------------------------------
struct ContextDeleter {
  void operator()(SUNContext c) const { SUNContext_Free(&c); }
};
struct NVectorDeleter {
  void operator()(N_Vector v) const { N_VDestroy(v); }
};
struct MatrixDeleter {
  void operator()(SUNMatrix m) const { SUNMatDestroy(m); }
};
struct LinSolDeleter {
  void operator()(SUNLinearSolver s) const { SUNLinSolFree(s); }
};
struct CvodeDeleter {
  void operator()(void* m) const { CVodeFree(&m); }
};
using ContextPtr = std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter>;
using NVectorPtr = std::unique_ptr<std::remove_pointer_t<N_Vector>, NVectorDeleter>;
using MatrixPtr = std::unique_ptr<std::remove_pointer_t<SUNMatrix>, MatrixDeleter>;
using LinSolPtr = std::unique_ptr<std::remove_pointer_t<SUNLinearSolver>, LinSolDeleter>;
using CvodePtr = std::unique_ptr<void, CvodeDeleter>;

inline ContextPtr makeContext() {
  SUNContext ctx = nullptr;
  if (SUNContext_Create(nullptr, &ctx) != 0 || !ctx)
    throw SolverError(-1, "SUNContext_Create", 0.0, "could not create a SUNDIALS context");
  return ContextPtr(ctx);
}

template <int N>
NVectorPtr makeVector(SUNContext ctx, bool fixed) {
  N_Vector v = fixed ? newFixedVector<N>(ctx) : N_VNew_Serial(N, ctx);
  if (!v) throw std::bad_alloc();
  return NVectorPtr(v);
}

inline MatrixPtr makeMatrix(SUNContext ctx, bool fixed) {
  SUNMatrix A = fixed ? newFixedMatrix<kNx>(ctx) : SUNDenseMatrix(kNx, kNx, ctx);
  if (!A) throw std::bad_alloc();
  return MatrixPtr(A);
}

inline LinSolPtr makeLinearSolver(N_Vector y, SUNMatrix A, SUNContext ctx, bool fixed) {
  SUNLinearSolver s = fixed ? FixedLuSolver<kNx>::create(ctx) : SUNLinSol_Dense(y, A, ctx);
  if (!s) throw std::bad_alloc();
  return LinSolPtr(s);
}

template <int Rows>
Eigen::Map<Eigen::Matrix<double, Rows, 1>> view(N_Vector v) {
  return Eigen::Map<Eigen::Matrix<double, Rows, 1>>(N_VGetArrayPointer(v));
}

inline std::string flagName(int flag) {
  char* name = CVodeGetReturnFlagName(static_cast<long>(flag));
  std::string s = name ? name : "CV_UNKNOWN";
  std::free(name);
  return s;
}

// Collects the solver's messages instead of letting SUNDIALS print them.
struct ErrorSink {
  std::string last;
  static void handler(int code, const char* module, const char* function, char* msg, void* self) {
    auto* sink = static_cast<ErrorSink*>(self);
    if (code == CV_WARNING) return;  // warnings do not stop the solver; keep the error
    // The adjoint module reports a backward failure twice: the cause, then a summary.
    const std::string m = std::string(module ? module : "") + "::" + (function ? function : "") +
                          ": " + (msg ? msg : "");
    sink->last = sink->last.empty() ? m : sink->last + "; " + m;
  }
};

}  // namespace detail
}  // namespace crane3d
