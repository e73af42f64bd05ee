// The pieces the controllers are built from, each against an independent route: the box QP
// (control/box_qp.hpp) against its optimality (KKT) conditions, the DARE
// (control/lqr.hpp) against the scalar Riccati equation's closed-form root and against its
// own residual and the stability of A - B K.
#include <Eigen/Eigenvalues>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "crane3d/control/box_qp.hpp"
#include "crane3d/control/lqr.hpp"

namespace {

// KKT of min 0.5 d'H d + g'd on a box: the gradient H d + g vanishes in the free
// coordinates, is >= 0 at a lower bound and <= 0 at an upper one.
template <int N>
void checkKkt(const Eigen::Matrix<double, N, N>& H, const Eigen::Matrix<double, N, 1>& g,
              const Eigen::Matrix<double, N, 1>& lo, const Eigen::Matrix<double, N, 1>& hi,
              const Eigen::Matrix<double, N, 1>& d, const bool* free) {
  const Eigen::Matrix<double, N, 1> grad = H * d + g;
  const double scale = 1e-9 * (1 + g.norm() + H.norm());
  for (int i = 0; i < N; ++i) {
    REQUIRE(d[i] >= lo[i]);
    REQUIRE(d[i] <= hi[i]);
    if (free[i]) {
      CHECK(std::abs(grad[i]) <= scale);
    } else if (d[i] == lo[i]) {
      CHECK(grad[i] >= -scale);
    } else {
      REQUIRE(d[i] == hi[i]);
      CHECK(grad[i] <= scale);
    }
  }
}

template <int N>
void randomBoxQps(int trials) {
  std::mt19937 rng(42 + N);
  std::normal_distribution<double> n01;
  for (int t = 0; t < trials; ++t) {
    Eigen::Matrix<double, N, N> L;
    for (int i = 0; i < N; ++i)
      for (int j = 0; j < N; ++j) L(i, j) = n01(rng);
    const Eigen::Matrix<double, N, N> H =
        L * L.transpose() + 0.1 * Eigen::Matrix<double, N, N>::Identity();
    Eigen::Matrix<double, N, 1> g, lo, hi;
    for (int i = 0; i < N; ++i) {
      g[i] = 3 * n01(rng);
      lo[i] = -std::abs(n01(rng));
      hi[i] = std::abs(n01(rng));
    }
    bool free[N];
    const Eigen::Matrix<double, N, 1> d = crane3d::boxQp<N>(H, g, lo, hi, free);
    checkKkt<N>(H, g, lo, hi, d, free);
  }
}

}  // namespace

TEST_CASE("box QP: the result satisfies the KKT conditions for 1, 2 and 3 inputs", "[control]") {
  randomBoxQps<1>(200);
  randomBoxQps<2>(200);
  randomBoxQps<3>(200);
  randomBoxQps<4>(50);
}

TEST_CASE("DARE: the scalar case equals the closed-form root of the Riccati equation",
          "[control]") {
  // P = q + a^2 P - a^2 b^2 P^2 / (r + b^2 P)  <=>  b^2 P^2 + (r - a^2 r - q b^2) P - q r = 0
  for (double a : {0.5, 1.0, 1.2}) {
    const double b = 0.3, q = 2.0, r = 0.7;
    const double B2 = b * b, lin = r - a * a * r - q * B2;
    const double P_exact = (-lin + std::sqrt(lin * lin + 4 * B2 * q * r)) / (2 * B2);
    const auto s = crane3d::solveDare<1, 1>(
        Eigen::Matrix<double, 1, 1>(a), Eigen::Matrix<double, 1, 1>(b),
        Eigen::Matrix<double, 1, 1>(q), Eigen::Matrix<double, 1, 1>(r), 1e-14, 100000);
    CHECK(s.converged);
    CHECK(s.P(0, 0) == Approx(P_exact).epsilon(1e-10));
    CHECK(s.K(0, 0) == Approx(b * P_exact * a / (r + B2 * P_exact)).epsilon(1e-10));
  }
}

TEST_CASE("DARE: a damped oscillator pair: residual zero, A - B K stable", "[control]") {
  Eigen::Matrix2d A;
  A << 1.0, 0.05, -0.4, 0.98;
  const Eigen::Vector2d B(0.0, 0.05);
  const Eigen::Matrix2d Q = Eigen::Vector2d(10.0, 1.0).asDiagonal();
  const Eigen::Matrix<double, 1, 1> R(0.1);
  const auto s = crane3d::solveDare<2, 1>(A, B, Q, R, 1e-13, 100000);
  REQUIRE(s.converged);
  const double S = R(0, 0) + B.dot(s.P * B);
  const Eigen::Matrix2d residual =
      Q + A.transpose() * s.P * A - (A.transpose() * s.P * B) * (B.transpose() * s.P * A) / S - s.P;
  CHECK(residual.norm() <= 1e-9 * s.P.norm());
  const Eigen::Matrix2d Acl = A - B * s.K;
  CHECK(Acl.eigenvalues().cwiseAbs().maxCoeff() < 1.0);
  // an unstabilisable pair (an unstable mode B cannot reach) diverges and says so
  Eigen::Matrix2d Au;
  Au << 1.5, 0.0, 0.0, 0.98;
  const Eigen::Vector2d Bu(0.0, 1.0);
  const auto u = crane3d::solveDare<2, 1>(Au, Bu, Q, R, 1e-13, 5000);
  CHECK_FALSE(u.converged);
  CHECK_FALSE(u.finite);
}
