// crane3d: the CVODES callbacks (forward F and dF/dx, the running-cost quadrature, the
// adjoint and its quadratures) over a typed per-interval context instead of void* casts.
// Each is a template on the model of model/concept.hpp, handed to CVODES as &rhs<M> etc.
#pragma once

#include <exception>
#include <limits>
#include <type_traits>
#include <utility>

#include "crane3d/model/concept.hpp"
#include "crane3d/sim/cvodes/handles.hpp"

namespace crane3d {
namespace detail {

// The adjoint's densities. A model may provide them (the crane does, with the structure
// of its Jacobians: model/crane.hpp); otherwise they come from calcDiff's matrices and
// vectorJacobianProduct, which every model has.
template <class M, class = void>
struct HasAdjointDensities : std::false_type {};
template <class M>
struct HasAdjointDensities<
    M, std::void_t<decltype(std::declval<const M&>().adjointRhs(
                       std::declval<const typename M::Data&>(), std::declval<const StateOf<M>&>(),
                       std::declval<const StateOf<M>&>(), std::declval<StateOf<M>&>())),
                   decltype(std::declval<const M&>().controlGradientDensity(
                       std::declval<const typename M::Data&>(), std::declval<const StateOf<M>&>(),
                       std::declval<const ControlOf<M>&>())),
                   decltype(std::declval<const M&>().paramGradientDensity(
                       std::declval<const typename M::Data&>(), std::declval<const StateOf<M>&>(),
                       std::declval<const ControlOf<M>&>(), std::declval<const StateOf<M>&>()))>>
    : std::true_type {};

// lambda' = -F_x^T lambda - g_x^T. Precondition: calcDiff at (x, u) ran last.
template <class M, class Out>
void adjointRhsOf(const M& model, const typename M::Data& d, const StateOf<M>& lam,
                  const StateOf<M>& g_x, Out&& out) {
  if constexpr (HasAdjointDensities<M>::value) {
    model.adjointRhs(d, lam, g_x, out);
  } else {
    (void)model;
    out = -(d.df_dx.transpose() * lam) - g_x;
  }
}

// F_u^T lambda + g_u^T. Precondition: calcDiff at (x, u) ran last.
template <class M>
ControlOf<M> controlDensityOf(const M& model, const typename M::Data& d, const StateOf<M>& lam,
                              const ControlOf<M>& g_u) {
  if constexpr (HasAdjointDensities<M>::value) {
    return model.controlGradientDensity(d, lam, g_u);
  } else {
    (void)model;
    return d.df_du.transpose() * lam + g_u;
  }
}

// F_p^T lambda. Precondition: calc at (x, u) ran last.
template <class M>
ParamVectorOf<M> paramDensityOf(const M& model, const typename M::Data& d, const StateOf<M>& x,
                                const ControlOf<M>& u, const StateOf<M>& lam) {
  if constexpr (HasAdjointDensities<M>::value) {
    return model.paramGradientDensity(d, x, u, lam);
  } else {
    StateOf<M> w_x;
    ControlOf<M> w_u;
    ParamVectorOf<M> w_p;
    model.vectorJacobianProduct(d, x, u, lam, w_x, w_u, &w_p);
    return w_p;
  }
}

// What a callback needs; one per control interval.
template <class M>
struct IntervalContextOf {
  using State = StateOf<M>;
  using Control = ControlOf<M>;
  const M* model = nullptr;
  const CostOf<M>* cost = nullptr;
  double horizontal_margin = 0.0;  // SolverOptions::horizontal_margin
  Control u = Control::Zero();
  int k = 0;
  bool param_gradient = true;
  typename M::Data data;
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
  // or -1 (inside the model's solver-side margin, for the crane the horizontal rope:
  // unrecoverable, because retrying there is what made the solver creep towards the
  // singular rope with ever smaller steps).
  int evaluate(double t, const State& x, bool diff) {
    if (!(x == last_x)) {
      DomainStatus st = model->tryCalc(data, x, u);
      int fail = 1;
      if (st) {
        st = marginStatus(*model, data, horizontal_margin);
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
using IntervalContext = IntervalContextOf<CraneModel>;

// Callbacks never let an exception cross the C frames of SUNDIALS: a domain failure is
// a recoverable error (the solver retries with a smaller step), anything else is stored
// and reported as unrecoverable.
template <class M, class Body>
int guarded(IntervalContextOf<M>& c, Body&& body) noexcept {
  try {
    return body();
  } catch (...) {
    c.exception = std::current_exception();
    return -1;
  }
}

template <class M>
int rhs(double t, N_Vector y, N_Vector ydot, void* ud) {
  auto& c = *static_cast<IntervalContextOf<M>*>(ud);
  return guarded(c, [&] {
    if (const int st = c.evaluate(t, view<M::nx>(y), false)) return st;
    view<M::nx>(ydot) = c.data.f;
    return 0;
  });
}

template <class M>
int jac(double t, N_Vector y, N_Vector, SUNMatrix J, void* ud, N_Vector, N_Vector, N_Vector) {
  auto& c = *static_cast<IntervalContextOf<M>*>(ud);
  return guarded(c, [&] {
    if (const int st = c.evaluate(t, view<M::nx>(y), true)) return st;
    Eigen::Map<Eigen::Matrix<double, M::nx, M::nx>>(SUNDenseMatrix_Data(J)) = c.data.df_dx;
    return 0;
  });
}

template <class M>
int quad(double t, N_Vector y, N_Vector q, void* ud) {
  auto& c = *static_cast<IntervalContextOf<M>*>(ud);
  return guarded(c, [&] {
    const StateOf<M> x = view<M::nx>(y);
    N_VGetArrayPointer(q)[0] = c.cost->running(t, c.k, x, c.u, nullptr, nullptr);
    return 0;
  });
}

// Forward sensitivities s_i' = F_x s_i + F_theta_i for the columns theta of the context:
// the initial state (no forcing), the controls (F_u e_j) and the parameters (dF/dp_c).
template <class M>
int sensRhs(int Ns, double t, N_Vector y, N_Vector, N_Vector* yS, N_Vector* ySdot, void* ud,
            N_Vector, N_Vector) {
  auto& c = *static_cast<IntervalContextOf<M>*>(ud);
  return guarded(c, [&] {
    const StateOf<M> x = view<M::nx>(y);
    if (const int st = c.evaluate(t, x, true)) return st;
    if (c.sens_np > 0 && !c.params_valid) {
      c.model->calcDiffParams(c.data, x, c.u);
      c.params_valid = true;
    }
    for (int i = 0; i < Ns; ++i) {
      auto out = view<M::nx>(ySdot[i]);
      out.noalias() = c.data.df_dx * view<M::nx>(yS[i]);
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
template <class M>
int rhsB(double t, N_Vector y, N_Vector yB, N_Vector yBdot, void* ud) {
  auto& c = *static_cast<IntervalContextOf<M>*>(ud);
  return guarded(c, [&] {
    const StateOf<M> x = view<M::nx>(y);
    if (const int st = c.evaluate(t, x, true)) return st;
    StateOf<M> g_x;
    c.cost->running(t, c.k, x, c.u, &g_x, nullptr);
    adjointRhsOf(*c.model, c.data, StateOf<M>(view<M::nx>(yB)), g_x, view<M::nx>(yBdot));
    return 0;
  });
}

template <class M>
int jacB(double t, N_Vector y, N_Vector, N_Vector, SUNMatrix JB, void* ud, N_Vector, N_Vector,
         N_Vector) {
  auto& c = *static_cast<IntervalContextOf<M>*>(ud);
  return guarded(c, [&] {
    if (const int st = c.evaluate(t, view<M::nx>(y), true)) return st;
    Eigen::Map<Eigen::Matrix<double, M::nx, M::nx>>(SUNDenseMatrix_Data(JB)) =
        -c.data.df_dx.transpose();
    return 0;
  });
}

// Backward quadratures q = [dJ/dU_k (nu), dJ/dp (np)], integrated from t_{k+1} down to
// t_k from 0, so q' = -(integrand) gives q(t_k) = int_{t_k}^{t_{k+1}} integrand dt.
template <class M>
constexpr int kQuadratures = M::nu + M::np;
template <class M>
int quadB(double t, N_Vector y, N_Vector yB, N_Vector qBdot, void* ud) {
  auto& c = *static_cast<IntervalContextOf<M>*>(ud);
  return guarded(c, [&] {
    const StateOf<M> x = view<M::nx>(y);
    if (const int st = c.evaluate(t, x, true)) return st;
    const StateOf<M> lam = view<M::nx>(yB);
    ControlOf<M> g_u;
    c.cost->running(t, c.k, x, c.u, nullptr, &g_u);
    auto q = view<kQuadratures<M>>(qBdot);
    q.template head<M::nu>() = -controlDensityOf(*c.model, c.data, lam, g_u);
    if (c.param_gradient) {
      q.template tail<M::np>() = -paramDensityOf(*c.model, c.data, x, c.u, lam);
    } else {
      q.template tail<M::np>().setZero();
    }
    return 0;
  });
}

}  // namespace detail
}  // namespace crane3d
