// crane3d: the backward pass of box-constrained differential dynamic programming
// (control-limited DDP, Gauss-Newton / iLQR form) for
//
//   min_U  sum_{k<N} l_k(x_k, u_k) + l_N(x_N)   s.t.  x_{k+1} = f_k(x_k, u_k),  lo_k <= u_k <= hi_k
//
// around a nominal trajectory (X, U) with the dynamics' sensitivities A_k = df_k/dx,
// B_k = df_k/du. From the terminal cost-to-go (V_x, V_xx) = (dl_N/dx, d2l_N/dx2) back to
// k = 0, each stage's Q-function
//   Q_x = l_x + A'V_x,  Q_u = l_u + B'V_x,  Q_xx = l_xx + A'V_xx A,
//   Q_uu = l_uu + B'V_xx B,  Q_ux = B'V_xx A
// gives the step d_k = argmin 0.5 d'(Q_uu + mu I) d + Q_u'd on the box lo_k - u_k <= d <=
// hi_k - u_k (box_qp.hpp, exact), the feedback gain K_k on the free directions only (the
// rows of the clamped controls are zero: a clamped drive does not react to the state), and
// V_x, V_xx for the next stage. The predicted decrease of a forward pass with step length
// alpha is -(alpha dV1 + alpha^2 dV2). The forward pass (u_k = U_k + alpha d_k +
// K_k (x_k - X_k), clamped to the box) and its line search belong to the caller: they
// roll out the caller's model (the MPC, control/mpc.hpp).
//
// The regularisation mu is added to Q_uu for the step and the gains only; the value
// function's update uses Q_uu itself, as in the MPC it was taken from.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <vector>

#include "crane3d/control/box_qp.hpp"

namespace crane3d {

// One stage's cost derivatives at the nominal (x_k, u_k) and its box for the step d.
template <int NX, int NU>
struct DdpStage {
  Eigen::Matrix<double, NX, 1> lx;
  Eigen::Matrix<double, NX, NX> lxx;
  Eigen::Matrix<double, NU, 1> lu;
  Eigen::Matrix<double, NU, NU> luu;
  Eigen::Matrix<double, NU, 1> lower, upper;  // lo_k - u_k, hi_k - u_k
};

template <int NX, int NU>
struct DdpGains {
  std::vector<Eigen::Matrix<double, NU, 1>> d;   // feed-forward steps
  std::vector<Eigen::Matrix<double, NU, NX>> K;  // feedback gains
  double dV1 = 0, dV2 = 0;                       // sum d'Q_u, sum 0.5 d'Q_uu d
};

// The backward pass over N stages: stage(k, DdpStage&) fills stage k's derivatives and box
// (k from N - 1 down to 0), A[k], B[k] are the sensitivities, (Vx, Vxx) the terminal
// cost-to-go. Fills out.d, out.K (resized to N) and the predicted-decrease terms. Returns
// false, leaving out partly written, when some Q_uu + mu I is not positive definite.
template <int NX, int NU, class StageFn>
bool boxDdpBackward(int N, const std::vector<Eigen::Matrix<double, NX, NX>>& A,
                    const std::vector<Eigen::Matrix<double, NX, NU>>& B,
                    Eigen::Matrix<double, NX, 1> Vx, Eigen::Matrix<double, NX, NX> Vxx, double mu,
                    StageFn&& stage, DdpGains<NX, NU>& out) {
  using Vec = Eigen::Matrix<double, NX, 1>;
  using VecU = Eigen::Matrix<double, NU, 1>;
  using MatX = Eigen::Matrix<double, NX, NX>;
  using MatXU = Eigen::Matrix<double, NX, NU>;
  using MatU = Eigen::Matrix<double, NU, NU>;
  using Gain = Eigen::Matrix<double, NU, NX>;
  out.d.resize(static_cast<std::size_t>(N));
  out.K.resize(static_cast<std::size_t>(N));
  out.dV1 = out.dV2 = 0;
  DdpStage<NX, NU> s;
  for (int k = N - 1; k >= 0; --k) {
    const auto ks = static_cast<std::size_t>(k);
    stage(k, s);
    const MatX& Ak = A[ks];
    const MatXU& Bk = B[ks];
    const MatXU VB = Vxx * Bk;
    const Vec Qx = s.lx + Ak.transpose() * Vx;
    const VecU Qu = s.lu + Bk.transpose() * Vx;
    const MatX Qxx = s.lxx + Ak.transpose() * Vxx * Ak;
    MatU Quu = s.luu + Bk.transpose() * VB;
    const Gain Qux = VB.transpose() * Ak;
    Quu = 0.5 * (Quu + Quu.transpose());
    const MatU Qr = Quu + mu * MatU::Identity();
    const Eigen::LLT<MatU> llt(Qr);
    if (llt.info() != Eigen::Success) return false;
    bool free[NU];
    bool all_free = true;
    const VecU d = boxQp<NU>(Qr, Qu, s.lower, s.upper, free);
    for (int i = 0; i < NU; ++i) all_free = all_free && free[i];
    Gain K = Gain::Zero();
    if (all_free) {
      K = -llt.solve(Qux);
    } else {
      // the free directions' gains: the reduced system of the free rows
      int nf = 0;
      int idx[NU] = {};
      for (int i = 0; i < NU; ++i)
        if (free[i]) idx[nf++] = i;
      if (nf == 1) {
        K.row(idx[0]) = -Qux.row(idx[0]) / Qr(idx[0], idx[0]);
      } else if constexpr (NU > 1) {
        if (nf > 1) {
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, NU, NU> Hf(nf, nf);
          Eigen::Matrix<double, Eigen::Dynamic, NX, 0, NU, NX> Gf(nf, NX);
          for (int a = 0; a < nf; ++a) {
            for (int b = 0; b < nf; ++b) Hf(a, b) = Qr(idx[a], idx[b]);
            Gf.row(a) = Qux.row(idx[a]);
          }
          const Eigen::Matrix<double, Eigen::Dynamic, NX, 0, NU, NX> Kf = -Hf.llt().solve(Gf);
          for (int a = 0; a < nf; ++a) K.row(idx[a]) = Kf.row(a);
        }
      }
    }
    out.d[ks] = d;
    out.K[ks] = K;
    out.dV1 += d.dot(Qu);
    out.dV2 += 0.5 * d.dot(Quu * d);
    Vx = Qx + K.transpose() * (Quu * d) + K.transpose() * Qu + Qux.transpose() * d;
    Vxx = Qxx + K.transpose() * Quu * K + K.transpose() * Qux + Qux.transpose() * K;
    Vxx = 0.5 * (Vxx + Vxx.transpose());
  }
  return true;
}

}  // namespace crane3d
