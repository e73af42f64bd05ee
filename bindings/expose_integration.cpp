// crane3d._core: the CVODES integration layer (include/crane3d/cvodes.hpp): solver
// options, the quadratic cost, simulate, evaluate_cost, cost_gradient, transfer_scenario.
#include "common.hpp"

namespace bind {

namespace {

py::dict statsDict(const SolverStats& s) {
  py::dict d;
  d["steps"] = s.steps;
  d["rhs_evals"] = s.rhs_evals;
  d["jac_evals"] = s.jac_evals;
  d["lin_setups"] = s.lin_setups;
  d["err_test_fails"] = s.err_test_fails;
  d["nonlin_iters"] = s.nonlin_iters;
  d["nonlin_conv_fails"] = s.nonlin_conv_fails;
  d["restarts"] = s.restarts;
  return d;
}

using Grid = Eigen::Ref<const Eigen::VectorXd>;
using Controls = Eigen::Ref<const RowMatrixX2>;

}  // namespace

void exposeIntegration(py::module_& m) {
  py::class_<SolverOptions>(m, "SolverOptions")
      .def(py::init<>())
      .def_property(
          "method",
          [](const SolverOptions& o) { return o.method == Method::bdf ? "bdf" : "adams"; },
          [](SolverOptions& o, const std::string& s) {
            if (s == "bdf")
              o.method = Method::bdf;
            else if (s == "adams")
              o.method = Method::adams;
            else
              throw py::value_error("method must be 'bdf' or 'adams', got '" + s + "'");
          })
      .def_readwrite("rtol", &SolverOptions::rtol)
      .def_readwrite("atol", &SolverOptions::atol)
      .def_readwrite("atol_state", &SolverOptions::atol_state)
      .def_readwrite("max_steps", &SolverOptions::max_steps)
      .def_readwrite("carry_step", &SolverOptions::carry_step)
      .def_readwrite("h_init", &SolverOptions::h_init)
      .def_readwrite("h_max", &SolverOptions::h_max)
      .def_readwrite("checkpoint_steps", &SolverOptions::checkpoint_steps)
      .def_readwrite("param_gradient", &SolverOptions::param_gradient)
      .def_readwrite("fixed_kernels", &SolverOptions::fixed_kernels);

  py::class_<QuadraticCost>(m, "QuadraticCost", R"doc(
g = (x - r_k)^T Q (x - r_k) + u^T R u, phi = (x - r_f)^T Qf (x - r_f). x_ref: one state
(8,), one per interval (N, 8) or per interval plus the terminal one (N + 1, 8).)doc")
      .def(py::init([](const QuadraticCost::Matrix8& Q, const QuadraticCost::Matrix2& R,
                       const QuadraticCost::Matrix8& Qf,
                       const RowMatrixX8& x_ref) { return QuadraticCost(Q, R, Qf, x_ref); }),
           py::arg("Q"), py::arg("R"), py::arg("Qf"), py::arg("x_ref"))
      .def_property_readonly("Q", &QuadraticCost::Q)
      .def_property_readonly("R", &QuadraticCost::R)
      .def_property_readonly("Qf", &QuadraticCost::Qf)
      .def_property_readonly("x_ref", &QuadraticCost::xRef)
      .def(py::pickle(
          [](const QuadraticCost& c) { return py::make_tuple(c.Q(), c.R(), c.Qf(), c.xRef()); },
          [](const py::tuple& t) {
            return QuadraticCost(t[0].cast<QuadraticCost::Matrix8>(),
                                 t[1].cast<QuadraticCost::Matrix2>(),
                                 t[2].cast<QuadraticCost::Matrix8>(), t[3].cast<RowMatrixX8>());
          }));

  m.def(
      "simulate",
      [](const Crane& c, const State& x0, const Grid& t, const Controls& U,
         const Eigen::VectorXd& t_eval, const SolverOptions& o) {
        Trajectory tr;
        {
          py::gil_scoped_release release;
          tr = crane3d::simulate(c.model(), x0, t, U, o, t_eval);
        }
        return py::make_tuple(tr.x, tr.x_eval, statsDict(tr.stats));
      },
      py::arg("crane"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("t_eval"),
      py::arg("options"));
  m.def(
      "evaluate_cost",
      [](const Crane& c, const State& x0, const Grid& t, const Controls& U,
         const QuadraticCost& cost, const SolverOptions& o) {
        CostResult r;
        {
          py::gil_scoped_release release;
          r = crane3d::evaluateCost(c.model(), x0, t, U, cost, o);
        }
        return py::make_tuple(r.J, r.x, statsDict(r.stats));
      },
      py::arg("crane"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("cost"),
      py::arg("options"));
  m.def(
      "cost_gradient",
      [](const Crane& c, const State& x0, const Grid& t, const Controls& U,
         const QuadraticCost& cost, const SolverOptions& o) {
        CostGradient g;
        {
          py::gil_scoped_release release;
          g = crane3d::costGradient(c.model(), x0, t, U, cost, o);
        }
        return py::make_tuple(g.J, g.dJ_dU, g.dJ_dx0, g.dJ_dp, g.x, statsDict(g.forward),
                              statsDict(g.backward));
      },
      py::arg("crane"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("cost"),
      py::arg("options"));
  m.def(
      "transfer_scenario",
      [](int N, double T) {
        const Scenario s = transferScenario(N, T);
        return py::make_tuple(s.params, s.x0, s.t_grid, s.U, s.cost, s.options);
      },
      py::arg("N") = 100, py::arg("T") = 5.0);
}

}  // namespace bind
