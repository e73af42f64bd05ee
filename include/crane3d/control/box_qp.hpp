// crane3d: min 0.5 d'H d + g'd subject to lo <= d <= hi for a small positive definite H
// (the per-stage control problem of the MPC's box-constrained DDP, control/mpc.hpp), solved
// exactly. free[i] tells whether d_i is off its bounds.
//
// Exact rather than iterative (projected Newton, as in Crocoddyl's box DDP): with one
// input per drive there are two or three, so the optimum is found among the 3^n faces of
// the box (each variable free, at its lower or at its upper bound): on each face the free
// variables solve a reduced system, and the best feasible point is the optimum (H is
// positive definite, so it is unique).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <limits>

namespace crane3d {

template <int N>
Eigen::Matrix<double, N, 1> boxQp(const Eigen::Matrix<double, N, N>& H,
                                  const Eigen::Matrix<double, N, 1>& g,
                                  const Eigen::Matrix<double, N, 1>& lo,
                                  const Eigen::Matrix<double, N, 1>& hi, bool free[N]) {
  using Vec = Eigen::Matrix<double, N, 1>;
  auto value = [&](const Vec& d) { return 0.5 * d.dot(H * d) + g.dot(d); };
  const Vec dn = -H.ldlt().solve(g);
  if ((dn.array() >= lo.array()).all() && (dn.array() <= hi.array()).all()) {
    for (int i = 0; i < N; ++i) free[i] = true;
    return dn;
  }
  Vec best = Vec::Zero();
  double vbest = std::numeric_limits<double>::infinity();
  if constexpr (N == 1) {
    best[0] = std::min(std::max(dn[0], lo[0]), hi[0]);
    free[0] = false;
  } else if constexpr (N == 2) {
    // the optimum lies on an edge, where the 1D problem is minimised by clipping
    for (int i = 0; i < 2; ++i) {
      const int j = 1 - i;
      for (double b : {lo[i], hi[i]}) {
        Vec d;
        d[i] = b;
        const double dj = -(g[j] + H(j, i) * b) / H(j, j);
        d[j] = std::min(std::max(dj, lo[j]), hi[j]);
        const double v = value(d);
        if (v < vbest) {
          vbest = v;
          best = d;
          free[i] = false;
          free[j] = d[j] > lo[j] && d[j] < hi[j];
        }
      }
    }
  } else {
    // every face with at least one bound active (the interior was tried above)
    int faces = 1;
    for (int i = 0; i < N; ++i) faces *= 3;
    for (int f = 1; f < faces; ++f) {
      int code = f, nfree = 0;
      int state[N];  // 0 free, 1 at lo, 2 at hi
      Vec d = Vec::Zero();
      for (int i = 0; i < N; ++i) {
        state[i] = code % 3;
        code /= 3;
        if (state[i] == 0) ++nfree;
        if (state[i] == 1) d[i] = lo[i];
        if (state[i] == 2) d[i] = hi[i];
      }
      if (nfree > 0) {
        // H_ff d_f = -(g_f + H_fb d_b)
        Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, N, N> Hff(nfree, nfree);
        Eigen::Matrix<double, Eigen::Dynamic, 1, 0, N, 1> rhs(nfree);
        int fi = 0;
        for (int i = 0; i < N; ++i) {
          if (state[i] != 0) continue;
          int fj = 0;
          double r = -g[i];
          for (int j = 0; j < N; ++j) {
            if (state[j] == 0) {
              Hff(fi, fj++) = H(i, j);
            } else {
              r -= H(i, j) * d[j];
            }
          }
          rhs[fi++] = r;
        }
        const Eigen::Matrix<double, Eigen::Dynamic, 1, 0, N, 1> df = Hff.ldlt().solve(rhs);
        fi = 0;
        bool feasible = true;
        for (int i = 0; i < N; ++i) {
          if (state[i] != 0) continue;
          d[i] = df[fi++];
          feasible = feasible && d[i] >= lo[i] && d[i] <= hi[i];
        }
        if (!feasible) continue;
      }
      const double v = value(d);
      if (v < vbest) {
        vbest = v;
        best = d;
        for (int i = 0; i < N; ++i) free[i] = state[i] == 0;
      }
    }
  }
  return best;
}

}  // namespace crane3d
