// The README's C++ example, built against the installed package: simulate the
// `transfer` scenario and take the gradient of its cost by the adjoint.
#include <crane3d/scenarios.hpp>
#include <iostream>

int main() {
  const crane3d::Scenario sc = crane3d::transferScenario();  // lab crane, T = 5 s, N = 100
  const crane3d::CraneModel model(sc.params);
  const crane3d::Trajectory tr = crane3d::simulate(model, sc.x0, sc.t_grid, sc.U, sc.options);
  const crane3d::CostGradient g =
      crane3d::costGradient(model, sc.x0, sc.t_grid, sc.U, sc.cost, sc.options);
  std::cout << "x(T) = " << tr.x.bottomRows(1) << "\nJ = " << g.J
            << ", dJ/dU_0 = " << g.dJ_dU.row(0) << ", dJ/dx0 = " << g.dJ_dx0.transpose()
            << "\nsteps: forward " << g.forward.steps << ", backward " << g.backward.steps << "\n";
  return std::isfinite(g.J) ? 0 : 1;
}
