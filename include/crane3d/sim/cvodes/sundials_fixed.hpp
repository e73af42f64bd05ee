// crane3d: fixed-size kernels for SUNDIALS serial vectors and an Eigen LU linear solver.
//
// Why this exists: on the 8-state crane, CVODES spends ~54% of its time in the generic
// serial N_Vector operations (run-time length loops behind two calls each) and ~19% in
// the generic dense LU, against ~5% in the model itself. The vectors stay SUNDIALS serial
// vectors (same content layout, so every serial-specific routine in SUNDIALS still works);
// only the operation table is replaced by kernels whose length is a compile-time constant.
// Clones copy the table, so everything CVODES allocates from a vector uses them too.
// A clone is one allocation (vector, operation table, content and data together) instead
// of the serial module's four: the adjoint tapes clone some 40,000 vectors per gradient.
// Operations not replaced (constraint masks, inverse tests, vector arrays) keep the serial
// implementation. tests/test_cvodes.cpp checks each kernel against the serial original.
#pragma once

#include <nvector/nvector_serial.h>
#include <sundials/sundials_linearsolver.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <cmath>
#include <memory>
#include <new>

#include "crane3d/sim/cvodes/sundials_compat.hpp"

namespace crane3d {
namespace detail {

template <int N>
struct FixedVectorOps {
  using Vec = Eigen::Matrix<double, N, 1>;
  static Eigen::Map<Vec> m(N_Vector v) { return Eigen::Map<Vec>(NV_DATA_S(v)); }

  // Coefficient-wise: aliasing of z with x or y is safe.
  static void linearSum(double a, N_Vector x, double b, N_Vector y, N_Vector z) {
    m(z) = a * m(x) + b * m(y);
  }
  static void constant(double c, N_Vector z) { m(z).setConstant(c); }
  static void prod(N_Vector x, N_Vector y, N_Vector z) { m(z) = m(x).cwiseProduct(m(y)); }
  static void div(N_Vector x, N_Vector y, N_Vector z) { m(z) = m(x).cwiseQuotient(m(y)); }
  static void scale(double c, N_Vector x, N_Vector z) { m(z) = c * m(x); }
  static void abs(N_Vector x, N_Vector z) { m(z) = m(x).cwiseAbs(); }
  static void inv(N_Vector x, N_Vector z) { m(z) = m(x).cwiseInverse(); }
  static void addConst(N_Vector x, double b, N_Vector z) { m(z) = m(x).array() + b; }
  static double dot(N_Vector x, N_Vector y) { return m(x).dot(m(y)); }
  static double maxNorm(N_Vector x) { return m(x).cwiseAbs().maxCoeff(); }
  static double wSqrSum(N_Vector x, N_Vector w) { return m(x).cwiseProduct(m(w)).squaredNorm(); }
  static double wSqrSumMask(N_Vector x, N_Vector w, N_Vector id) {
    return (m(id).array() > 0.0).select(m(x).cwiseProduct(m(w)).array().square(), 0.0).sum();
  }
  static double wrmsNorm(N_Vector x, N_Vector w) { return std::sqrt(wSqrSum(x, w) / N); }
  static double wrmsNormMask(N_Vector x, N_Vector w, N_Vector id) {
    return std::sqrt(wSqrSumMask(x, w, id) / N);
  }
  static double min(N_Vector x) { return m(x).minCoeff(); }
  static double wl2Norm(N_Vector x, N_Vector w) { return std::sqrt(wSqrSum(x, w)); }
  static double l1Norm(N_Vector x) { return m(x).cwiseAbs().sum(); }
  static void compare(double c, N_Vector x, N_Vector z) {
    m(z) = (m(x).array().abs() >= c).select(Vec::Ones(), Vec::Zero());
  }
  // z = sum_i c_i X_i; z may be X[0].
  static int linearCombination(int nv, double* c, N_Vector* X, N_Vector z) {
    Vec acc = c[0] * m(X[0]);
    for (int i = 1; i < nv; ++i) acc += c[i] * m(X[i]);
    m(z) = acc;
    return 0;
  }
  // Z_i = a_i x + Y_i; Z_i may be Y_i (or x: x is read once first).
  static int scaleAddMulti(int nv, double* a, N_Vector x, N_Vector* Y, N_Vector* Z) {
    const Vec xv = m(x);
    for (int i = 0; i < nv; ++i) m(Z[i]) = a[i] * xv + m(Y[i]);
    return 0;
  }
  static int dotProdMulti(int nv, N_Vector x, N_Vector* Y, double* d) {
    for (int i = 0; i < nv; ++i) d[i] = m(x).dot(m(Y[i]));
    return 0;
  }

  // vector, serial content and data in one block; v comes first so the block's address
  // is the vector's. All fixed vectors of length N share one operation table (SUNDIALS
  // reads it, CVODES never changes a vector's table).
  struct Block {
    _generic_N_Vector v;
    _N_VectorContent_Serial content;
    double data[N];
  };
  static N_Vector cloneBlock(N_Vector w, bool with_data) {
    Block* b = new (std::nothrow) Block;
    if (!b) return nullptr;
    b->v.ops = w->ops;
    b->v.content = &b->content;
    b->v.sunctx = w->sunctx;
    b->content.length = N;
    b->content.own_data = SUNFALSE;  // the data lives in the block
    b->content.data = with_data ? b->data : nullptr;
    return &b->v;
  }
  static N_Vector clone(N_Vector w) { return cloneBlock(w, true); }
  static N_Vector cloneEmpty(N_Vector w) { return cloneBlock(w, false); }
  static void destroy(N_Vector v) { delete reinterpret_cast<Block*>(v); }

  // The shared table: the serial module's, with the kernels above put in.
  static N_Vector_Ops table(SUNContext ctx) {
    static const std::unique_ptr<_generic_N_Vector_Ops> t = [ctx] {
      std::unique_ptr<_generic_N_Vector_Ops> o(new _generic_N_Vector_Ops);
      N_Vector proto = N_VNewEmpty_Serial(N, ctx);
      if (!proto) throw std::bad_alloc();
      *o = *proto->ops;
      N_VDestroy_Serial(proto);
      install(o.get());
      return o;
    }();
    return t.get();
  }

  static void install(N_Vector_Ops o) {
    o->nvclone = &clone;
    o->nvcloneempty = &cloneEmpty;
    o->nvdestroy = &destroy;
    o->nvlinearsum = &linearSum;
    o->nvconst = &constant;
    o->nvprod = &prod;
    o->nvdiv = &div;
    o->nvscale = &scale;
    o->nvabs = &abs;
    o->nvinv = &inv;
    o->nvaddconst = &addConst;
    o->nvdotprod = &dot;
    o->nvmaxnorm = &maxNorm;
    o->nvwrmsnorm = &wrmsNorm;
    o->nvwrmsnormmask = &wrmsNormMask;
    o->nvmin = &min;
    o->nvwl2norm = &wl2Norm;
    o->nvl1norm = &l1Norm;
    o->nvcompare = &compare;
    o->nvlinearcombination = &linearCombination;
    o->nvscaleaddmulti = &scaleAddMulti;
    o->nvdotprodmulti = &dotProdMulti;
    o->nvdotprodlocal = &dot;
    o->nvmaxnormlocal = &maxNorm;
    o->nvminlocal = &min;
    o->nvl1normlocal = &l1Norm;
    o->nvwsqrsumlocal = &wSqrSum;
    o->nvwsqrsummasklocal = &wSqrSumMask;
  }
};

// A serial vector of length N with the fixed-size kernels; nullptr if out of memory.
template <int N>
N_Vector newFixedVector(SUNContext ctx) {
  _generic_N_Vector shape{};
  shape.ops = FixedVectorOps<N>::table(ctx);
  shape.sunctx = ctx;
  N_Vector v = FixedVectorOps<N>::clone(&shape);
  if (v) N_VConst(0.0, v);
  return v;
}

// Fixed-size kernels for the SUNDIALS dense matrix that holds J and M = I - gamma J:
// CVODES copies the saved Jacobian and adds the identity at every linear-solver setup.
template <int N>
struct FixedMatrixOps {
  using Mat = Eigen::Matrix<double, N, N>;
  static Eigen::Map<Mat> m(SUNMatrix A) { return Eigen::Map<Mat>(SUNDenseMatrix_Data(A)); }
  static int zero(SUNMatrix A) {
    m(A).setZero();
    return 0;
  }
  static int copy(SUNMatrix A, SUNMatrix B) {  // B = A
    m(B) = m(A);
    return 0;
  }
  static int scaleAdd(double c, SUNMatrix A, SUNMatrix B) {  // A = c A + B
    m(A) = c * m(A) + m(B);
    return 0;
  }
  static int scaleAddI(double c, SUNMatrix A) {  // A = c A + I
    m(A) *= c;
    m(A).diagonal().array() += 1.0;
    return 0;
  }
  static SUNMatrix clone(SUNMatrix A) {  // CVODES keeps a clone as the saved Jacobian
    SUNMatrix B = SUNDenseMatrix(N, N, A->sunctx);
    if (B) install(B);
    return B;
  }
  static void install(SUNMatrix A) {
    A->ops->clone = &clone;
    A->ops->zero = &zero;
    A->ops->copy = &copy;
    A->ops->scaleadd = &scaleAdd;
    A->ops->scaleaddi = &scaleAddI;
  }
};

// A SUNDIALS dense N x N matrix with the fixed-size kernels; nullptr if out of memory.
template <int N>
SUNMatrix newFixedMatrix(SUNContext ctx) {
  SUNMatrix A = SUNDenseMatrix(N, N, ctx);
  if (A) FixedMatrixOps<N>::install(A);
  return A;
}

// Direct solver for the N x N Newton matrix M = I - gamma J that CVODES forms in a
// SUNDIALS dense matrix: partial-pivoting LU at compile-time size.
template <int N>
struct FixedLuSolver {
  using Mat = Eigen::Matrix<double, N, N>;
  using Vec = Eigen::Matrix<double, N, 1>;
  struct Content {
    Eigen::PartialPivLU<Mat> lu;
    long last_flag = 0;
  };
  static Content& content(SUNLinearSolver S) { return *static_cast<Content*>(S->content); }

  static SUNLinearSolver_Type type(SUNLinearSolver) { return SUNLINEARSOLVER_DIRECT; }
  static SUNLinearSolver_ID id(SUNLinearSolver) { return SUNLINEARSOLVER_CUSTOM; }
  static int initialize(SUNLinearSolver) { return sundials::kLinSolSuccess; }
  static int setup(SUNLinearSolver S, SUNMatrix A) {
    Content& c = content(S);
    c.lu.compute(Eigen::Map<const Mat>(SUNDenseMatrix_Data(A)));
    // A zero pivot is a recoverable failure: CVODES retries with a smaller step.
    const Vec d = c.lu.matrixLU().diagonal();
    for (int i = 0; i < N; ++i)
      if (d[i] == 0.0 || !std::isfinite(d[i])) return static_cast<int>(c.last_flag = i + 1);
    c.last_flag = 0;
    return sundials::kLinSolSuccess;
  }
  static int solve(SUNLinearSolver S, SUNMatrix, N_Vector x, N_Vector b, double) {
    Eigen::Map<Vec>(NV_DATA_S(x)) = content(S).lu.solve(Eigen::Map<const Vec>(NV_DATA_S(b)));
    return sundials::kLinSolSuccess;
  }
  static sunindextype lastFlag(SUNLinearSolver S) { return content(S).last_flag; }
  static int free(SUNLinearSolver S) {
    if (!S) return sundials::kLinSolSuccess;
    delete static_cast<Content*>(S->content);
    S->content = nullptr;
    SUNLinSolFreeEmpty(S);
    return sundials::kLinSolSuccess;
  }

  // nullptr if out of memory.
  static SUNLinearSolver create(SUNContext ctx) {
    SUNLinearSolver S = SUNLinSolNewEmpty(ctx);
    if (!S) return nullptr;
    S->content = new (std::nothrow) Content();
    if (!S->content) {
      SUNLinSolFreeEmpty(S);
      return nullptr;
    }
    S->ops->gettype = &type;
    S->ops->getid = &id;
    S->ops->initialize = &initialize;
    S->ops->setup = &setup;
    S->ops->solve = &solve;
    S->ops->lastflag = &lastFlag;
    S->ops->free = &free;
    return S;
  }
};

}  // namespace detail
}  // namespace crane3d
