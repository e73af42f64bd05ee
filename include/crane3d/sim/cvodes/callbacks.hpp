// crane3d: the CVODES callbacks (forward F and dF/dx, the running-cost quadrature, the
// adjoint and its quadratures) over a typed per-interval context instead of void* casts.
#pragma once

#include <exception>
#include <limits>

#include "crane3d/sim/cvodes/handles.hpp"

namespace crane3d {
namespace detail {

// What a callback needs; one per control interval.
struct IntervalContext {
  const CraneModel* model = nullptr;
  const Cost* cost = nullptr;
  double horizontal_margin = 0.0;  // SolverOptions::horizontal_margin
  Control u = Control::Zero();
  int k = 0;
  bool param_gradient = true;
  CraneData data;
  State last_x = State::Constant(std::numeric_limits<double>::quiet_NaN());
  bool diff_valid = false;
  bool params_valid = false;
  // forward sensitivities (sensRhs): columns [x0 (sens_x0c) | u (sens_uc) | p (sens_np)]
  int sens_x0c = 0, sens_uc = 0, sens_np = 0;
  const int* sens_params = nullptr;
  DomainStatus domain_failure;
  double domain_failure_t = 0.0;
  std::exception_ptr exception;

  // calc (+ calcDiff) at x unless the last call was at the same x. Returns the callback
  // status: 0, 1 (out of the domain: recoverable, the solver retries with a smaller step)
  // or -1 (inside the horizontal margin: unrecoverable, because retrying there is what
  // made the solver creep towards the singular rope with ever smaller steps).
  int evaluate(double t, const State& x, bool diff) {
    if (!(x == last_x)) {
      DomainStatus st = model->tryCalc(data, x, u);
      int fail = 1;
      if (st) {
        st = horizontalMargin(data, horizontal_margin);
        fail = -1;
      }
      if (!st) {
        domain_failure = st;
        domain_failure_t = t;
        last_x.setConstant(std::numeric_limits<double>::quiet_NaN());
        return fail;
      }
      last_x = x;
      diff_valid = false;
      params_valid = false;
    }
    if (diff && !diff_valid) {
      model->calcDiff(data, x, u);
      diff_valid = true;
    }
    return 0;
  }
};

// Callbacks never let an exception cross the C frames of SUNDIALS: a domain failure is
// a recoverable error (the solver retries with a smaller step), anything else is stored
// and reported as unrecoverable.
template <class Body>
int guarded(IntervalContext& c, Body&& body) noexcept {
  try {
    return body();
  } catch (...) {
    c.exception = std::current_exception();
    return -1;
  }
}

inline int rhs(double t, N_Vector y, N_Vector ydot, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    if (const int st = c.evaluate(t, view<kNx>(y), false)) return st;
    view<kNx>(ydot) = c.data.f;
    return 0;
  });
}

inline int jac(double t, N_Vector y, N_Vector, SUNMatrix J, void* ud, N_Vector, N_Vector,
               N_Vector) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    if (const int st = c.evaluate(t, view<kNx>(y), true)) return st;
    Eigen::Map<Eigen::Matrix<double, kNx, kNx>>(SUNDenseMatrix_Data(J)) = c.data.df_dx;
    return 0;
  });
}

inline int quad(double t, N_Vector y, N_Vector q, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    const State x = view<kNx>(y);
    N_VGetArrayPointer(q)[0] = c.cost->running(t, c.k, x, c.u, nullptr, nullptr);
    return 0;
  });
}

// Forward sensitivities s_i' = F_x s_i + F_theta_i for the columns theta of the context:
// the initial state (no forcing), the controls (F_u e_j) and the parameters (dF/dp_c).
inline int sensRhs(int Ns, double t, N_Vector y, N_Vector, N_Vector* yS, N_Vector* ySdot, void* ud,
                   N_Vector, N_Vector) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    const State x = view<kNx>(y);
    if (const int st = c.evaluate(t, x, true)) return st;
    if (c.sens_np > 0 && !c.params_valid) {
      c.model->calcDiffParams(c.data, x, c.u);
      c.params_valid = true;
    }
    for (int i = 0; i < Ns; ++i) {
      auto out = view<kNx>(ySdot[i]);
      out.noalias() = c.data.df_dx * view<kNx>(yS[i]);
      const int j = i - c.sens_x0c;
      if (j >= 0 && j < c.sens_uc) {
        out += c.data.df_du.col(j);
      } else if (j >= c.sens_uc) {
        out += c.data.df_dp.col(c.sens_params[j - c.sens_uc]);
      }
    }
    return 0;
  });
}

// Backward: lambda' = -F_x^T lambda - g_x^T
inline int rhsB(double t, N_Vector y, N_Vector yB, N_Vector yBdot, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    const State x = view<kNx>(y);
    if (const int st = c.evaluate(t, x, true)) return st;
    State g_x;
    c.cost->running(t, c.k, x, c.u, &g_x, nullptr);
    c.model->adjointRhs(c.data, view<kNx>(yB), g_x, view<kNx>(yBdot));
    return 0;
  });
}

inline int jacB(double t, N_Vector y, N_Vector, N_Vector, SUNMatrix JB, void* ud, N_Vector,
                N_Vector, N_Vector) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    if (const int st = c.evaluate(t, view<kNx>(y), true)) return st;
    Eigen::Map<Eigen::Matrix<double, kNx, kNx>>(SUNDenseMatrix_Data(JB)) =
        -c.data.df_dx.transpose();
    return 0;
  });
}

// Backward quadratures q = [dJ/dU_k (2), dJ/dp (kNp)], integrated from t_{k+1} down to
// t_k from 0, so q' = -(integrand) gives q(t_k) = int_{t_k}^{t_{k+1}} integrand dt.
constexpr int kNq = kNu + kNp;
inline int quadB(double t, N_Vector y, N_Vector yB, N_Vector qBdot, void* ud) {
  auto& c = *static_cast<IntervalContext*>(ud);
  return guarded(c, [&] {
    const State x = view<kNx>(y);
    if (const int st = c.evaluate(t, x, true)) return st;
    const auto lam = view<kNx>(yB);
    Control g_u;
    c.cost->running(t, c.k, x, c.u, nullptr, &g_u);
    auto q = view<kNq>(qBdot);
    q.head<kNu>() = -c.model->controlGradientDensity(c.data, lam, g_u);
    if (c.param_gradient) {
      q.tail<kNp>() = -c.model->paramGradientDensity(c.data, x, c.u, lam);
    } else {
      q.tail<kNp>().setZero();
    }
    return 0;
  });
}

}  // namespace detail
}  // namespace crane3d
