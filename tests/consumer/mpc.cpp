// Consumer of the installed core alone (crane3d::crane3d: Eigen and threads, no SUNDIALS):
// the MPC moves the lab crane's load 0.3 m in x from its sensors and leaves it hanging
// still, on a plant stepped by DOP853. The physics it must meet: the cart at the target
// within 1 cm and the rope within 0.5 deg of the vertical after 6 s; and the CVODES
// methods, absent here, are a named error rather than a link failure.
#include <cmath>
#include <crane3d/mpc.hpp>
#include <cstdio>

int main() {
  const crane3d::CraneModel model;
  crane3d::MpcOptions o;
  crane3d::State target = crane3d::State::Zero();
  target[0] = 0.3;
  crane3d::Mpc mpc(model, o, target);
  crane3d::SolverOptions plant;
  plant.method = crane3d::Method::dop853;
  plant.rtol = 1e-9;
  crane3d::State x = crane3d::State::Zero();
  double worst_late = 0;
  for (int k = 0; k < 160; ++k) {  // 8 s at 50 ms
    const crane3d::Measurement y = crane3d::sensorOutput(x);
    const crane3d::Control u = mpc(k * o.dt, y);
    x = crane3d::step(model, x, u, o.dt, plant).x;
    if (k * o.dt > 6.0) worst_late = std::max(worst_late, std::hypot(x[2], x[3]));
  }
  const double err = std::hypot(x[0] - 0.3, x[1]);
  bool named = false;
  crane3d::SolverOptions bdf;
  bdf.method = crane3d::Method::bdf;
  try {
    crane3d::step(model, x, crane3d::Control::Zero(), 0.05, bdf);
  } catch (const crane3d::UnavailableMethodError&) {
    named = true;
  }
  const bool ok = err < 0.01 && worst_late < 0.5 * M_PI / 180 && named;
  std::printf("consumer (core only): MPC error %.2e m, late sway %.3f deg, bdf %s: %s\n", err,
              worst_late * 180 / M_PI, named ? "a named error" : "NOT refused",
              ok ? "ok" : "MISMATCH");
  return ok ? 0 : 1;
}
