// crane3d: RAII owners of the SUNDIALS C objects and the small shims over the SUNDIALS C
// API that the CVODES back end uses (what differs between SUNDIALS versions, the context and
// the error sink among it, is in sundials_compat.hpp). Nothing here knows the model.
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

#include "crane3d/sim/cvodes/sundials_compat.hpp"
#include "crane3d/sim/cvodes/sundials_fixed.hpp"
#include "crane3d/sim/types.hpp"

namespace crane3d {
namespace detail {

// ---- RAII for the SUNDIALS C objects ----------------------------------------------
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
using NVectorPtr = std::unique_ptr<std::remove_pointer_t<N_Vector>, NVectorDeleter>;
using MatrixPtr = std::unique_ptr<std::remove_pointer_t<SUNMatrix>, MatrixDeleter>;
using LinSolPtr = std::unique_ptr<std::remove_pointer_t<SUNLinearSolver>, LinSolDeleter>;
using CvodePtr = std::unique_ptr<void, CvodeDeleter>;

template <int N>
NVectorPtr makeVector(SUNContext ctx, bool fixed) {
  N_Vector v = fixed ? newFixedVector<N>(ctx) : N_VNew_Serial(N, ctx);
  if (!v) throw std::bad_alloc();
  return NVectorPtr(v);
}

template <int N>
MatrixPtr makeMatrix(SUNContext ctx, bool fixed) {
  SUNMatrix A = fixed ? newFixedMatrix<N>(ctx) : SUNDenseMatrix(N, N, ctx);
  if (!A) throw std::bad_alloc();
  return MatrixPtr(A);
}

template <int N>
LinSolPtr makeLinearSolver(N_Vector y, SUNMatrix A, SUNContext ctx, bool fixed) {
  SUNLinearSolver s = fixed ? FixedLuSolver<N>::create(ctx) : SUNLinSol_Dense(y, A, ctx);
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

}  // namespace detail
}  // namespace crane3d
