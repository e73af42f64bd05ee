// lqr_transfer: a closed-loop anti-sway controller built on crane3d.
//
// Discrete-time LQR on the linearisation at the target (the crane at rest there), with a
// zero-order hold of dt: the controller samples the state, computes
// u = sat(-K (x - x_target)), and the plant, the full nonlinear model, is integrated
// with CVODES over one sample. It moves the load from (0, 0) to (1.0, 0.5) m and reports
// the final position error and the residual sway once the cart has arrived.
#include <algorithm>
#include <cmath>
#include <crane3d/control/lqr.hpp>
#include <crane3d/cvodes.hpp>
#include <cstdio>
#include <unsupported/Eigen/MatrixFunctions>

namespace {

using Mat8 = Eigen::Matrix<double, 8, 8>;
using Mat82 = Eigen::Matrix<double, 8, 2>;

double ropeAngleDeg(const crane3d::State& x) {
  const double s = std::sqrt(std::pow(std::sin(x[2]), 2) + std::pow(std::sin(x[3]), 2));  // (5)
  return std::asin(std::min(1.0, s)) * 180.0 / 3.141592653589793;
}

}  // namespace

int main() {
  const crane3d::CraneModel model;  // the lab crane
  const double dt = 0.02, u_max = 30.0, t_end = 15.0;
  crane3d::State target = crane3d::State::Zero();
  target[0] = 1.0;
  target[1] = 0.5;

  // linearisation at the target, then zero-order-hold discretisation
  crane3d::CraneData data;
  model.calcDiffChecked(data, target, crane3d::Control::Zero());
  Eigen::Matrix<double, 10, 10> M = Eigen::Matrix<double, 10, 10>::Zero();
  M.topLeftCorner<8, 8>() = data.df_dx * dt;
  M.topRightCorner<8, 2>() = data.df_du * dt;
  const Eigen::Matrix<double, 10, 10> E = M.exp();
  const Mat8 Ad = E.topLeftCorner<8, 8>();
  const Mat82 Bd = E.topRightCorner<8, 2>();
  Eigen::Matrix<double, 8, 1> q;
  q << 1000, 1000, 1e4, 1e4, 1, 1, 50, 50;  // position, sway, and their rates
  // the DARE's fixed point (crane3d/control/lqr.hpp); 1e-12: the gain to ~10 digits
  const auto lqr = crane3d::solveDare<8, 2>(Ad, Bd, Mat8(q.asDiagonal()),
                                            1e-3 * Eigen::Matrix2d::Identity(), 1e-12, 100000);
  if (!lqr.converged) {
    std::fprintf(stderr, "lqr_transfer: the Riccati iteration did not converge\n");
    return 1;
  }
  const Eigen::Matrix<double, 2, 8> K = lqr.K;

  crane3d::SolverOptions opts;
  opts.rtol = 1e-8;
  opts.atol = 1e-10;
  crane3d::State x = crane3d::State::Zero();
  double t = 0.0, arrived = -1.0, residual = 0.0, max_sway = 0.0, max_u = 0.0;
  long steps = 0;
  Eigen::VectorXd grid(2);
  crane3d::RowMatrixX2 U(1, 2);
  try {
    while (t < t_end - 1e-12) {
      crane3d::Control u = -K * (x - target);
      u = u.cwiseMax(-u_max).cwiseMin(u_max);
      max_u = std::max(max_u, u.cwiseAbs().maxCoeff());
      grid << t, t + dt;
      U.row(0) = u.transpose();
      const crane3d::Trajectory tr = crane3d::simulate(model, x, grid, U, opts);
      x = tr.x.row(1).transpose();
      steps += tr.stats.steps;
      t += dt;
      const double err = std::hypot(x[0] - target[0], x[1] - target[1]);
      if (arrived < 0 && err < 0.01) arrived = t;
      max_sway = std::max(max_sway, ropeAngleDeg(x));
      if (arrived >= 0) residual = std::max(residual, ropeAngleDeg(x));
    }
  } catch (const crane3d::SolverError& e) {
    std::fprintf(stderr, "lqr_transfer: %s\n", e.what());
    return 1;
  }
  const double err = std::hypot(x[0] - target[0], x[1] - target[1]);
  std::printf("lqr_transfer: LQR at the target, dt = %.0f ms, |u| <= %.0f N, %ld solver steps\n",
              dt * 1e3, u_max, steps);
  std::printf("  arrived within 1 cm at t = %.2f s; final error %.2f mm at t = %.0f s\n", arrived,
              err * 1e3, t_end);
  std::printf("  max rope angle %.3f deg; residual sway after arrival %.3f deg; max |u| %.1f N\n",
              max_sway, residual, max_u);
  return (arrived >= 0 && err < 0.01) ? 0 : 1;
}
