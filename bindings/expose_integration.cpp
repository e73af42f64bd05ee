// crane3d._core: the integration layer (include/crane3d/integrate.hpp, every back end):
// solver options, the quadratic cost, simulate, evaluate_cost, cost_gradient, step,
// transfer_scenario, and the sampled-measurement least squares
// (include/crane3d/measurements.hpp) behind crane3d.identify.
#include <memory>

#include "common.hpp"
#include "crane3d/identification/measurements.hpp"  // needs SUNDIALS, as integrate.hpp does
#include "crane3d/sim/ensemble.hpp"

namespace bind {

namespace {

py::dict statsDict(const SolverStats& s) {
  py::dict d;
  forEachStat(s, [&](const char* name, long v) { d[name] = v; });
  return d;
}

using Grid = Eigen::Ref<const Eigen::VectorXd>;
using Controls = Eigen::Ref<const RowMatrixX2>;

// Crane.step's work once the options are known: one row (8,) or a batch (N, 8). The rows
// of the calling thread step with `own` (if given), each other thread's with a copy of
// `proto`, so that a thread builds one integrator, not one a row.
py::object stepRows(const crane3d::Stepper& proto, crane3d::Stepper* own, ArrayLike x,
                    ArrayLike u) {
  const erk::StepSensitivity which = proto.which();
  const Rows xr = rows(x, kNx, "x"), ur = rows(u, kNu, "u");
  matchRows(xr, ur, "x", "u");
  const bool single = xr.single, u_single = ur.single;
  const py::ssize_t n = xr.n;
  auto shape = [&](std::vector<py::ssize_t> tail) {
    if (!single) tail.insert(tail.begin(), n);
    return py::array_t<double>(tail);
  };
  py::array_t<double> xp = shape({kNx});
  py::array_t<double> A, B, P;
  if (which != erk::StepSensitivity::none) {
    A = shape({kNx, kNx});
    B = shape({kNx, kNu});
  }
  if (which == erk::StepSensitivity::all) P = shape({kNx, kNp});
  const double* X = xr.data;
  const double* Uu = ur.data;
  double* out_x = xp.mutable_data();
  const bool sens = which != erk::StepSensitivity::none;
  double* out_a = sens ? A.mutable_data() : nullptr;
  double* out_b = sens ? B.mutable_data() : nullptr;
  double* out_p = which == erk::StepSensitivity::all ? P.mutable_data() : nullptr;
  {
    py::gil_scoped_release release;
    // a step is microseconds of work: threads pay from a few dozen rows
    struct Slot {
      std::unique_ptr<crane3d::Stepper> copy;
      crane3d::Stepper* use;
    };
    auto make = [&](int j) {
      Slot s{nullptr, own};
      if (j > 0 || !own) {
        s.copy = std::make_unique<crane3d::Stepper>(proto);
        s.use = s.copy.get();
      }
      return s;
    };
    batch::parallelForWith(n, 32, make, [&](Slot& slot, std::ptrdiff_t i) {
      const State xi = Eigen::Map<const State>(X + kNx * i);
      const Control ui = Eigen::Map<const Control>(Uu + (u_single ? 0 : kNu * i));
      erk::StepResult r;
      try {
        r = (*slot.use)(xi, ui);
      } catch (const IntegrationDomainError&) {
        throw;
      } catch (const DomainError& e) {
        throw BatchDomainError{e.status(), single ? -1 : static_cast<long>(i)};
      }
      Eigen::Map<State>(out_x + kNx * i) = r.x;
      using RM8 = Eigen::Matrix<double, kNx, kNx, Eigen::RowMajor>;
      using RM2 = Eigen::Matrix<double, kNx, kNu, Eigen::RowMajor>;
      using RMP = Eigen::Matrix<double, kNx, kNp, Eigen::RowMajor>;
      if (out_a) Eigen::Map<RM8>(out_a + kNx * kNx * i) = r.dx_dx;
      if (out_b) Eigen::Map<RM2>(out_b + kNx * kNu * i) = r.dx_du;
      if (out_p) Eigen::Map<RMP>(out_p + kNx * kNp * i) = r.dx_dp;
    });
  }
  if (which == erk::StepSensitivity::none) return std::move(xp);
  if (which == erk::StepSensitivity::state_control) return py::make_tuple(xp, A, B);
  return py::make_tuple(xp, A, B, P);
}

erk::StepSensitivity stepSensitivity(bool sensitivities, bool param_sensitivities) {
  return param_sensitivities ? erk::StepSensitivity::all
         : sensitivities     ? erk::StepSensitivity::state_control
                             : erk::StepSensitivity::none;
}

SolverOptions stepOptions(const std::string& method, double rtol, double atol, long max_steps) {
  SolverOptions o;
  o.method = methodFromName(method);
  o.rtol = rtol;
  o.atol = atol;
  o.max_steps = max_steps;
  detail::validateOptions(o);
  return o;
}

}  // namespace

void exposeIntegration(py::module_& m) {
  py::class_<SolverOptions>(m, "SolverOptions")
      .def(py::init<>())
      .def_property(
          "method", [](const SolverOptions& o) { return methodName(o.method); },
          [](SolverOptions& o, const std::string& s) { o.method = methodFromName(s); },
          "'bdf', 'adams' (CVODES) or 'dop853', 'dopri5' (explicit Runge-Kutta)")
      .def_readwrite("rtol", &SolverOptions::rtol)
      .def_readwrite("atol", &SolverOptions::atol)
      .def_readwrite("atol_state", &SolverOptions::atol_state)
      .def_readwrite("max_steps", &SolverOptions::max_steps)
      .def_readwrite("carry_step", &SolverOptions::carry_step)
      .def_readwrite("h_init", &SolverOptions::h_init)
      .def_readwrite("h_max", &SolverOptions::h_max)
      .def_readwrite("restart_factor", &SolverOptions::restart_factor)
      .def_readwrite("stability_bound", &SolverOptions::stability_bound)
      .def_readwrite("horizontal_margin", &SolverOptions::horizontal_margin)
      .def_readwrite("memory_limit", &SolverOptions::memory_limit)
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
  // Ensembles: the cranes are read under the GIL, then run on threads without it.
  auto models = [](const py::sequence& cranes) {
    std::vector<const CraneModel*> ms;
    ms.reserve(cranes.size());
    for (const py::handle h : cranes) {
      if (!py::isinstance<Crane>(h))
        throw py::type_error("cranes[" + std::to_string(ms.size()) + "] must be a Crane, got " +
                             std::string(Py_TYPE(h.ptr())->tp_name));
      requireConstructed(h);
      ms.push_back(&h.cast<const Crane&>().model());
    }
    return ms;
  };
  auto failureList = [](const std::vector<EnsembleFailure>& fs) {
    py::list out;
    for (const EnsembleFailure& f : fs)
      out.append(f ? py::object(py::make_tuple(f.message, f.flag_name, f.t)) : py::none());
    return out;
  };
  m.def(
      "ensemble_cost",
      [models, failureList](const py::sequence& cranes, const State& x0, const Grid& t,
                            const Controls& U, const QuadraticCost& cost, const SolverOptions& o,
                            bool gradient) {
        const std::vector<const CraneModel*> ms = models(cranes);
        EnsembleCost r;
        {
          py::gil_scoped_release release;
          r = crane3d::ensembleCost(ms, x0, t, U, cost, o, gradient);
        }
        const auto S = static_cast<py::ssize_t>(ms.size());
        const auto N = static_cast<py::ssize_t>(U.rows());
        py::array_t<double> g({S, N, static_cast<py::ssize_t>(kNu)});
        double* out = g.mutable_data();
        for (py::ssize_t i = 0; i < S; ++i) {
          double* gi = out + i * N * kNu;
          const RowMatrixX2& d = r.dJ_dU[static_cast<std::size_t>(i)];
          if (d.rows() == N)
            Eigen::Map<RowMatrixX2>(gi, N, kNu) = d;
          else
            std::fill(gi, gi + N * kNu, std::numeric_limits<double>::quiet_NaN());
        }
        return py::make_tuple(r.J, g, r.x_final, failureList(r.failures), r.steps);
      },
      py::arg("cranes"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("cost"),
      py::arg("options"), py::arg("gradient"),
      "(J (S,), dJ/dU (S, N, 2), x(t_N) (S, 8), failures, steps): one run per crane on "
      "threads; failures[i] is None or (message, flag name, t), with NaN in its rows");
  m.def(
      "ensemble_final_jacobian",
      [models, failureList](const py::sequence& cranes, const State& x0, const Grid& t,
                            const Controls& U, const SolverOptions& o) {
        const std::vector<const CraneModel*> ms = models(cranes);
        EnsembleJacobian r;
        {
          py::gil_scoped_release release;
          r = crane3d::ensembleFinalJacobian(ms, x0, t, U, o);
        }
        const auto S = static_cast<py::ssize_t>(ms.size());
        const auto C = static_cast<py::ssize_t>(kNu * U.rows());
        py::array_t<double> jac({S, static_cast<py::ssize_t>(kNx), C});
        for (py::ssize_t i = 0; i < S; ++i) {
          double* ji = jac.mutable_data() + i * kNx * C;
          const auto& d = r.dx_dU[static_cast<std::size_t>(i)];
          if (d.cols() == C)
            Eigen::Map<Eigen::Matrix<double, kNx, Eigen::Dynamic, Eigen::RowMajor>>(ji, kNx, C) = d;
          else
            std::fill(ji, ji + kNx * C, std::numeric_limits<double>::quiet_NaN());
        }
        return py::make_tuple(r.x_final, jac, failureList(r.failures), r.steps);
      },
      py::arg("cranes"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("options"),
      "(x(t_N) (S, 8), dx(t_N)/dU (S, 8, 2 N) in U's row-major order, failures, steps): "
      "chained step() sensitivities per crane on threads (the forward mode of the explicit "
      "methods; CVODES forward sensitivities with bdf and adams)");
  m.def(
      "ensemble_simulate",
      [models, failureList](const py::sequence& cranes, const State& x0, const Grid& t,
                            const Controls& U, const Eigen::VectorXd& t_eval,
                            const SolverOptions& o) {
        const std::vector<const CraneModel*> ms = models(cranes);
        EnsembleTrajectories r;
        {
          py::gil_scoped_release release;
          r = crane3d::ensembleSimulate(ms, x0, t, U, o, t_eval);
        }
        const auto S = static_cast<py::ssize_t>(ms.size());
        const auto K = static_cast<py::ssize_t>(t.size());
        const auto E = static_cast<py::ssize_t>(t_eval.size());
        py::array_t<double> x({S, K, static_cast<py::ssize_t>(kNx)});
        py::array_t<double> xe({S, E, static_cast<py::ssize_t>(kNx)});
        const double nan = std::numeric_limits<double>::quiet_NaN();
        for (py::ssize_t i = 0; i < S; ++i) {
          const Trajectory& tr = r.runs[static_cast<std::size_t>(i)];
          double* xi = x.mutable_data() + i * K * kNx;
          double* ei = xe.mutable_data() + i * E * kNx;
          if (tr.x.rows() == K) {
            Eigen::Map<RowMatrixX8>(xi, K, kNx) = tr.x;
            if (E > 0) Eigen::Map<RowMatrixX8>(ei, E, kNx) = tr.x_eval;
          } else {
            std::fill(xi, xi + K * kNx, nan);
            std::fill(ei, ei + E * kNx, nan);
          }
        }
        return py::make_tuple(x, xe, failureList(r.failures));
      },
      py::arg("cranes"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("t_eval"),
      py::arg("options"),
      "(x (S, N + 1, 8), x at t_eval (S, K, 8), failures): one simulation per crane on "
      "threads; failures[i] is None or (message, flag name, t), with NaN in its rows");
  m.def(
      "transfer_scenario",
      [](int N, double T) {
        const Scenario s = transferScenario(N, T);
        return py::make_tuple(s.params, s.x0, s.t_grid, s.U, s.cost, s.options);
      },
      py::arg("N") = 100, py::arg("T") = 5.0);

  // Crane.step: the discrete-time model, one row (8,) or a batch (N, 8).
  auto crane_cls = py::reinterpret_borrow<py::class_<Crane>>(m.attr("Crane"));
  crane_cls.def(
      "step",
      [](const Crane& c, ArrayLike x, ArrayLike u, double dt, bool sensitivities,
         bool param_sensitivities, const std::string& method, double rtol, double atol,
         long max_steps) -> py::object {
        crane3d::Stepper s(c.model(), dt, stepOptions(method, rtol, atol, max_steps),
                           stepSensitivity(sensitivities, param_sensitivities));
        return stepRows(s, &s, x, u);
      },
      py::arg("x"), py::arg("u"), py::arg("dt"), py::kw_only(), py::arg("sensitivities") = false,
      py::arg("param_sensitivities") = false, py::arg("method") = "dop853", py::arg("rtol") = 1e-8,
      py::arg("atol") = 1e-10, py::arg("max_steps") = 100000,
      R"doc(The discrete-time model x+ = Phi(x, u, dt): u held over dt from x.

x (8,) with u (2,), or a batch x (N, 8) with u (N, 2) or (2,) (rows on several threads,
the GIL released). Returns x+, or with sensitivities=True the tuple (x+, dx+/dx, dx+/du)
((8, 8) and (8, 2), with a leading N for a batch), and with param_sensitivities=True also
dx+/dp (columns Crane.param_names). The sensitivities are the forward mode of the
explicit Runge-Kutta method (exact for the computed x+) or, with 'bdf' and 'adams',
CVODES forward sensitivities under the same error control as x+ (to the tolerance).)doc");
  py::class_<Stepper>(m, "Stepper",
                      "Crane.step with dt and the options fixed: stepper(x, u) is "
                      "crane.step(x, u, dt, **options), bit for bit. Made by Crane.stepper.")
      .def(
          "__call__",
          [](Stepper& s, ArrayLike x, ArrayLike u) {
            std::unique_lock<std::mutex> lock(s.busy, std::try_to_lock);
            return stepRows(s.own, lock.owns_lock() ? &s.own : nullptr, x, u);
          },
          py::arg("x"), py::arg("u"),
          "x+ (or the tuple with the sensitivities) for x (8,) or (N, 8) and u (2,) or (N, 2)")
      .def_property_readonly("dt", [](const Stepper& s) { return s.own.dt(); })
      .def_property_readonly("method",
                             [](const Stepper& s) { return methodName(s.own.options().method); })
      .def_property_readonly("rtol", [](const Stepper& s) { return s.own.options().rtol; })
      .def_property_readonly("atol", [](const Stepper& s) { return s.own.options().atol; })
      .def_property_readonly(
          "sensitivities",
          [](const Stepper& s) { return s.own.which() != erk::StepSensitivity::none; })
      .def_property_readonly(
          "param_sensitivities",
          [](const Stepper& s) { return s.own.which() == erk::StepSensitivity::all; })
      .def("__repr__", [](const Stepper& s) {
        const SolverOptions& o = s.own.options();
        const erk::StepSensitivity w = s.own.which();
        return "Stepper(dt=" + py::repr(py::float_(s.own.dt())).cast<std::string>() + ", method='" +
               methodName(o.method) +
               "', rtol=" + py::repr(py::float_(o.rtol)).cast<std::string>() +
               ", atol=" + py::repr(py::float_(o.atol)).cast<std::string>() +
               ", sensitivities=" + (w != erk::StepSensitivity::none ? "True" : "False") +
               ", param_sensitivities=" + (w == erk::StepSensitivity::all ? "True" : "False") + ")";
      });
  crane_cls.def(
      "stepper",
      [](const Crane& c, double dt, bool sensitivities, bool param_sensitivities,
         const std::string& method, double rtol, double atol, long max_steps) {
        return std::make_unique<Stepper>(
            crane3d::Stepper(c.model(), dt, stepOptions(method, rtol, atol, max_steps),
                             stepSensitivity(sensitivities, param_sensitivities)));
      },
      py::arg("dt"), py::kw_only(), py::arg("sensitivities") = false,
      py::arg("param_sensitivities") = false, py::arg("method") = "dop853", py::arg("rtol") = 1e-8,
      py::arg("atol") = 1e-10, py::arg("max_steps") = 100000,
      "Crane.step(x, u, dt, **options) as a callable of (x, u) with dt and the options "
      "checked once (the same errors as Crane.step, raised here): for loops that step "
      "every few microseconds.");
  // Sampled measurements (crane3d.identify); the Python side checks shapes and names.
  auto measurements = [](const Eigen::VectorXd& tm, const RowMatrixXd& y,
                         const std::vector<std::string>& names, const Eigen::VectorXd& w) {
    std::vector<Output> outs;
    for (const std::string& n : names) outs.push_back(outputFromName(n));
    return Measurements(tm, y, outs, w);
  };
  m.def(
      "measurement_residuals",
      [measurements](const Crane& c, const State& x0, const Grid& t, const Controls& U,
                     const Eigen::VectorXd& tm, const RowMatrixXd& y,
                     const std::vector<std::string>& outputs, const Eigen::VectorXd& weights,
                     const SolverOptions& o, bool jacobian, bool x0_columns,
                     const std::vector<int>& params) {
        const Measurements meas = measurements(tm, y, outputs, weights);
        JacobianColumns cols;
        cols.x0 = x0_columns;
        cols.params = params;
        ResidualResult r;
        {
          py::gil_scoped_release release;
          r = crane3d::measurementResiduals(c.model(), x0, t, U, meas, o, jacobian, cols);
        }
        return py::make_tuple(r.r, r.x, r.J, r.dr_dx0, r.dr_dp, statsDict(r.stats));
      },
      py::arg("crane"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("t"), py::arg("y"),
      py::arg("outputs"), py::arg("weights"), py::arg("options"), py::arg("jacobian"),
      py::arg("x0_columns") = true, py::arg("params") = std::vector<int>(),
      "(r (K, m), x (K, 8), J, dr/dx0 (K m, 8), dr/dp (K m, len(params) or 16), stats): "
      "residuals w (h(x(t_k)) - y_k) at the measurement times; params: column indices "
      "into Crane.param_names (empty: all)");
  m.def(
      "measurement_cost_gradient",
      [measurements](const Crane& c, const State& x0, const Grid& t, const Controls& U,
                     const Eigen::VectorXd& tm, const RowMatrixXd& y,
                     const std::vector<std::string>& outputs, const Eigen::VectorXd& weights,
                     const SolverOptions& o) {
        const Measurements meas = measurements(tm, y, outputs, weights);
        CostGradient g;
        {
          py::gil_scoped_release release;
          g = crane3d::measurementCostGradient(c.model(), x0, t, U, meas, o);
        }
        return py::make_tuple(g.J, g.dJ_dU, g.dJ_dx0, g.dJ_dp, g.x, statsDict(g.forward),
                              statsDict(g.backward));
      },
      py::arg("crane"), py::arg("x0"), py::arg("t_grid"), py::arg("U"), py::arg("t"), py::arg("y"),
      py::arg("outputs"), py::arg("weights"), py::arg("options"),
      "(J, dJ/dU, dJ/dx0, dJ/dp, x, forward stats, backward stats) for J = 1/2 |r|^2, by the "
      "discrete adjoint");
}

}  // namespace bind
