// Analytic Jacobians judged three ways: automatic differentiation of the same templated
// F (Eigen's AutoDiffScalar), central differences, and, for the adjoint, the gradient of
// the Hamiltonian H = lam^T F + g computed by forward-mode AD.
#include <catch2/catch.hpp>

#include "support.hpp"

using namespace testing;

TEST_CASE("dF/dx and dF/du equal automatic differentiation to 1e-10") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d;
      Sampler sampler(3, set.max_angle);
      double worst_f = 0, worst_x = 0, worst_u = 0;
      for (int k = 0; k < 1000; ++k) {
        const Sample s = sampler.draw(model);
        model.calc(d, s.x, s.u);
        model.calcDiff(d, s.x, s.u);
        const AdJacobians ad = adJacobians(set.p, s.x, s.u);
        worst_f = std::max(worst_f, relErr(d.f, ad.f));
        worst_x = std::max(worst_x, relErr(d.df_dx, ad.df_dx));
        worst_u = std::max(worst_u, relErr(d.df_du, ad.df_du, 1e-3));
      }
      INFO("worst relative error: f " << worst_f << ", df_dx " << worst_x << ", df_du " << worst_u);
      // F itself to rounding: the double path takes the model's sin and cos, the AD path
      // the library's, and each is within an ulp
      CHECK(worst_f <= 1e-13);
      CHECK(worst_x <= 1e-10);
      CHECK(worst_u <= 1e-10);
    }
  }
}

TEST_CASE("dF/dp equals automatic differentiation to 1e-10") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d;
      Sampler sampler(5, set.max_angle);
      double worst = 0;
      for (int k = 0; k < 500; ++k) {
        const Sample s = sampler.draw(model);
        model.calc(d, s.x, s.u);
        model.calcDiffParams(d, s.x, s.u);
        worst = std::max(worst, relErr(d.df_dp, adParamJacobian(set.p, s.x, s.u)));
      }
      INFO("worst relative error of df_dp: " << worst);
      CHECK(worst <= 1e-10);
    }
  }
}

TEST_CASE("The structure the step sensitivities rely on: translation invariance, kinematic rows") {
  // CraneModel::kTranslationStates and kKinematicRows, judged on F itself and on its
  // automatic derivatives (not on calcDiff, whose structure they describe)
  constexpr int P = CraneModel::kTranslationStates, Q = CraneModel::kKinematicRows;
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      Sampler sampler(11, set.max_angle);
      for (int k = 0; k < 200; ++k) {
        const Sample s = sampler.draw(model);
        const AdJacobians ad = adJacobians(set.p, s.x, s.u);
        Vec8 moved = s.x;
        moved.head<P>() += Eigen::Vector2d(3.7, -1.9);
        REQUIRE(evalF(model, moved, s.u) == evalF(model, s.x, s.u));
        REQUIRE(ad.df_dx.leftCols<P>().isZero(0.0));
        REQUIRE(ad.df_dx.topRows<Q>() ==
                (Eigen::Matrix<double, Q, 8>() << Eigen::Matrix<double, Q, Q>::Zero(),
                 Eigen::Matrix<double, Q, Q>::Identity())
                    .finished());
        REQUIRE(ad.df_du.topRows<Q>().isZero(0.0));
      }
    }
  }
}

TEST_CASE("Jacobians equal central differences (step 1e-6, tolerance 1e-6)") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d;
      Sampler sampler(9, set.max_angle);
      double worst = 0, worst_p = 0;
      for (int k = 0; k < 200; ++k) {
        const Sample s = sampler.draw(model);
        model.calc(d, s.x, s.u);
        model.calcDiff(d, s.x, s.u);
        model.calcDiffParams(d, s.x, s.u);
        Eigen::VectorXd z(10);
        z << s.x, s.u;
        const Eigen::MatrixXd Jfd = centralJacobian(
            [&](const Eigen::VectorXd& w) -> Eigen::VectorXd {
              return evalF(model, w.head<8>(), w.tail<2>());
            },
            z);
        Eigen::MatrixXd J(8, 10);
        J << d.df_dx, d.df_du;
        worst = std::max(worst, relErr(J, Jfd));
        const Eigen::MatrixXd Jp = centralJacobian(
            [&](const Eigen::VectorXd& pv) -> Eigen::VectorXd {
              Params q = set.p;
              q.setVector(Eigen::Matrix<double, crane3d::kNp, 1>(pv));
              return evalF(CraneModel(q), s.x, s.u);
            },
            set.p.vector());
        worst_p = std::max(worst_p, relErr(d.df_dp, Jp));
      }
      INFO("worst relative error vs central differences: x,u " << worst << ", p " << worst_p);
      CHECK(worst <= 1e-6);
      CHECK(worst_p <= 1e-6);
    }
  }
}

TEST_CASE("At rest and on the axes the Jacobians are finite and equal their limits") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d;
      auto check_fd = [&](const Vec8& x, const Vec2& u) {
        model.calcDiffChecked(d, x, u);
        Eigen::VectorXd z(10);
        z << x, u;
        const Eigen::MatrixXd Jfd = centralJacobian(
            [&](const Eigen::VectorXd& w) -> Eigen::VectorXd {
              return evalF(model, w.head<8>(), w.tail<2>());
            },
            z);
        Eigen::MatrixXd J(8, 10);
        J << d.df_dx, d.df_du;
        REQUIRE(J.allFinite());
        return relErr(J, Jfd);
      };
      // At rest: S = 0 and R0 = 0; (35) and (43) are 0/0 there.
      CHECK(check_fd(Vec8::Zero(), Vec2::Zero()) <= 1e-6);
      // Rope vertical while the cart accelerates: S = 0, R0 > 0.
      Vec8 x;
      x << 0.1, -0.2, 0.0, 0.0, 0.3, -0.2, 0.5, -0.4;
      const Vec2 u(set.p.actuator ? 0.4 : 10.0, set.p.actuator ? -0.2 : -5.0);
      CHECK(check_fd(x, u) <= 1e-6);
      // ... and the limit from nearby points, where AD is defined, is the same.
      Vec8 xn = x;
      xn[2] = 1e-9;
      xn[3] = -2e-9;
      const AdJacobians ad = adJacobians(set.p, xn, u);
      model.calcDiffChecked(d, x, u);
      CHECK(relErr(d.df_dx, ad.df_dx) <= 1e-7);
      CHECK(relErr(d.df_du, ad.df_du, 1e-3) <= 1e-7);
      // On the axes: one angle exactly 0, S > 0; AD applies directly.
      for (int axis = 0; axis < 2; ++axis) {
        Vec8 xa = x;
        xa[2 + axis] = 0.0;
        xa[3 - axis] = 0.35;
        model.calcDiffChecked(d, xa, u);
        const AdJacobians ada = adJacobians(set.p, xa, u);
        CHECK(relErr(d.df_dx, ada.df_dx) <= 1e-10);
        CHECK(relErr(d.df_du, ada.df_du, 1e-3) <= 1e-10);
        CHECK(check_fd(xa, u) <= 1e-6);
      }
    }
  }
}

TEST_CASE("Adjoint RHS and control-gradient density are -grad_x H and grad_u H") {
  // H(x, u) = lam^T F(x, u) + g(x, u) with g = (x - r)^T Q (x - r) + u^T Rw u; its gradient
  // is taken here by forward-mode AD, independently of the analytic Jacobian.
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d;
      Sampler sampler(13, set.max_angle);
      Vec8 qdiag;
      qdiag << 1, 1, 10, 10, 0.1, 0.1, 1, 1;
      const double rw = 1e-3;
      double worst = 0, worst_u = 0, worst_dot = 0;
      for (int k = 0; k < 300; ++k) {
        const Sample s = sampler.draw(model);
        Vec8 lam, r, v;
        for (int i = 0; i < 8; ++i) {
          lam[i] = sampler.uni(-1, 1);
          r[i] = sampler.uni(-1, 1);
          v[i] = sampler.uni(-1, 1);
        }
        model.calc(d, s.x, s.u);
        model.calcDiff(d, s.x, s.u);
        const Vec8 dg_dx = 2.0 * qdiag.cwiseProduct(s.x - r);
        const Vec2 dg_du = 2.0 * rw * s.u;
        Vec8 lam_dot;
        model.adjointRhs(d, lam, dg_dx, lam_dot);
        const Vec2 gu = model.controlGradientDensity(d, lam, dg_du);

        const crane3d::CraneModelTpl<AD> ma(set.p.cast<AD>());
        crane3d::CraneDataTpl<AD> da;
        Eigen::Matrix<AD, 8, 1> xa;
        Eigen::Matrix<AD, 2, 1> ua;
        for (int i = 0; i < 8; ++i) xa[i] = AD(s.x[i], kNxu, i);
        for (int i = 0; i < 2; ++i) ua[i] = AD(s.u[i], kNxu, 8 + i);
        ma.calc(da, xa, ua);
        AD H(0.0);
        for (int i = 0; i < 8; ++i) {
          H += lam[i] * da.f[i];
          const AD e = xa[i] - r[i];
          H += qdiag[i] * e * e;
        }
        for (int i = 0; i < 2; ++i) H += rw * ua[i] * ua[i];
        const Eigen::Matrix<double, 10, 1> grad = H.derivatives();
        worst = std::max(worst, relErr(lam_dot, -grad.head<8>()));
        worst_u = std::max(worst_u, relErr(gu, grad.tail<2>(), 1e-3));
        // the dot-product identity <lam, Fx v> = <Fx^T lam, v>, Fx v by AD
        const double lhs = lam.dot(d.df_dx * v);
        Vec8 fxt_lam;
        model.adjointRhs(d, lam, Vec8::Zero(), fxt_lam);
        double jvp = 0;
        for (int i = 0; i < 8; ++i) jvp += lam[i] * da.f[i].derivatives().head<8>().dot(v);
        worst_dot =
            std::max(worst_dot, std::abs(jvp + fxt_lam.dot(v)) / std::max(1.0, std::abs(lhs)));
      }
      INFO("adjoint " << worst << ", control density " << worst_u << ", dot identity "
                      << worst_dot);
      CHECK(worst <= 1e-10);
      CHECK(worst_u <= 1e-10);
      CHECK(worst_dot <= 1e-10);
    }
  }
}

TEST_CASE("The parameter gradient density equals dF/dp^T lam") {
  // dF/dp is checked against AD above; the reverse-mode form must agree with its product.
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d;
      Sampler sampler(19, set.max_angle);
      double worst = 0;
      for (int k = 0; k < 500; ++k) {
        const Sample s = sampler.draw(model);
        Vec8 lam;
        for (int i = 0; i < 8; ++i) lam[i] = sampler.uni(-2, 2);
        model.calc(d, s.x, s.u);
        model.calcDiffParams(d, s.x, s.u);
        const Eigen::Matrix<double, crane3d::kNp, 1> ref = d.df_dp.transpose() * lam;
        worst = std::max(worst, relErr(model.paramGradientDensity(d, s.x, s.u, lam), ref));
      }
      INFO("worst relative error: " << worst);
      CHECK(worst <= 1e-13);
    }
  }
}

TEST_CASE("The fused vector-Jacobian product is grad(lam^T F) in x, u and p") {
  // lam^T F differentiated by forward-mode AD (x, u) and dF/dp^T lam (dF/dp is checked
  // against AD above), at random states and at the 0/0 points: at rest (S = 0, R0 = 0)
  // and with the rope vertical while the cart accelerates (S = 0, R0 > 0), where the
  // product must take calcDiff's limits.
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d;
      Sampler sampler(23, set.max_angle);
      double worst_x = 0, worst_u = 0, worst_p = 0;
      auto check = [&](const Vec8& x, const Vec2& u, const Vec8& lam, bool ad) {
        model.calc(d, x, u);
        Vec8 gx;
        Vec2 gu;
        Eigen::Matrix<double, crane3d::kNp, 1> gp;
        model.vectorJacobianProduct(d, x, u, lam, gx, gu, &gp);
        Eigen::Matrix<double, 10, 1> ref;
        if (ad) {
          const crane3d::CraneModelTpl<AD> ma(set.p.cast<AD>());
          crane3d::CraneDataTpl<AD> da;
          Eigen::Matrix<AD, 8, 1> xa;
          Eigen::Matrix<AD, 2, 1> ua;
          for (int i = 0; i < 8; ++i) xa[i] = AD(x[i], kNxu, i);
          for (int i = 0; i < 2; ++i) ua[i] = AD(u[i], kNxu, 8 + i);
          ma.calc(da, xa, ua);
          AD H(0.0);
          for (int i = 0; i < 8; ++i) H += lam[i] * da.f[i];
          ref = H.derivatives();
        } else {  // where AD meets 0/0: the limits calcDiff takes, checked above
          model.calcDiff(d, x, u);
          ref << d.df_dx.transpose() * lam, d.df_du.transpose() * lam;
        }
        model.calcDiffParams(d, x, u);
        const Eigen::Matrix<double, crane3d::kNp, 1> ref_p = d.df_dp.transpose() * lam;
        worst_x = std::max(worst_x, relErr(gx, ref.head<8>()));
        worst_u = std::max(worst_u, relErr(gu, ref.tail<2>(), 1e-3));
        worst_p = std::max(worst_p, relErr(gp, ref_p));
      };
      for (int k = 0; k < 300; ++k) {
        const Sample s = sampler.draw(model);
        Vec8 lam;
        for (int i = 0; i < 8; ++i) lam[i] = sampler.uni(-2, 2);
        check(s.x, s.u, lam, true);
      }
      Vec8 lam;
      lam << 0.3, -1.2, 0.7, 2.0, -0.4, 1.1, -0.9, 0.5;
      check(Vec8::Zero(), Vec2::Zero(), lam, false);
      Vec8 x;
      x << 0.1, -0.2, 0.0, 0.0, 0.3, -0.2, 0.5, -0.4;
      check(x, Vec2(set.p.actuator ? 0.4 : 10.0, set.p.actuator ? -0.2 : -5.0), lam, false);
      INFO("worst relative error: x " << worst_x << ", u " << worst_u << ", p " << worst_p);
      CHECK(worst_x <= 1e-12);
      CHECK(worst_u <= 1e-12);
      CHECK(worst_p <= 1e-13);
    }
  }
}

TEST_CASE("calc from the transcendental values of a calc repeats it bit for bit") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      CraneData d, e;
      Sampler sampler(29, set.max_angle);
      for (int k = 0; k < 200; ++k) {
        const Sample s = sampler.draw(model);
        model.calc(d, s.x, s.u);
        model.calcFrom(e, CraneModel::transcendentals(d), s.x, s.u);
        REQUIRE(e.f == d.f);
        REQUIRE(e.R == d.R);
        REQUIRE(e.G == d.G);
      }
    }
  }
}

// The model's own sin, cos (a polynomial for |a| <= pi/4) and tanh (from expm1) of a
// double, against the 80-bit long double library functions, an independent route: within
// sin and cos within 1 ulp, through the polynomial's boundary, tanh within 2 in both ranges.
TEST_CASE("The model's sin, cos and tanh of a double are within 1 and 2 ulp of long double ones") {
  const auto ulps = [](double v, long double ref) {
    const double r = static_cast<double>(ref);
    const double ulp = std::nextafter(std::abs(r), HUGE_VAL) - std::abs(r);
    return static_cast<double>(std::abs(static_cast<long double>(v) - ref) / ulp);
  };
  std::mt19937_64 gen(41);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  double worst_s = 0, worst_c = 0, worst_t = 0;
  for (int k = 0; k < 200000; ++k) {
    // angles up to 1.2 rad (past pi/4), a fifth of them small; tanh over +-25 (past 22)
    double a = 1.2 * unit(gen);
    if (k % 5 == 0) a *= 1e-4;
    if (k % 1000 == 0) a = std::nextafter(0.7853981633974483, k % 2000 ? 1.0 : 0.0);
    double s, c;
    crane3d::detail::sinCos(a, s, c);
    worst_s = std::max(worst_s, ulps(s, std::sin(static_cast<long double>(a))));
    worst_c = std::max(worst_c, ulps(c, std::cos(static_cast<long double>(a))));
    const double v = 25.0 * unit(gen) * (k % 3 == 0 ? 0.04 : 1.0);
    worst_t =
        std::max(worst_t, ulps(crane3d::detail::tanhOf(v), std::tanh(static_cast<long double>(v))));
  }
  INFO("worst ulp: sin " << worst_s << ", cos " << worst_c << ", tanh " << worst_t);
  CHECK(worst_s <= 1.0);
  CHECK(worst_c <= 1.0);
  CHECK(worst_t <= 2.0);  // fdlibm's bound for its tanh, and glibc's, whose values these are
  double s, c;
  crane3d::detail::sinCos(0.0, s, c);
  CHECK((s == 0.0 && c == 1.0));
  double s2, c2;  // odd and even to the last bit, as the angles' symmetry needs
  crane3d::detail::sinCos(0.5, s, c);
  crane3d::detail::sinCos(-0.5, s2, c2);
  CHECK((s2 == -s && c2 == c));
  CHECK(std::isnan(crane3d::detail::tanhOf(std::nan(""))));
}

TEST_CASE("A float instantiation compiles and agrees loosely with double") {
  for (const auto& set : parameterSets()) {
    SECTION(set.name) {
      const CraneModel model(set.p);
      const crane3d::CraneModelTpl<float> mf = model.cast<float>();
      CraneData d;
      crane3d::CraneDataTpl<float> df;
      Sampler sampler(17, 0.8);
      double worst = 0, worst_j = 0;
      for (int k = 0; k < 500; ++k) {
        const Sample s = sampler.draw(model);
        model.calc(d, s.x, s.u);
        model.calcDiff(d, s.x, s.u);
        const Eigen::Matrix<float, 8, 1> xf = s.x.cast<float>();
        const Eigen::Matrix<float, 2, 1> uf = s.u.cast<float>();
        REQUIRE(mf.tryCalc(df, xf, uf).ok());
        mf.calcDiff(df, xf, uf);
        worst = std::max(worst, relErr(df.f.cast<double>(), d.f));
        worst_j = std::max(worst_j, relErr(df.df_dx.cast<double>(), d.df_dx));
      }
      INFO("float vs double: F " << worst << ", df_dx " << worst_j);
      CHECK(worst <= 1e-4);
      CHECK(worst_j <= 1e-3);
    }
  }
}
