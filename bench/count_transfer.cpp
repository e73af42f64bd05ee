// A fixed amount of work on `transfer` for instruction counts, where timings on a shared
// machine move with its load:
//
//   valgrind --tool=callgrind --callgrind-out-file=cg.out build/bench/crane3d_count_transfer J 3
//   callgrind_annotate cg.out
//
// Args: J (evaluateCost) or G (costGradient), iterations, N (100), method (dop853 or
// dopri5: the explicit back ends, called directly). Prints J, steps, rejected steps and F
// evaluations of the last iteration. The count of one iteration is that of `2` minus that
// of `1` (the rest is start-up).
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "crane3d/sim/erk/integrator.hpp"
#include "crane3d/sim/scenarios.hpp"

namespace {

template <class Tab>
int run(bool gradient, int iterations, const crane3d::Scenario& sc) {
  const crane3d::CraneModel model(sc.params);
  double J = 0, sum = 0;
  crane3d::SolverStats s;
  for (int i = 0; i < iterations; ++i) {
    if (gradient) {
      const auto g =
          crane3d::erk::costGradient<Tab>(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
      J = g.J;
      s = g.forward;
      sum += g.dJ_dU.sum() + g.dJ_dx0.sum() + g.dJ_dp.sum();
    } else {
      const auto r =
          crane3d::erk::evaluateCost<Tab>(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
      J = r.J;
      s = r.stats;
    }
  }
  std::printf("J = %.15g, steps %ld, rejected %ld, F evaluations %ld (checksum %.6g)\n", J, s.steps,
              s.err_test_fails, s.rhs_evals, sum);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || (std::strcmp(argv[1], "J") != 0 && std::strcmp(argv[1], "G") != 0)) {
    std::fprintf(stderr, "usage: %s J|G iterations [N] [dop853|dopri5]\n", argv[0]);
    return 2;
  }
  const bool gradient = argv[1][0] == 'G';
  const int iterations = std::atoi(argv[2]);
  const int N = argc > 3 ? std::atoi(argv[3]) : 100;
  const bool dopri5 = argc > 4 && std::strcmp(argv[4], "dopri5") == 0;
  const crane3d::Scenario sc = crane3d::transferScenario(N, 5.0);
  return dopri5 ? run<crane3d::erk::Dopri5Tableau>(gradient, iterations, sc)
                : run<crane3d::erk::Dop853Tableau>(gradient, iterations, sc);
}
