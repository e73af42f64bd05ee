// crane3d: the CVODES back end: x' = F(x, u) under piecewise-constant controls, the
// Bolza cost J and its gradient by the CVODES adjoint.
//
// Controls are U_k on [t_k, t_{k+1}), k = 0..N-1. F jumps at every t_k, so each interval
// is integrated on its own (the CVODES guide's advice for discontinuous right-hand sides),
// with the stop time at t_{k+1}; optionally (carry_step) the last step size is carried
// into the next interval.
//
// Gradient: with lambda' = -F_x^T lambda - g_x^T, lambda(T) = phi_x^T (backward in time),
//   dJ/dU_k = int_{t_k}^{t_{k+1}} (F_u^T lambda + g_u^T) dt,
//   dJ/dp   = int_{t_0}^{T} F_p^T lambda dt,   dJ/dx0 = lambda(t_0).
// Each interval has its own forward problem with its own checkpoint tape (one tape across
// the breakpoints would need CVodeReInit inside it, which checkpoints do not record), and
// the backward problems run from the last interval to the first, lambda handed on.
//
// Errors: SolverError carries the CVODES flag name, the solver's message and the time
// reached; a state leaving the model's domain raises IntegrationDomainError (a
// SolverError) with the DomainStatus. Nothing is printed. Every SUNDIALS object is owned
// by RAII handles, so no path, exceptions included, leaks.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "crane3d/sim/cvodes/callbacks.hpp"

namespace crane3d {
namespace detail {

inline SolverStats readStats(void* mem) {
  SolverStats s;
  CVodeGetNumSteps(mem, &s.steps);
  CVodeGetNumRhsEvals(mem, &s.rhs_evals);
  CVodeGetNumJacEvals(mem, &s.jac_evals);
  CVodeGetNumLinSolvSetups(mem, &s.lin_setups);
  CVodeGetNumErrTestFails(mem, &s.err_test_fails);
  CVodeGetNumNonlinSolvIters(mem, &s.nonlin_iters);
  CVodeGetNumNonlinSolvConvFails(mem, &s.nonlin_conv_fails);
  return s;
}

// One forward CVODES problem with its linear solver and callback context.
template <class M>
struct ForwardProblemOf {
  IntervalContextOf<M> ctx;
  NVectorPtr atol;
  MatrixPtr A;
  LinSolPtr LS;
  NVectorPtr q;
  // backward objects, used by costGradient only; must outlive `mem`
  MatrixPtr AB;
  LinSolPtr LSB;
  CvodePtr mem;  // declared last: destroyed first
};

// The SUNDIALS context, its error sink and the problems of one call, for model M.
template <class M>
class SessionOf {
 public:
  using ForwardProblem = ForwardProblemOf<M>;
  static constexpr int nx = M::nx;

  SessionOf(const M& model, const SolverOptions& opts)
      : model_(model), opts_(opts), sunctx_(makeContext(&sink_)) {}
  // the context holds the sink's address
  SessionOf(const SessionOf&) = delete;
  SessionOf& operator=(const SessionOf&) = delete;

  SUNContext ctx() const { return sunctx_.get(); }

  // Before a call whose failure is reported with fail(): the messages of earlier calls go.
  void clearErrors() { sink_.clear(); }

  // Creates and initialises a forward problem at (t0, y0) with control U_k.
  std::unique_ptr<ForwardProblem> create(double t0, N_Vector y0, const CostOf<M>* cost, int k,
                                         const ControlOf<M>& u) {
    auto p = std::make_unique<ForwardProblem>();
    p->ctx.model = &model_;
    p->ctx.cost = cost;
    p->ctx.param_gradient = opts_.param_gradient;
    p->ctx.horizontal_margin = opts_.horizontal_margin;
    setInterval(*p, k, u);
    void* mem = CVodeCreate(opts_.method == Method::bdf ? CV_BDF : CV_ADAMS, ctx());
    if (!mem) throw SolverError(CV_MEM_FAIL, "CV_MEM_FAIL", t0, "CVodeCreate failed");
    p->mem.reset(mem);
    // set before CVodeCreateB, which copies it into the backward problems (SUNDIALS 6)
    check(*p, attachErrorSink(mem, sink_), t0);
    check(*p, CVodeInit(mem, &rhs<M>, t0, y0), t0);
    check(*p, CVodeSetUserData(mem, &p->ctx), t0);
    if (opts_.atol_state) {
      p->atol = makeVector<nx>(ctx(), opts_.fixed_kernels);
      view<nx>(p->atol.get()) = *opts_.atol_state;
      check(*p, CVodeSVtolerances(mem, opts_.rtol, p->atol.get()), t0);
    } else {
      check(*p, CVodeSStolerances(mem, opts_.rtol, opts_.atol), t0);
    }
    p->A = makeMatrix<nx>(ctx(), opts_.fixed_kernels);
    p->LS = makeLinearSolver<nx>(y0, p->A.get(), ctx(), opts_.fixed_kernels);
    check(*p, CVodeSetLinearSolver(mem, p->LS.get(), p->A.get()), t0);
    check(*p, CVodeSetJacFn(mem, &jac<M>), t0);
    if (opts_.h_max > 0) check(*p, CVodeSetMaxStep(mem, opts_.h_max), t0);
    if (cost) {
      p->q = makeVector<1>(ctx(), opts_.fixed_kernels);
      N_VConst(0.0, p->q.get());
      check(*p, CVodeQuadInit(mem, &quad<M>, p->q.get()), t0);
      check(*p, CVodeQuadSStolerances(mem, opts_.rtol, opts_.atol), t0);
      check(*p, CVodeSetQuadErrCon(mem, SUNTRUE), t0);
    }
    return p;
  }

  void setInterval(ForwardProblem& p, int k, const ControlOf<M>& u) {
    p.ctx.k = k;
    p.ctx.u = u;
    p.ctx.last_x.setConstant(std::numeric_limits<double>::quiet_NaN());  // u changed
  }

  // Before integrating [t0, t1): stop time, step budget, first step.
  void prepare(ForwardProblem& p, double t0, double t1, long steps_used, double h) {
    void* mem = p.mem.get();
    check(p, CVodeSetStopTime(mem, t1), t0);
    check(p, CVodeSetMaxNumSteps(mem, std::max(1L, opts_.max_steps - steps_used)), t0);
    // always set: CVODES keeps the last value across CVodeReInit, and 0 asks for its estimate
    check(p, CVodeSetInitStep(mem, std::min(h, t1 - t0)), t0);
  }

  // Integrates to tout (<= stop time). Throws on failure.
  void advance(ForwardProblem& p, double tout, N_Vector y, bool adjoint) {
    double t = 0;
    int ncheck = 0;
    p.ctx.domain_failure = DomainStatus{};
    clearErrors();
    const int flag = adjoint ? CVodeF(p.mem.get(), tout, y, &t, CV_NORMAL, &ncheck)
                             : CVode(p.mem.get(), tout, y, &t, CV_NORMAL);
    if (flag < 0) fail(p, flag, t);
  }

  double lastStep(ForwardProblem& p) const {
    double h = 0;
    CVodeGetCurrentStep(p.mem.get(), &h);
    return opts_.carry_step ? std::abs(h) : 0.0;  // h_init is for interval 0 only
  }

  void check(ForwardProblem& p, int flag, double t) {
    if (flag < 0) fail(p, flag, t);
  }

  // time_mem: the CVODES memory whose current time is reported (the backward problem's
  // for a backward failure; by default the forward one).
  [[noreturn]] void fail(ForwardProblem& p, int flag, double t, void* time_mem = nullptr) {
    if (p.ctx.exception) std::rethrow_exception(p.ctx.exception);
    double tcur = t;
    if (!time_mem) time_mem = p.mem.get();
    if (time_mem) CVodeGetCurrentTime(time_mem, &tcur);
    const std::string name = flagName(flag);
    const bool rhs_failure =
        flag == CV_RHSFUNC_FAIL || flag == CV_FIRST_RHSFUNC_ERR || flag == CV_REPTD_RHSFUNC_ERR ||
        flag == CV_UNREC_RHSFUNC_ERR || flag == CV_LSETUP_FAIL || flag == CV_CONV_FAILURE ||
        flag == CV_FWD_FAIL || flag == CV_REIFWD_FAIL || flag == CV_ERR_FAILURE;
    if (rhs_failure && !p.ctx.domain_failure.ok())
      throw IntegrationDomainError(flag, name, p.ctx.domain_failure_t, p.ctx.domain_failure);
    throw SolverError(flag, name, tcur, sink_.last);
  }

 private:
  const M& model_;
  const SolverOptions& opts_;
  // One sink for every problem on the context: a Session runs one call at a time, and each
  // failure is read before the next call.
  ErrorSink sink_;
  ContextPtr sunctx_;  // after sink_: destroyed before it
};
using ForwardProblem = ForwardProblemOf<CraneModel>;
using Session = SessionOf<CraneModel>;

// Forward pass over the grid with one reused problem, reinitialised at each breakpoint.
// Fills x at the grid, optional dense output, and J if a cost is given.
template <class M>
SolverStats forwardPass(const M& model, const StateOf<M>& x0,
                        const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                        const Eigen::Ref<const ControlMatrixOf<M>>& U, const SolverOptions& opts,
                        const CostOf<M>* cost, const Eigen::VectorXd* t_eval, StateMatrixOf<M>& x,
                        StateMatrixOf<M>* x_eval, double* J) {
  constexpr int nx = M::nx;
  const int N = static_cast<int>(U.rows());
  SessionOf<M> s(model, opts);
  NVectorPtr y = makeVector<nx>(s.ctx(), opts.fixed_kernels);
  view<nx>(y.get()) = x0;
  x.resize(N + 1, nx);
  x.row(0) = x0.transpose();
  std::unique_ptr<ForwardProblemOf<M>> p =
      s.create(t_grid[0], y.get(), cost, 0, U.row(0).transpose());
  SolverStats total;
  double h = opts.h_init, Jrun = 0;
  Eigen::Index next_eval = 0;
  NVectorPtr ye;  // dense output, allocated once
  for (int k = 0; k < N; ++k) {
    const double t0 = t_grid[k], t1 = t_grid[k + 1];
    if (k > 0) {
      total += readStats(p->mem.get());  // counters restart with CVodeReInit
      s.setInterval(*p, k, U.row(k).transpose());
      s.check(*p, CVodeReInit(p->mem.get(), t0, y.get()), t0);
      if (cost) {
        N_VConst(0.0, p->q.get());
        s.check(*p, CVodeQuadReInit(p->mem.get(), p->q.get()), t0);
      }
    }
    s.prepare(*p, t0, t1, total.steps, h);
    if (t_eval && x_eval) {
      if (!ye) ye = makeVector<nx>(s.ctx(), opts.fixed_kernels);
      for (; next_eval < t_eval->size() && (*t_eval)[next_eval] < t1; ++next_eval) {
        const double te = (*t_eval)[next_eval];
        // CVODE refuses a tout within 2 roundoffs of t0 (CV_TOO_CLOSE); such a te is t0 to
        // the last bits (as in an output grid that meets a breakpoint up to rounding)
        const double near =
            4 * std::numeric_limits<double>::epsilon() * std::max(std::abs(t0), std::abs(te));
        if (te <= t0 + near) {
          x_eval->row(next_eval) = view<nx>(y.get()).transpose();
          continue;
        }
        s.advance(*p, te, ye.get(), false);
        x_eval->row(next_eval) = view<nx>(ye.get()).transpose();
      }
    }
    s.advance(*p, t1, y.get(), false);
    x.row(k + 1) = view<nx>(y.get()).transpose();
    if (cost) {
      double tq = 0;
      s.check(*p, CVodeGetQuad(p->mem.get(), &tq, p->q.get()), t1);
      Jrun += N_VGetArrayPointer(p->q.get())[0];
    }
    h = s.lastStep(*p);
  }
  total += readStats(p->mem.get());
  total.restarts = N;
  if (t_eval && x_eval)
    for (; next_eval < t_eval->size(); ++next_eval) x_eval->row(next_eval) = x.row(N);
  if (cost) *J = Jrun + cost->terminal(x.row(N).transpose(), nullptr);
  return total;
}

}  // namespace detail

namespace cvodes {

// Integrates x' = F(x, u) from x0 over t_grid (N + 1 points) with U (N x 2) piecewise
// constant; t_eval (non-decreasing, within [t_0, t_N]) adds dense output.
template <class M>
TrajectoryOf<M> simulate(const M& model, const StateOf<M>& x0,
                         const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                         const Eigen::Ref<const ControlMatrixOf<M>>& U, const SolverOptions& opts,
                         const Eigen::VectorXd& t_eval) {
  TrajectoryOf<M> out;
  out.t = t_grid;
  out.t_eval = t_eval;
  out.x_eval.resize(t_eval.size(), M::nx);
  out.stats = detail::forwardPass(model, x0, t_grid, U, opts, nullptr, &t_eval, out.x, &out.x_eval,
                                  nullptr);
  return out;
}

// J alone (one forward pass with the running cost as a quadrature).
template <class M>
CostResultOf<M> evaluateCost(const M& model, const StateOf<M>& x0,
                             const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                             const Eigen::Ref<const ControlMatrixOf<M>>& U, const CostOf<M>& cost,
                             const SolverOptions& opts) {
  CostResultOf<M> r;
  r.stats = detail::forwardPass(model, x0, t_grid, U, opts, &cost, nullptr, r.x, nullptr, &r.J);
  return r;
}

namespace detail_cv {
using namespace crane3d::detail;

// What one interval's forward problem with its tape costs, an upper estimate: the CVODES
// memory and linear solver (measured 18-26 KB on the crane) plus the Hermite data of one
// checkpoint (two vectors per step, allocated up front by CVodeAdjInit; 160 bytes each for
// the crane's 8 states, a 96-byte vector header and the data).
constexpr double kIntervalBytes = 32.0 * 1024;
constexpr double checkpointPointBytes(int nx) {
  return 2 * (96.0 + 8.0 * nx);
}

inline long tapePoints(const SolverOptions& o, int k, long last_steps) {
  // CVODES allocates the Hermite data of a whole checkpoint up front (two vectors per
  // step), so an interval's tape is sized from the previous interval's step count; one
  // that takes more steps just gets a second checkpoint (recomputed in the backward pass).
  return o.checkpoint_steps > 0 ? o.checkpoint_steps
         : k == 0               ? 200
                                : std::clamp(3 * last_steps / 2 + 20, 20L, 1000L);
}

// Forward with one tape per interval over [k_begin, k_end) from y (x at t_{k_begin}),
// then backward over the same intervals, lambda handed on. Fills out.x rows k_begin+1..
// k_end and adds the running cost to *Jrun.
template <class M>
void tapedBlock(SessionOf<M>& s, const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                const Eigen::Ref<const ControlMatrixOf<M>>& U, const CostOf<M>& cost,
                const SolverOptions& opts, int k_begin, int k_end, N_Vector y, double h,
                CostGradientOf<M>& out, StateOf<M>& lam, bool last_block, double* Jrun,
                SolverStats& fwd) {
  constexpr int nx = M::nx, nu = M::nu, np = M::np, nq = kQuadratures<M>;
  const int n = k_end - k_begin;
  std::vector<std::unique_ptr<ForwardProblemOf<M>>> probs(static_cast<std::size_t>(n));
  long last_steps = 0;
  for (int k = k_begin; k < k_end; ++k) {
    const double t0 = t_grid[k], t1 = t_grid[k + 1];
    auto& slot = probs[static_cast<std::size_t>(k - k_begin)];
    slot = s.create(t0, y, &cost, k, U.row(k).transpose());
    ForwardProblemOf<M>& p = *slot;
    s.check(p, CVodeAdjInit(p.mem.get(), tapePoints(opts, k - k_begin, last_steps), CV_HERMITE),
            t0);
    s.prepare(p, t0, t1, fwd.steps, h);
    s.advance(p, t1, y, true);
    out.x.row(k + 1) = view<nx>(y).transpose();
    double tq = 0;
    s.check(p, CVodeGetQuad(p.mem.get(), &tq, p.q.get()), t1);
    if (Jrun) *Jrun += N_VGetArrayPointer(p.q.get())[0];
    const SolverStats st = readStats(p.mem.get());
    last_steps = st.steps;
    fwd += st;
    h = s.lastStep(p);
  }
  if (last_block) out.J += cost.terminal(out.x.row(U.rows()).transpose(), &lam);

  NVectorPtr yB = makeVector<nx>(s.ctx(), opts.fixed_kernels);
  NVectorPtr qB = makeVector<nq>(s.ctx(), opts.fixed_kernels);
  double hB = 0.0;  // the backward pass starts from the solver's estimate
  const int lmm = opts.method == Method::bdf ? CV_BDF : CV_ADAMS;
  for (int k = k_end - 1; k >= k_begin; --k) {
    const double t0 = t_grid[k], t1 = t_grid[k + 1];
    auto& slot = probs[static_cast<std::size_t>(k - k_begin)];
    ForwardProblemOf<M>& p = *slot;
    void* mem = p.mem.get();
    int which = 0;
    view<nx>(yB.get()) = lam;
    N_VConst(0.0, qB.get());
    s.check(p, CVodeCreateB(mem, lmm, &which), t1);
    s.check(p, CVodeInitB(mem, which, &rhsB<M>, t1, yB.get()), t1);
    s.check(p, CVodeSetUserDataB(mem, which, &p.ctx), t1);
    if (opts.atol_state) {
      s.check(p, CVodeSVtolerancesB(mem, which, opts.rtol, p.atol.get()), t1);
    } else {
      s.check(p, CVodeSStolerancesB(mem, which, opts.rtol, opts.atol), t1);
    }
    p.AB = makeMatrix<nx>(s.ctx(), opts.fixed_kernels);
    p.LSB = makeLinearSolver<nx>(yB.get(), p.AB.get(), s.ctx(), opts.fixed_kernels);
    s.check(p, CVodeSetLinearSolverB(mem, which, p.LSB.get(), p.AB.get()), t1);
    s.check(p, CVodeSetJacFnB(mem, which, &jacB<M>), t1);
    s.check(p, CVodeQuadInitB(mem, which, &quadB<M>, qB.get()), t1);
    s.check(p, CVodeQuadSStolerancesB(mem, which, opts.rtol, opts.atol), t1);
    s.check(p, CVodeSetQuadErrConB(mem, which, SUNTRUE), t1);
    s.check(p, CVodeSetMaxNumStepsB(mem, which, std::max(1L, opts.max_steps - out.backward.steps)),
            t1);
    if (opts.h_max > 0) s.check(p, CVodeSetMaxStepB(mem, which, opts.h_max), t1);
    // the backward problem runs toward smaller t: its first step is negative
    if (hB > 0) s.check(p, CVodeSetInitStepB(mem, which, -std::min(hB, t1 - t0)), t1);
    p.ctx.domain_failure = DomainStatus{};
    p.ctx.last_x.setConstant(std::numeric_limits<double>::quiet_NaN());
    s.clearErrors();
    void* memB = CVodeGetAdjCVodeBmem(mem, which);
    const int flag = CVodeB(mem, t0, CV_NORMAL);
    if (flag < 0) s.fail(p, flag, t1, memB);
    double tret = 0;
    s.check(p, CVodeGetB(mem, which, &tret, yB.get()), t0);
    s.check(p, CVodeGetQuadB(mem, which, &tret, qB.get()), t0);
    lam = view<nx>(yB.get());
    const auto q = view<nq>(qB.get());
    out.dJ_dU.row(k) = q.template head<nu>().transpose();
    out.dJ_dp += q.template tail<np>();
    out.backward += readStats(memB);
    double hcur = 0;
    CVodeGetCurrentStep(memB, &hcur);
    hB = opts.carry_step ? std::abs(hcur) : 0.0;
    slot.reset();  // this interval's tape is no longer needed
  }
}
}  // namespace detail_cv

// J and dJ/dU, dJ/dx0, dJ/dp by the CVODES adjoint: one forward pass that records a
// checkpoint tape per interval, one backward pass. When the tapes of all intervals would
// exceed SolverOptions::memory_limit, a first forward pass keeps only x(t_k) and J, and
// the tapes are rebuilt block by block from the last block back (a second forward pass;
// the gradient is then that of the rebuilt trajectory, which agrees with the first to
// the solver's tolerance).
template <class M>
CostGradientOf<M> costGradient(const M& model, const StateOf<M>& x0,
                               const Eigen::Ref<const Eigen::VectorXd>& t_grid,
                               const Eigen::Ref<const ControlMatrixOf<M>>& U, const CostOf<M>& cost,
                               const SolverOptions& opts) {
  using namespace detail_cv;
  constexpr int nx = M::nx;
  const int N = static_cast<int>(U.rows());
  const double fixed = baseGradientBytes(N, nx, M::nu);
  checkMemory(fixed, opts, "the gradient's outputs");
  const double point_bytes = checkpointPointBytes(nx);
  if (opts.checkpoint_steps > 0)
    checkMemory(static_cast<double>(opts.checkpoint_steps) * point_bytes + kIntervalBytes, opts,
                "the checkpoints of one interval (checkpoint_steps)");
  const double per_interval =
      kIntervalBytes +
      point_bytes * static_cast<double>(opts.checkpoint_steps > 0 ? opts.checkpoint_steps : 200);
  const auto block =
      static_cast<int>(std::clamp((opts.memory_limit - fixed) / per_interval, 1.0, 1e9));
  SessionOf<M> s(model, opts);
  CostGradientOf<M> out;
  out.x.resize(N + 1, nx);
  out.x.row(0) = x0.transpose();
  out.dJ_dU.resize(N, M::nu);
  StateOf<M> lam = StateOf<M>::Zero();
  NVectorPtr y = makeVector<nx>(s.ctx(), opts.fixed_kernels);
  if (N <= block) {
    view<nx>(y.get()) = x0;
    double Jrun = 0;
    tapedBlock(s, t_grid, U, cost, opts, 0, N, y.get(), opts.h_init, out, lam, true, &Jrun,
               out.forward);
    out.J += Jrun;
  } else {
    // pass 1: x(t_k) and J without tapes
    CostResultOf<M> first;
    out.forward =
        forwardPass(model, x0, t_grid, U, opts, &cost, nullptr, first.x, nullptr, &first.J);
    out.J = 0;
    const StateMatrixOf<M> xs = first.x;
    bool last = true;
    for (int k_end = N; k_end > 0; k_end -= block) {
      const int k_begin = std::max(0, k_end - block);
      view<nx>(y.get()) = xs.row(k_begin).transpose();
      SolverStats re;
      tapedBlock(s, t_grid, U, cost, opts, k_begin, k_end, y.get(),
                 k_begin == 0 ? opts.h_init : 0.0, out, lam, last, nullptr, re);
      out.forward.recomputed_steps += re.steps;
      last = false;
    }
    out.J = first.J;  // J of pass 1; its terminal term was added by the last block too
    out.x = xs;
  }
  out.forward.restarts = N;
  out.backward.restarts = N;
  out.dJ_dx0 = lam;
  return out;
}

}  // namespace cvodes
}  // namespace crane3d
