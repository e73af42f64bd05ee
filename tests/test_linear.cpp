// The linearisation at rest against the classical linear crane, written from physics.
//
// Per axis: a carriage of mass M pulled by force F, a point load m on a massless rope
// of length l, small angle a (load displaced by l a in the direction of motion). To first
// order the rope tension is m g, its horizontal pull on the carriage m g a, and the load's
// horizontal acceleration is xddot + l addot = -g a. Hence
//     M xddot = F + m g a - k xdot,      l addot = -xddot - g a,
// with k = -b'(0) the slope of the resistance at v = 0. Along x the carriage is cart plus
// bridge, along y the cart alone; with an actuator F = gain s - (emf + rotor_fc / v_eps) v
// and M grows by the reflected rotor inertia.
#include <Eigen/Eigenvalues>
#include <catch2/catch.hpp>

#include "support.hpp"

using namespace testing;

namespace {

void classicalAxis(double M, double m, double l, double g, double k, double gain, Mat8& A,
                   Eigen::Matrix<double, 8, 2>& B, int axis) {
  const int pos = axis, ang = 2 + axis, vel = 4 + axis, angvel = 6 + axis;
  A(pos, vel) = 1;
  A(ang, angvel) = 1;
  // xddot = (F + m g a - k v) / M
  A(vel, ang) = m * g / M;
  A(vel, vel) = -k / M;
  B(vel, axis) = gain / M;
  // addot = -(xddot + g a) / l
  A(angvel, ang) = -(m * g / M + g) / l;
  A(angvel, vel) = k / (M * l);
  B(angvel, axis) = -gain / (M * l);
}

}  // namespace

TEST_CASE("Linearisation at rest equals the classical linear crane") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const Params& p = set.p;
      double kx = 0, ky = 0;
      if (p.friction != crane3d::FrictionKind::none) {
        kx = p.c_x;
        ky = p.c_y;
      }
      if (p.friction == crane3d::FrictionKind::coulomb_viscous) {
        kx += p.fc_x / p.v_eps;
        ky += p.fc_y / p.v_eps;
      }
      double Mx = p.m_cart + p.m_bridge, My = p.m_cart, gx = 1, gy = 1;
      if (p.actuator) {
        kx += p.emf_x + p.rotor_fc_x / p.v_eps;
        ky += p.emf_y + p.rotor_fc_y / p.v_eps;
        Mx += p.inertia_x;
        My += p.inertia_y;
        gx = p.gain_x;
        gy = p.gain_y;
      }
      Mat8 A = Mat8::Zero();
      Eigen::Matrix<double, 8, 2> B = Eigen::Matrix<double, 8, 2>::Zero();
      classicalAxis(Mx, p.m_load, p.rope_length, p.g, kx, gx, A, B, 0);
      classicalAxis(My, p.m_load, p.rope_length, p.g, ky, gy, A, B, 1);

      const CraneModel model(p);
      CraneData d;
      Vec8 x = Vec8::Zero();
      x[0] = 0.7;  // the crane's position does not matter
      x[1] = -1.3;
      model.calcDiffChecked(d, x, Vec2::Zero());
      CHECK(relErr(d.df_dx, A) <= 1e-13);
      CHECK(relErr(d.df_du, B, 1e-3) <= 1e-13);

      // Frictionless: the pendulum frequency is sqrt(g (M + m) / (M l)) per axis.
      if (p.friction == crane3d::FrictionKind::none && !p.actuator) {
        const Eigen::VectorXcd ev = d.df_dx.eigenvalues();
        const double wx = std::sqrt(p.g * (Mx + p.m_load) / (Mx * p.rope_length));
        const double wy = std::sqrt(p.g * (My + p.m_load) / (My * p.rope_length));
        int found_x = 0, found_y = 0;
        for (int i = 0; i < 8; ++i) {
          if (std::abs(std::abs(ev[i].imag()) - wx) < 1e-9 && std::abs(ev[i].real()) < 1e-9)
            ++found_x;
          if (std::abs(std::abs(ev[i].imag()) - wy) < 1e-9 && std::abs(ev[i].real()) < 1e-9)
            ++found_y;
        }
        CHECK(found_x == 2);
        CHECK(found_y == 2);
      }
    }
  }
}
