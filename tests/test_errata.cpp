// One test per entry of docs/seed-errata.md: the printed formula is transcribed as
// printed and shown to fail against an independent judge, and its correction passes.
#include <catch2/catch.hpp>

#include "support.hpp"

using namespace testing;

namespace {

using AD4 = Eigen::AutoDiffScalar<Eigen::Matrix<double, 4, 1>>;

// (48) with A1, A2, B1, B2 as the independent variables (C1, C2 constant, (46)).
struct Quad {
  AD4 N1, N2, D;
};
Quad quad(const Aux& a) {
  const AD4 A1(a.A1, 4, 0), A2(a.A2, 4, 1), B1(a.B1, 4, 2), B2(a.B2, 4, 3);
  const double C1 = a.C1, C2 = a.C2;
  Quad q;
  q.N1 = -A1 * B1 * C2 * C2 - A2 * B2 * C1 * C1;
  const AD4 E = A1 * B2 - A2 * B1;
  q.N2 = A1 * A1 * C2 * C2 + A2 * A2 * C1 * C1 - E * E;
  q.D = B1 * B1 * C2 * C2 + B2 * B2 * C1 * C1 - C1 * C1 * C2 * C2;
  return q;
}

double residual18(const Aux& a, double R) {
  const double X = (a.A1 + a.B1 * R) / a.C1, Y = (a.A2 + a.B2 * R) / a.C2;  // (29)
  return std::abs(std::hypot(X, Y) - R) / std::max(R, 1e-300);
}

}  // namespace

TEST_CASE("Erratum 1: the printed root (28)/(34)/(45)/(47) lacks the factor C1 C2") {
  const CraneModel model;
  Sampler sampler(21);
  for (int k = 0; k < 200; ++k) {
    const Sample s = sampler.draw(model);
    const Aux a = auxRef(model.params(), s.x, s.u);
    const Quad q = quad(a);
    const double N1 = q.N1.value(), N2 = q.N2.value(), D = q.D.value();
    const double printed = (N1 - std::sqrt(N2)) / D;
    const double corrected = (N1 - a.C1 * a.C2 * std::sqrt(N2)) / D;
    // (19) demands R = sqrt(X^2 + Y^2) for the X, Y of (29)
    CHECK(residual18(a, printed) > 1e-2);
    CHECK(residual18(a, corrected) < 1e-12);
    // and the other sign of (28) is negative, so not admissible (R >= 0 in (19))
    CHECK((N1 + a.C1 * a.C2 * std::sqrt(N2)) / D < 0);
  }
}

TEST_CASE("Erratum 2: the printed derivative (49) misses a factor D in the quotient rule") {
  const CraneModel model;
  Sampler sampler(22);
  double worst_corrected = 0;
  for (int k = 0; k < 200; ++k) {
    const Sample s = sampler.draw(model);
    const Aux a = auxRef(model.params(), s.x, s.u);
    const Quad q = quad(a);
    const double C12 = a.C1 * a.C2;
    const double N1 = q.N1.value(), N2 = q.N2.value(), D = q.D.value(), sq = std::sqrt(N2);
    const Eigen::Vector4d dN1 = q.N1.derivatives(), dN2 = q.N2.derivatives(),
                          dD = q.D.derivatives();
    // (49) as printed, for the printed (47) R0 = (N1 - sqrt N2) / D
    const Eigen::Vector4d printed = ((dN1 - 0.5 * dN2 / sq) - (N1 - sq) * dD) / (D * D);
    const Eigen::Vector4d of_printed_47 =
        ((q.N1 - sqrt(q.N2)) / q.D).derivatives();  // AD of the printed (47)
    CHECK(relErr(printed, of_printed_47) > 1e-2);
    // corrected: the quotient rule for the corrected root (N1 - C1 C2 sqrt N2) / D
    const Eigen::Vector4d corrected =
        ((dN1 - C12 * 0.5 * dN2 / sq) * D - (N1 - C12 * sq) * dD) / (D * D);
    const Eigen::Vector4d exact = ((q.N1 - C12 * sqrt(q.N2)) / q.D).derivatives();
    worst_corrected = std::max(worst_corrected, relErr(corrected, exact, 1e-12));
  }
  CHECK(worst_corrected < 1e-12);
}

TEST_CASE("Erratum 3: (35) d xdot_8 / d x4 has X sin(x4) where Y sin(x4) belongs") {
  const CraneModel model;
  CraneData d;
  Sampler sampler(23);
  const double l = model.params().rope_length, g = model.params().g;
  for (int k = 0; k < 200; ++k) {
    const Sample s = sampler.draw(model);
    model.calc(d, s.x, s.u);
    model.calcDiff(d, s.x, s.u);
    const AdJacobians ad = adJacobians(model.params(), s.x, s.u);
    const Aux a = auxRef(model.params(), s.x, s.u);
    const double X = ad.f[4], Y = ad.f[5], R = std::hypot(X, Y), S = a.S, T = a.T;
    const double s3 = std::sin(s.x[2]), c3 = std::cos(s.x[2]);
    const double s4 = std::sin(s.x[3]), c4 = std::cos(s.x[3]);
    // (43), (44); the partials of X and Y in x3, x4 come from AD
    const double S_3 = s3 * c3 / S, S_4 = s4 * c4 / S;
    const double T_3 = -s3 * c3 / T, T_4 = -s4 * c4 / T;
    const double X_3 = ad.df_dx(4, 2), Y_3 = ad.df_dx(5, 2);
    const double X_4 = ad.df_dx(4, 3), Y_4 = ad.df_dx(5, 3);
    const double x7 = s.x[6], x8 = s.x[7];
    auto tail = [&](double tg, double T_j, double S_j, double X_j, double Y_j) {
      return tg / l * (g * T_j + S_j * R + (X_j * X + Y_j * Y) * S / R);
    };
    // the x7 entry, as printed, is right: it shows the transcription is faithful
    const double d73 = (l * x7 * x7 - X_3 * c3 - X * s3 - g * T - S * R) / (l * c3 * c3) -
                       tail(s3 / c3, T_3, S_3, X_3, Y_3);
    CHECK(std::abs(d73 - ad.df_dx(6, 2)) <= 1e-10 * std::max(1.0, std::abs(d73)));
    const double head8 = (l * x8 * x8 - Y_4 * c4 - g * T - S * R) / (l * c4 * c4);
    const double d84_printed = head8 - X * s4 / (l * c4 * c4) - tail(s4 / c4, T_4, S_4, X_4, Y_4);
    const double d84_fixed = head8 - Y * s4 / (l * c4 * c4) - tail(s4 / c4, T_4, S_4, X_4, Y_4);
    const double scale = std::max(1.0, std::abs(ad.df_dx(7, 3)));
    CHECK(std::abs(d84_fixed - ad.df_dx(7, 3)) <= 1e-10 * scale);
    CHECK(std::abs(d84_fixed - d.df_dx(7, 3)) <= 1e-10 * scale);
    if (std::abs((X - Y) * s4) > 1e-3) CHECK(std::abs(d84_printed - ad.df_dx(7, 3)) > 1e-4 * scale);
  }
}

TEST_CASE("The zero pattern of table (35) holds") {
  // rows: xdot_i; columns: x_j; true where the table prints '#' or 1
  const bool nz[8][8] = {
      {0, 0, 0, 0, 1, 0, 0, 0}, {0, 0, 0, 0, 0, 1, 0, 0}, {0, 0, 0, 0, 0, 0, 1, 0},
      {0, 0, 0, 0, 0, 0, 0, 1}, {0, 0, 1, 1, 1, 1, 0, 0}, {0, 0, 1, 1, 1, 1, 0, 0},
      {0, 0, 1, 1, 1, 1, 1, 0}, {0, 0, 1, 1, 1, 1, 0, 1},
  };
  const CraneModel model;
  Sampler sampler(24);
  for (int k = 0; k < 50; ++k) {
    const Sample s = sampler.draw(model);
    const AdJacobians ad = adJacobians(model.params(), s.x, s.u);
    for (int i = 0; i < 8; ++i)
      for (int j = 0; j < 8; ++j) {
        INFO("entry d xdot_" << i + 1 << " / d x_" << j + 1);
        if (nz[i][j])
          CHECK(ad.df_dx(i, j) != 0.0);
        else
          CHECK(ad.df_dx(i, j) == 0.0);
      }
  }
}
