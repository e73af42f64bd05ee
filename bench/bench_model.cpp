// Nanosecond kernels of the dynamics core. Fixtures own the model, data and a ring of
// in-domain inputs so that no timed call sees the same (x, u) twice in a row.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "crane3d/crane3d.hpp"

namespace {

struct Inputs {
  std::vector<crane3d::State, Eigen::aligned_allocator<crane3d::State>> x;
  std::vector<crane3d::Control, Eigen::aligned_allocator<crane3d::Control>> u;
  std::vector<crane3d::State, Eigen::aligned_allocator<crane3d::State>> lam;
};

const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs r;
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> U(-1, 1);
    const crane3d::CraneModel model;
    crane3d::CraneData d;
    while (r.x.size() < 256) {
      crane3d::State x;
      x << U(rng), U(rng), 0.5 * U(rng), 0.5 * U(rng), U(rng), U(rng), 2 * U(rng), 2 * U(rng);
      crane3d::Control u(20 * U(rng), 20 * U(rng));
      if (!model.tryCalc(d, x, u)) continue;
      r.x.push_back(x);
      r.u.push_back(u);
      r.lam.push_back(crane3d::State::Random());
    }
    return r;
  }();
  return in;
}

// Calls body(i) once per timed iteration, i cycling through the ring of inputs.
template <class Body>
void overRing(benchmark::State& st, Body&& body) {
  std::size_t i = 0;
  for (auto _ : st) {
    body(i);
    i = (i + 1) & 255;
  }
}

// One Data per input, each with calc done: for the kernels that assume calc ran.
std::vector<crane3d::CraneData, Eigen::aligned_allocator<crane3d::CraneData>> afterCalc(
    const crane3d::CraneModel& model) {
  const Inputs& in = inputs();
  std::vector<crane3d::CraneData, Eigen::aligned_allocator<crane3d::CraneData>> ds(256);
  for (std::size_t k = 0; k < 256; ++k) model.calc(ds[k], in.x[k], in.u[k]);
  return ds;
}

void BM_F(benchmark::State& st) {
  const crane3d::CraneModel model;
  crane3d::CraneData d;
  const Inputs& in = inputs();
  overRing(st, [&](std::size_t i) {
    model.calc(d, in.x[i], in.u[i]);
    benchmark::DoNotOptimize(d.f);
  });
}
BENCHMARK(BM_F);

void BM_F_checked(benchmark::State& st) {
  const crane3d::CraneModel model;
  crane3d::CraneData d;
  const Inputs& in = inputs();
  overRing(st, [&](std::size_t i) {
    benchmark::DoNotOptimize(model.tryCalc(d, in.x[i], in.u[i]));
    benchmark::DoNotOptimize(d.f);
  });
}
BENCHMARK(BM_F_checked);

void BM_F_dFdx_dFdu_fused(benchmark::State& st) {
  const crane3d::CraneModel model;
  crane3d::CraneData d;
  const Inputs& in = inputs();
  overRing(st, [&](std::size_t i) {
    model.calc(d, in.x[i], in.u[i]);
    model.calcDiff(d, in.x[i], in.u[i]);
    benchmark::DoNotOptimize(d.f);
    benchmark::DoNotOptimize(d.df_dx);
    benchmark::DoNotOptimize(d.df_du);
  });
}
BENCHMARK(BM_F_dFdx_dFdu_fused);

// calcDiff alone, given the intermediates calc left (the Data split's point).
void BM_dFdx_dFdu_after_calc(benchmark::State& st) {
  const crane3d::CraneModel model;
  const Inputs& in = inputs();
  auto ds = afterCalc(model);
  overRing(st, [&](std::size_t i) {
    model.calcDiff(ds[i], in.x[i], in.u[i]);
    benchmark::DoNotOptimize(ds[i].df_dx);
  });
}
BENCHMARK(BM_dFdx_dFdu_after_calc);

void BM_dFdp_after_calc(benchmark::State& st) {
  const crane3d::CraneModel model;
  const Inputs& in = inputs();
  auto ds = afterCalc(model);
  overRing(st, [&](std::size_t i) {
    model.calcDiffParams(ds[i], in.x[i], in.u[i]);
    benchmark::DoNotOptimize(ds[i].df_dp);
  });
}
BENCHMARK(BM_dFdp_after_calc);

// Everything the adjoint pass needs at one (t, x, lam): F, Jacobians, -Fx^T lam - g_x.
void BM_adjoint_rhs(benchmark::State& st) {
  const crane3d::CraneModel model;
  crane3d::CraneData d;
  const Inputs& in = inputs();
  crane3d::State out;
  const crane3d::State dg = crane3d::State::Constant(0.1);
  overRing(st, [&](std::size_t i) {
    model.calc(d, in.x[i], in.u[i]);
    model.calcDiff(d, in.x[i], in.u[i]);
    model.adjointRhs(d, in.lam[i], dg, out);
    benchmark::DoNotOptimize(out);
  });
}
BENCHMARK(BM_adjoint_rhs);

// The alternative a user without analytic derivatives has: central differences of F
// over x and u (20 evaluations of F).
void BM_central_difference_jacobian(benchmark::State& st) {
  const crane3d::CraneModel model;
  crane3d::CraneData d;
  const Inputs& in = inputs();
  Eigen::Matrix<double, 8, 10> J;
  overRing(st, [&](std::size_t i) {
    crane3d::State x = in.x[i];
    crane3d::Control u = in.u[i];
    for (int j = 0; j < 10; ++j) {
      double& z = j < 8 ? x[j] : u[j - 8];
      const double z0 = z, h = 1e-6 * std::max(1.0, std::abs(z0));
      z = z0 + h;
      model.calc(d, x, u);
      const crane3d::State fp = d.f;
      z = z0 - h;
      model.calc(d, x, u);
      J.col(j) = (fp - d.f) / (2 * h);
      z = z0;
    }
    benchmark::DoNotOptimize(J);
  });
}
BENCHMARK(BM_central_difference_jacobian);

}  // namespace

BENCHMARK_MAIN();
