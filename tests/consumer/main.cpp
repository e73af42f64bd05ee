// Consumer of the installed package: at rest with a push u_x the cart accelerates at
// u_x / (m_cart + m_bridge) and the rope angle at -u_x / ((m_cart + m_bridge) l).
#include <cmath>
#include <crane3d/crane3d.hpp>
#include <cstdio>

int main() {
  const crane3d::CraneModel model;
  crane3d::CraneData data;
  const crane3d::State x = crane3d::State::Zero();
  const crane3d::Control u(6.0, 0.0);
  model.calcDiffChecked(data, x, u);
  const double M = model.params().m_cart + model.params().m_bridge;
  const double expect_acc = 6.0 / M, expect_ang = -6.0 / (M * model.params().rope_length);
  const bool ok = std::abs(data.f[4] - expect_acc) < 1e-12 &&
                  std::abs(data.f[6] - expect_ang) < 1e-12 && data.df_dx.allFinite();
  std::printf("consumer: xddot = %.6f (expected %.6f), alphaddot_x = %.6f (expected %.6f): %s\n",
              data.f[4], expect_acc, data.f[6], expect_ang, ok ? "ok" : "MISMATCH");
  return ok ? 0 : 1;
}
