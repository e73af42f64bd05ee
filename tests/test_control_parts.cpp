// The pieces the controllers are built from, each against an independent route: the box QP
// (control/box_qp.hpp) against its optimality (KKT) conditions, the DARE
// (control/lqr.hpp) against the scalar Riccati equation's closed-form root and against its
// own residual and the stability of A - B K, the box DDP's backward pass (control/box_ddp.hpp)
// against the condensed QP of a linear-quadratic problem and against projected gradient
// descent on a box.
#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "crane3d/control/box_ddp.hpp"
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

// A linear-quadratic problem: x+ = A x + B u, cost sum x'Q x + u'R u + x_N'Qf x_N, with the
// box lo <= u <= hi on every stage, and its condensed form J(U) = 0.5 U'H U + g'U + c.
struct LqProblem {
  static constexpr int nx = 3, nu = 2;
  using MatX = Eigen::Matrix3d;
  using MatXU = Eigen::Matrix<double, 3, 2>;
  int N;
  MatX A, Q, Qf;
  MatXU B;
  Eigen::Matrix2d R;
  Eigen::Vector3d x0;
  Eigen::Vector2d lo, hi;
  explicit LqProblem(int stages) : N(stages) {
    A << 0.9, 0.2, 0.0, -0.1, 0.95, 0.1, 0.05, 0.0, 1.02;
    B << 0.1, 0.0, 0.3, 0.05, -0.2, 0.4;
    Q = Eigen::Vector3d(2.0, 0.5, 1.0).asDiagonal();
    Qf = Eigen::Vector3d(5.0, 3.0, 4.0).asDiagonal();
    R = Eigen::Vector2d(0.3, 0.7).asDiagonal();
    x0 << 1.0, -0.5, 0.8;
    lo = Eigen::Vector2d::Constant(-1e9);
    hi = Eigen::Vector2d::Constant(1e9);
  }
  std::vector<Eigen::Vector3d> rollout(const Eigen::VectorXd& U) const {
    std::vector<Eigen::Vector3d> X{x0};
    for (int k = 0; k < N; ++k) X.push_back(A * X.back() + B * U.segment<2>(2 * k));
    return X;
  }
  double J(const Eigen::VectorXd& U) const {
    const auto X = rollout(U);
    double J = 0;
    for (int k = 0; k < N; ++k) {
      const Eigen::Vector2d u = U.segment<2>(2 * k);
      J += X[static_cast<std::size_t>(k)].dot(Q * X[static_cast<std::size_t>(k)]) + u.dot(R * u);
    }
    return J + X.back().dot(Qf * X.back());
  }
  // X = S x0 + T U stacked (rows of x_1..x_N), so J is quadratic in U with Hessian H and
  // gradient H U + g
  void condensed(Eigen::MatrixXd& H, Eigen::VectorXd& g) const {
    Eigen::MatrixXd S(3 * N, 3), T = Eigen::MatrixXd::Zero(3 * N, 2 * N);
    Eigen::Matrix3d Ak = Eigen::Matrix3d::Identity();
    for (int k = 0; k < N; ++k) {
      Ak = A * Ak;
      S.middleRows<3>(3 * k) = Ak;
      for (int j = 0; j <= k; ++j) {
        Eigen::Matrix3d P = Eigen::Matrix3d::Identity();
        for (int i = j; i < k; ++i) P = A * P;
        T.block<3, 2>(3 * k, 2 * j) = P * B;
      }
    }
    Eigen::MatrixXd Qbar = Eigen::MatrixXd::Zero(3 * N, 3 * N);
    for (int k = 0; k < N; ++k) Qbar.block<3, 3>(3 * k, 3 * k) = (k == N - 1) ? Qf : Q;
    Eigen::MatrixXd Rbar = Eigen::MatrixXd::Zero(2 * N, 2 * N);
    for (int k = 0; k < N; ++k) Rbar.block<2, 2>(2 * k, 2 * k) = R;
    H = 2 * (T.transpose() * Qbar * T + Rbar);
    g = 2 * T.transpose() * Qbar * S * x0;
  }
  // the backward pass around U, then the forward pass with step 1 (clamped to the box)
  bool ddp(const Eigen::VectorXd& U, double mu, Eigen::VectorXd& U_new,
           crane3d::DdpGains<3, 2>& gains) const {
    const auto X = rollout(U);
    const std::vector<MatX> As(static_cast<std::size_t>(N), A);
    const std::vector<MatXU> Bs(static_cast<std::size_t>(N), B);
    const bool ok = crane3d::boxDdpBackward<3, 2>(
        N, As, Bs, Eigen::Vector3d(2 * Qf * X.back()), Eigen::Matrix3d(2 * Qf), mu,
        [&](int k, crane3d::DdpStage<3, 2>& s) {
          const Eigen::Vector2d u = U.segment<2>(2 * k);
          s.lx = 2 * Q * X[static_cast<std::size_t>(k)];
          s.lxx = 2 * Q;
          s.lu = 2 * R * u;
          s.luu = 2 * R;
          s.lower = lo - u;
          s.upper = hi - u;
        },
        gains);
    if (!ok) return false;
    U_new = U;
    Eigen::Vector3d x = x0;
    for (int k = 0; k < N; ++k) {
      const auto ks = static_cast<std::size_t>(k);
      Eigen::Vector2d u = U.segment<2>(2 * k) + gains.d[ks] + gains.K[ks] * (x - X[ks]);
      u = u.cwiseMax(lo).cwiseMin(hi);
      U_new.segment<2>(2 * k) = u;
      x = A * x + B * u;
    }
    return true;
  }
};

}  // namespace

TEST_CASE("box DDP: on a linear-quadratic problem one pass reaches the condensed QP's optimum",
          "[control]") {
  const LqProblem p(6);
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  p.condensed(H, g);
  const Eigen::VectorXd U_star = -H.ldlt().solve(g);
  Eigen::VectorXd U(12);
  for (int i = 0; i < 12; ++i) U[i] = std::sin(1.3 * i) - 0.2;
  Eigen::VectorXd U_new;
  crane3d::DdpGains<3, 2> gains;
  REQUIRE(p.ddp(U, 0.0, U_new, gains));
  CHECK((U_new - U_star).norm() <= 1e-10 * (1 + U_star.norm()));
  // the predicted decrease of the full step is the exact one on a quadratic
  CHECK(-(gains.dV1 + gains.dV2) == Approx(p.J(U) - p.J(U_star)).epsilon(1e-10));
  // from the optimum there is nothing left to gain
  REQUIRE(p.ddp(U_star, 0.0, U_new, gains));
  CHECK(std::abs(gains.dV1) <= 1e-10 * p.J(U_star));
  CHECK((U_new - U_star).norm() <= 1e-10 * (1 + U_star.norm()));
}

TEST_CASE(
    "box DDP: with binding bounds the step is the box optimum and clamped drives get no "
    "feedback",
    "[control]") {
  LqProblem p(1);
  // the unconstrained optimum is near (0.65, -0.84): the first bound binds, the second not
  p.lo << -0.3, -2.0;
  p.hi << 0.3, 2.0;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  p.condensed(H, g);
  // projected gradient descent on the one stage's box: an independent route to the optimum
  auto projected = [&](const Eigen::VectorXd& grad_offset) {
    Eigen::VectorXd u = Eigen::VectorXd::Zero(2);
    const double step = 1.0 / H.operatorNorm();
    for (int it = 0; it < 20000; ++it)
      u = (u - step * (H * u + grad_offset)).cwiseMax(p.lo).cwiseMin(p.hi);
    return u;
  };
  const Eigen::VectorXd u_star = projected(g);
  const Eigen::VectorXd U = Eigen::Vector2d(0.1, -0.02);
  Eigen::VectorXd U_new;
  crane3d::DdpGains<3, 2> gains;
  REQUIRE(p.ddp(U, 0.0, U_new, gains));
  CHECK((U_new - u_star).norm() <= 1e-9);
  // the bounds bind in one coordinate only (the test would not test the gains otherwise)
  const bool at0 = std::abs(u_star[0]) == 0.3, at1 = std::abs(u_star[1]) == 0.05;
  REQUIRE(at0 != at1);
  const int clamped = at0 ? 0 : 1, free = 1 - clamped;
  CHECK(gains.K[0].row(clamped).norm() == 0.0);
  // the free coordinate's gain is the derivative of the box optimum in x0 (the active set
  // holds nearby): central differences of projected gradient descent
  const Eigen::MatrixXd dg_dx0 = [&] {
    Eigen::MatrixXd G(2, 3);
    const double h = 1e-5;
    for (int j = 0; j < 3; ++j) {
      LqProblem q = p;
      q.x0[j] += h;
      Eigen::MatrixXd Hq;
      Eigen::VectorXd gp, gm;
      q.condensed(Hq, gp);
      q.x0[j] -= 2 * h;
      q.condensed(Hq, gm);
      G.col(j) = (projected(gp) - projected(gm)) / (2 * h);
    }
    return G;
  }();
  CHECK((gains.K[0].row(free).transpose() - dg_dx0.row(free).transpose()).norm() <= 1e-6);
}

TEST_CASE("box DDP: a stage whose Q_uu is not positive definite fails the pass", "[control]") {
  const LqProblem p(3);
  const std::vector<Eigen::Matrix3d> As(3, p.A);
  const std::vector<Eigen::Matrix<double, 3, 2>> Bs(3, p.B);
  crane3d::DdpGains<3, 2> gains;
  auto concave = [](int, crane3d::DdpStage<3, 2>& s) {
    s.lx.setZero();
    s.lxx.setZero();
    s.lu.setOnes();
    s.luu = -Eigen::Matrix2d::Identity();
    s.lower.setConstant(-1);
    s.upper.setConstant(1);
  };
  CHECK_FALSE(crane3d::boxDdpBackward<3, 2>(3, As, Bs, Eigen::Vector3d::Zero(),
                                            Eigen::Matrix3d::Zero(), 0.0, concave, gains));
  // mu makes it positive definite again
  CHECK(crane3d::boxDdpBackward<3, 2>(3, As, Bs, Eigen::Vector3d::Zero(), Eigen::Matrix3d::Zero(),
                                      2.0, concave, gains));
}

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
