// Integration benchmarks on the `transfer` scenario (crane3d/scenarios.hpp), every back end
// in the same run: J alone, J with its full gradient (the CVODES adjoint or the discrete
// adjoint of the Runge-Kutta scheme), the central-difference gradient a user without an
// adjoint would compute, and the scaling in N and in the horizon.
//
// Arg `method`: 0 bdf, 1 adams, 2 dop853, 3 dopri5 (crane3d::Method); `atol`: the absolute
// tolerance as 10^-atol (the scenario's is 1e-10; rtol stays 1e-8). Counters: steps and
// F evaluations per pass, and the accuracy against CVODES at rtol 1e-12 (relative error
// of J, relative norm error of the full gradient), so that speed is never quoted
// without the accuracy it was bought at.
#include <benchmark/benchmark.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "crane3d/control/mpc.hpp"
#include "crane3d/sim/fixed/stepper.hpp"
#include "crane3d/sim/scenarios.hpp"

namespace {

crane3d::Method methodArg(const benchmark::State& st) {
  return static_cast<crane3d::Method>(st.range(0));
}

// The reference for the accuracy counters: BDF at rtol 1e-12, computed once.
const crane3d::CostGradient& reference() {
  static const crane3d::CostGradient ref = [] {
    crane3d::Scenario sc = crane3d::transferScenario();
    sc.options.rtol = 1e-12;
    sc.options.atol = 1e-14;
    return crane3d::costGradient(crane3d::CraneModel(sc.params), sc.x0, sc.t_grid, sc.U, sc.cost,
                                 sc.options);
  }();
  return ref;
}

double gradientError(const crane3d::CostGradient& g) {
  const crane3d::CostGradient& r = reference();
  const double num = (g.dJ_dU - r.dJ_dU).squaredNorm() + (g.dJ_dx0 - r.dJ_dx0).squaredNorm() +
                     (g.dJ_dp - r.dJ_dp).squaredNorm();
  const double den = r.dJ_dU.squaredNorm() + r.dJ_dx0.squaredNorm() + r.dJ_dp.squaredNorm();
  return std::sqrt(num / den);
}

// fixed = 0: SUNDIALS' own serial vectors and dense LU, for comparison (CVODES only)
void BM_transfer_J(benchmark::State& st) {
  crane3d::Scenario sc = crane3d::transferScenario();
  sc.options.method = methodArg(st);
  sc.options.fixed_kernels = st.range(1) != 0;
  sc.options.atol = std::pow(10.0, -static_cast<double>(st.range(2)));
  const crane3d::CraneModel model(sc.params);
  crane3d::CostResult r;
  for (auto _ : st) {
    r = crane3d::evaluateCost(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
    benchmark::DoNotOptimize(r.J);
  }
  st.counters["steps"] = static_cast<double>(r.stats.steps);
  st.counters["rhs_evals"] = static_cast<double>(r.stats.rhs_evals);
  st.counters["rel_err_J"] = std::abs(r.J - reference().J) / reference().J;
}
BENCHMARK(BM_transfer_J)
    ->ArgNames({"method", "fixed", "atol"})
    ->Args({0, 1, 10})
    ->Args({0, 0, 10})
    ->Args({1, 1, 10})
    ->Args({2, 1, 10})
    ->Args({3, 1, 10})
    ->Args({0, 1, 8})
    ->Args({2, 1, 8})
    ->Unit(benchmark::kMillisecond);

void BM_transfer_J_and_gradient(benchmark::State& st) {
  crane3d::Scenario sc = crane3d::transferScenario();
  sc.options.method = methodArg(st);
  sc.options.fixed_kernels = st.range(1) != 0;
  sc.options.atol = std::pow(10.0, -static_cast<double>(st.range(2)));
  const crane3d::CraneModel model(sc.params);
  crane3d::CostGradient g;
  for (auto _ : st) {
    g = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
    benchmark::DoNotOptimize(g.J);
  }
  st.counters["fwd_steps"] = static_cast<double>(g.forward.steps);
  st.counters["bwd_steps"] = static_cast<double>(g.backward.steps);
  st.counters["rel_err_J"] = std::abs(g.J - reference().J) / reference().J;
  st.counters["rel_err_grad"] = gradientError(g);
}
BENCHMARK(BM_transfer_J_and_gradient)
    ->ArgNames({"method", "fixed", "atol"})
    ->Args({0, 1, 10})
    ->Args({0, 0, 10})
    ->Args({1, 1, 10})
    ->Args({2, 1, 10})
    ->Args({3, 1, 10})
    ->Args({0, 1, 8})
    ->Args({2, 1, 8})
    ->Unit(benchmark::kMillisecond);

// dJ/dU (200) and dJ/dx0 (8) by central differences of J: 416 evaluations of J.
void BM_transfer_central_difference_gradient(benchmark::State& st) {
  crane3d::Scenario sc = crane3d::transferScenario();
  sc.options.method = methodArg(st);
  const crane3d::CraneModel model(sc.params);
  for (auto _ : st) {
    crane3d::RowMatrixX2 dU(sc.U.rows(), 2);
    for (Eigen::Index k = 0; k < sc.U.rows(); ++k)
      for (int j = 0; j < 2; ++j) {
        crane3d::RowMatrixX2 Up = sc.U, Um = sc.U;
        Up(k, j) += 1e-4;
        Um(k, j) -= 1e-4;
        dU(k, j) = (crane3d::evaluateCost(model, sc.x0, sc.t_grid, Up, sc.cost, sc.options).J -
                    crane3d::evaluateCost(model, sc.x0, sc.t_grid, Um, sc.cost, sc.options).J) /
                   2e-4;
      }
    crane3d::State dx;
    for (int i = 0; i < 8; ++i) {
      crane3d::State xp = sc.x0, xm = sc.x0;
      xp[i] += 1e-6;
      xm[i] -= 1e-6;
      dx[i] = (crane3d::evaluateCost(model, xp, sc.t_grid, sc.U, sc.cost, sc.options).J -
               crane3d::evaluateCost(model, xm, sc.t_grid, sc.U, sc.cost, sc.options).J) /
              2e-6;
    }
    benchmark::DoNotOptimize(dU);
    benchmark::DoNotOptimize(dx);
  }
}
BENCHMARK(BM_transfer_central_difference_gradient)
    ->ArgName("method")
    ->Arg(0)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

// Scaling of J and J + gradient with the number of intervals at a fixed horizon and with
// the horizon at a fixed 50 ms interval. Args: method, N, horizon in tenths of a second,
// gradient.
void BM_scaling(benchmark::State& st) {
  const int N = static_cast<int>(st.range(1));
  const double T = static_cast<double>(st.range(2)) / 10.0;
  const bool grad = st.range(3) != 0;
  crane3d::Scenario sc = crane3d::transferScenario(N, T);
  sc.options.method = methodArg(st);
  const crane3d::CraneModel model(sc.params);
  long steps = 0;
  for (auto _ : st) {
    if (grad) {
      const auto g = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
      benchmark::DoNotOptimize(g.J);
      steps = g.forward.steps + g.backward.steps;
    } else {
      const auto r = crane3d::evaluateCost(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
      benchmark::DoNotOptimize(r.J);
      steps = r.stats.steps;
    }
  }
  st.counters["steps"] = static_cast<double>(steps);
}
BENCHMARK(BM_scaling)
    ->ArgNames({"method", "N", "T10", "grad"})
    ->ArgsProduct({{0}, {10, 100, 1000}, {50}, {0, 1}})
    ->ArgsProduct({{2}, {10, 100, 1000, 10000}, {50}, {0, 1}})
    ->ArgsProduct({{0, 2}, {50}, {25}, {0, 1}})
    ->ArgsProduct({{0, 2}, {200}, {100}, {0, 1}})
    ->ArgsProduct({{0, 2}, {400}, {200}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

// The gradient/forward ratio in N at a fixed horizon, J and J + gradient timed alternately
// in each iteration in the thread's CPU time: the ratio of two benchmarks run minutes
// apart (BM_scaling) moves with the machine's load, not with N. Counter: the median of the
// per-iteration ratios. Args: method, N.
double threadSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void BM_gradient_ratio(benchmark::State& st) {
  crane3d::Scenario sc = crane3d::transferScenario(static_cast<int>(st.range(1)), 5.0);
  sc.options.method = methodArg(st);
  const crane3d::CraneModel model(sc.params);
  std::vector<double> ratios;
  for (auto _ : st) {
    const double t0 = threadSeconds();
    const auto r = crane3d::evaluateCost(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
    const double t1 = threadSeconds();
    const auto g = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
    const double t2 = threadSeconds();
    benchmark::DoNotOptimize(r.J);
    benchmark::DoNotOptimize(g.J);
    if (t1 > t0) ratios.push_back((t2 - t1) / (t1 - t0));
  }
  if (!ratios.empty()) {
    std::sort(ratios.begin(), ratios.end());
    st.counters["grad_ratio"] = ratios[ratios.size() / 2];
  }
}
BENCHMARK(BM_gradient_ratio)
    ->ArgNames({"method", "N"})
    ->ArgsProduct({{2}, {10, 100, 1000, 10000}})
    ->Unit(benchmark::kMillisecond);

// One discrete step x+ = Phi(x, u, dt) at dt = 20 ms from a swinging state, with the
// sensitivities dx+/dx, dx+/du (sens 1) or also dx+/dp (sens 2); rtol in 10^-rtol. run(x, u)
// is one step: crane3d::step (BM_step) or a crane3d::Stepper made once (BM_stepper).
template <class Run>
void timeStep(benchmark::State& st, Run&& run) {
  crane3d::State x;
  x << 0.1, -0.2, 0.08, -0.05, 0.3, -0.1, 0.2, 0.4;
  const crane3d::Control u(6.0, -4.0);
  crane3d::erk::StepResult r;
  for (auto _ : st) {
    r = run(x, u);
    benchmark::DoNotOptimize(r.x);
  }
  st.counters["steps"] = static_cast<double>(r.stats.steps);
}
crane3d::SolverOptions stepOptions(const benchmark::State& st) {
  crane3d::SolverOptions o;
  o.method = methodArg(st);
  o.rtol = std::pow(10.0, -static_cast<double>(st.range(2)));
  o.atol = o.rtol * 1e-2;
  return o;
}
crane3d::erk::StepSensitivity stepWhich(const benchmark::State& st) {
  return static_cast<crane3d::erk::StepSensitivity>(st.range(1));
}

void BM_step(benchmark::State& st) {
  const crane3d::CraneModel model;
  const crane3d::SolverOptions o = stepOptions(st);
  timeStep(st, [&](const crane3d::State& x, const crane3d::Control& u) {
    return crane3d::step(model, x, u, 0.02, o, stepWhich(st));
  });
}
BENCHMARK(BM_step)
    ->ArgNames({"method", "sens", "rtol"})
    ->ArgsProduct({{2, 3}, {0, 1, 2}, {6, 8}})
    ->Unit(benchmark::kMicrosecond);

// The same steps through a crane3d::Stepper made once, as a controller's loop calls it
// (step() builds the integrator's workspaces and checks the options on every call).
void BM_stepper(benchmark::State& st) {
  const crane3d::CraneModel model;
  crane3d::Stepper stepper(model, 0.02, stepOptions(st), stepWhich(st));
  timeStep(st, [&](const crane3d::State& x, const crane3d::Control& u) { return stepper(x, u); });
}
BENCHMARK(BM_stepper)
    ->ArgNames({"method", "sens", "rtol"})
    ->ArgsProduct({{2}, {0, 1}, {6, 8}})
    ->Unit(benchmark::kMicrosecond);

// The same step by the fixed-step methods (crane3d/sim/fixed/stepper.hpp): scheme 0 RK4,
// 1 Gauss-Legendre, 2 Radau IIA, with `stages` and `steps` per dt; x_err is max |x+ - x+_ref|
// against an rtol 1e-12 DOP853 step from the same state.
void BM_fixed_step(benchmark::State& st) {
  const crane3d::CraneModel model;
  crane3d::FixedStepOptions o;
  o.scheme = static_cast<crane3d::FixedScheme>(st.range(0));
  o.stages = static_cast<int>(st.range(1));
  o.steps = static_cast<int>(st.range(2));
  o.newton_tol = 1e-10;
  crane3d::FixedStepper stepper(model, 0.02, o, static_cast<crane3d::StepSensitivity>(st.range(3)));
  timeStep(st, [&](const crane3d::State& x, const crane3d::Control& u) { return stepper(x, u); });
  crane3d::State x;
  x << 0.1, -0.2, 0.08, -0.05, 0.3, -0.1, 0.2, 0.4;
  const crane3d::Control u(6.0, -4.0);
  crane3d::SolverOptions ref;
  ref.rtol = 1e-12;
  ref.atol = 1e-14;
  st.counters["x_err"] =
      (stepper(x, u).x - crane3d::step(model, x, u, 0.02, ref).x).cwiseAbs().maxCoeff();
}
BENCHMARK(BM_fixed_step)
    ->ArgNames({"scheme", "stages", "steps", "sens"})
    ->Args({0, 4, 1, 1})
    ->Args({0, 4, 4, 1})
    ->Args({1, 2, 1, 1})
    ->Args({2, 1, 1, 1})
    ->Args({2, 2, 1, 1})
    ->Args({2, 2, 2, 1})
    ->Args({2, 3, 1, 1})
    ->Unit(benchmark::kMicrosecond);

// The MPC of include/crane3d/mpc.hpp (N = 25, dt = 50 ms, defaults) in the closed loop of
// the README example: the move (0, 0) -> (1.0, 0.5) m on a plant with a 20% longer rope and
// a 50% heavier payload, 8 s, exact measurements (the noise changes the estimate, not the
// work). One iteration is the whole loop; the plant's steps run with the timer paused.
// Counters: the median and the worst of the per-step solve times (estimator + DDP, as
// MpcStats::solve_time measures them) over all iterations, in ms, and the worst in the
// thread's CPU time (worst_cpu_ms): on a shared machine the wall-clock worst is mostly
// the time the OS gave to other processes.
void BM_mpc_step(benchmark::State& st) {
  const crane3d::CraneModel nominal;
  crane3d::Params pp;
  pp.rope_length *= 1.2;
  pp.m_load *= 1.5;
  const crane3d::CraneModel plant(pp);
  crane3d::MpcOptions o;
  o.step.method = methodArg(st);
  crane3d::State target = crane3d::State::Zero();
  target[0] = 1.0;
  target[1] = 0.5;
  crane3d::Mpc mpc(nominal, o, target);
  crane3d::SolverOptions po;
  po.rtol = 1e-8;
  std::vector<double> times, cpu;
  for (auto _ : st) {
    mpc.reset();
    crane3d::State x = crane3d::State::Zero();
    for (int k = 0; k < 160; ++k) {
      const crane3d::Control u = mpc(k * o.dt, crane3d::sensorOutput(x));
      st.PauseTiming();
      x = crane3d::step(plant, x, u, o.dt, po).x;
      st.ResumeTiming();
    }
    for (const auto& s : mpc.history()) {
      times.push_back(s.solve_time);
      cpu.push_back(s.solve_cpu_time);
    }
  }
  std::sort(times.begin(), times.end());
  st.counters["median_ms"] = 1e3 * times[times.size() / 2];
  st.counters["worst_ms"] = 1e3 * times.back();
  std::sort(cpu.begin(), cpu.end());
  st.counters["worst_cpu_ms"] = 1e3 * cpu.back();
  st.counters["steps_per_loop"] = 160;
}
BENCHMARK(BM_mpc_step)->ArgNames({"method"})->Arg(2)->Arg(3)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
