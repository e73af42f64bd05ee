// crane3d: the discrete-time LQR of a linearisation, x+ = A x + B u with stage cost
// x'Q x + u'R u: the cost-to-go P, the fixed point of the Riccati recursion
//   P <- Q + A'P A - A'P B (R + B'P B)^-1 B'P A,
// and the gain K = (R + B'P B)^-1 B'P A of u = -K x. The MPC's terminal cost
// (control/mpc.hpp) and the closed-loop example src/lqr_transfer use it.
//
// The fixed-point iteration rather than a Schur-vector solver: for the few states of a
// crane model it converges in some hundred iterations of small fixed-size products, needs
// no QZ decomposition (Eigen has none), and each iterate is symmetrised, so P stays
// symmetric positive semi-definite in rounding.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>

namespace crane3d {

template <int NX, int NU>
struct DareSolution {
  Eigen::Matrix<double, NX, NX> P;  // the cost-to-go (the last iterate)
  Eigen::Matrix<double, NU, NX> K;  // u = -K x
  int iterations = 0;
  bool converged = false;  // ||P_{k+1} - P_k|| <= rtol ||P_{k+1}|| was reached
  bool finite = true;      // false: the iteration diverged (an unstabilisable pair)
};

template <int NX, int NU>
DareSolution<NX, NU> solveDare(const Eigen::Matrix<double, NX, NX>& A,
                               const Eigen::Matrix<double, NX, NU>& B,
                               const Eigen::Matrix<double, NX, NX>& Q,
                               const Eigen::Matrix<double, NU, NU>& R, double rtol = 1e-10,
                               int max_iterations = 20000) {
  DareSolution<NX, NU> s;
  Eigen::Matrix<double, NX, NX> P = Q;
  for (int it = 0; it < max_iterations; ++it) {
    const Eigen::Matrix<double, NU, NU> S = R + B.transpose() * P * B;
    const Eigen::Matrix<double, NX, NU> APB = A.transpose() * P * B;
    Eigen::Matrix<double, NX, NX> next =
        Q + A.transpose() * P * A - APB * S.ldlt().solve(APB.transpose());
    next = 0.5 * (next + next.transpose());
    const double change = (next - P).norm();
    P = next;
    s.iterations = it + 1;
    // the norm squares the entries: past ~1e154 it is inf while P is still finite, and
    // the relative test would pass on a diverging iteration
    const double scale = P.norm();
    if (!P.allFinite() || !std::isfinite(scale)) {
      s.finite = false;
      break;
    }
    if (change <= rtol * scale) {
      s.converged = true;
      break;
    }
  }
  s.P = P;
  const Eigen::Matrix<double, NU, NU> S = R + B.transpose() * P * B;
  s.K = S.ldlt().solve(B.transpose() * P * A);
  return s;
}

}  // namespace crane3d
