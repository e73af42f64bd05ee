// crane3d: built-in scenarios shared by the tests, the benchmarks, the examples and the
// Python package, so that every figure quoted for "transfer" is for the same problem.
#pragma once

#include <cmath>

#include "crane3d/sim/cost.hpp"
#include "crane3d/sim/integrate.hpp"

namespace crane3d {

struct Scenario {
  Params params;
  State x0 = State::Zero();
  Eigen::VectorXd t_grid;
  RowMatrixX2 U;
  QuadraticCost cost;
  SolverOptions options;
};

// "transfer": lab crane, T = 5 s in N equal intervals,
// U_k = [12 sin(2 pi k / N) + 4, 8 cos(2 pi k / N)] N, x0 = 0, x_ref = [1, 0.5, 0...],
// Q = diag(1, 1, 10, 10, 0.1, 0.1, 1, 1), R = 1e-3 I, Qf = 100 I, rtol 1e-8, atol 1e-10.
// N and T may be changed for scaling studies; the control keeps its shape.
inline Scenario transferScenario(int N = 100, double T = 5.0) {
  if (N < 1 || !(T > 0)) throw std::invalid_argument("transferScenario: need N >= 1 and T > 0");
  Eigen::Matrix<double, kNx, 1> q;
  q << 1, 1, 10, 10, 0.1, 0.1, 1, 1;
  State ref = State::Zero();
  ref[0] = 1.0;
  ref[1] = 0.5;
  Scenario s{Params{},
             State::Zero(),
             Eigen::VectorXd::LinSpaced(N + 1, 0.0, T),
             RowMatrixX2(N, kNu),
             QuadraticCost(q.asDiagonal().toDenseMatrix(), 1e-3 * Eigen::Matrix2d::Identity(),
                           100.0 * Eigen::Matrix<double, kNx, kNx>::Identity(), ref),
             SolverOptions{}};
  const double two_pi = 6.283185307179586;
  for (int k = 0; k < N; ++k) {
    s.U(k, 0) = 12.0 * std::sin(two_pi * k / N) + 4.0;
    s.U(k, 1) = 8.0 * std::cos(two_pi * k / N);
  }
  s.options.rtol = 1e-8;
  s.options.atol = 1e-10;
  return s;
}

}  // namespace crane3d
