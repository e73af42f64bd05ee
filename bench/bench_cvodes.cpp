// Integration benchmarks on the `transfer` scenario (crane3d/scenarios.hpp): J alone,
// J with its full gradient by the adjoint, and the central-difference gradient that a
// user without the adjoint would compute.
#include <benchmark/benchmark.h>

#include "crane3d/scenarios.hpp"

namespace {

// fixed = false: SUNDIALS' own serial vectors and dense LU, for comparison
void BM_transfer_J(benchmark::State& st) {
  crane3d::Scenario sc = crane3d::transferScenario();
  sc.options.fixed_kernels = st.range(0) != 0;
  const crane3d::CraneModel model(sc.params);
  crane3d::CostResult r;
  for (auto _ : st) {
    r = crane3d::evaluateCost(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
    benchmark::DoNotOptimize(r.J);
  }
  st.counters["steps"] = static_cast<double>(r.stats.steps);
  st.counters["rhs_evals"] = static_cast<double>(r.stats.rhs_evals);
}
BENCHMARK(BM_transfer_J)->ArgName("fixed")->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

void BM_transfer_J_and_gradient(benchmark::State& st) {
  crane3d::Scenario sc = crane3d::transferScenario();
  sc.options.fixed_kernels = st.range(0) != 0;
  const crane3d::CraneModel model(sc.params);
  crane3d::CostGradient g;
  for (auto _ : st) {
    g = crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
    benchmark::DoNotOptimize(g.J);
  }
  st.counters["fwd_steps"] = static_cast<double>(g.forward.steps);
  st.counters["bwd_steps"] = static_cast<double>(g.backward.steps);
}
BENCHMARK(BM_transfer_J_and_gradient)
    ->ArgName("fixed")
    ->Arg(1)
    ->Arg(0)
    ->Unit(benchmark::kMillisecond);

// dJ/dU (200) and dJ/dx0 (8) by central differences of J: 416 evaluations of J.
void BM_transfer_central_difference_gradient(benchmark::State& st) {
  const crane3d::Scenario sc = crane3d::transferScenario();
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
BENCHMARK(BM_transfer_central_difference_gradient)->Unit(benchmark::kMillisecond)->Iterations(1);

// Scaling of J and J + gradient with the number of intervals at a fixed horizon and with
// the horizon at a fixed 50 ms interval. Args: N, horizon in tenths of a second, gradient.
void BM_scaling(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  const double T = static_cast<double>(st.range(1)) / 10.0;
  const bool grad = st.range(2) != 0;
  const crane3d::Scenario sc = crane3d::transferScenario(N, T);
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
    ->ArgNames({"N", "T10", "grad"})
    ->ArgsProduct({{10, 100, 1000}, {50}, {0, 1}})
    ->ArgsProduct({{50}, {25}, {0, 1}})
    ->ArgsProduct({{200}, {100}, {0, 1}})
    ->ArgsProduct({{400}, {200}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
