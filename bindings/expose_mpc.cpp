// crane3d._core: the nonlinear MPC and its extended Kalman filter (include/crane3d/mpc.hpp,
// ekf.hpp). Arguments arrive checked and shaped by crane3d.mpc; the GIL is released around
// every solve, and a lock keeps one controller to one solve at a time.
#include <mutex>

#include "common.hpp"
#include "crane3d/control/mpc.hpp"

namespace bind {

using Vec8 = Eigen::Matrix<double, 8, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Vec2 = Eigen::Matrix<double, 2, 1>;

// The controller and the lock that serialises its calls once the GIL is released.
class PyMpc {
 public:
  PyMpc(const Crane& c, const MpcOptions& o, const Vec8& target) : mpc_(c.model(), o, target) {}
  template <class F>
  auto locked(F&& f) {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> g(mutex_);
    return f(mpc_);
  }
  Mpc& get() { return mpc_; }

 private:
  Mpc mpc_;
  std::mutex mutex_;
};

}  // namespace bind

namespace pybind11 {
namespace detail {
// Mpc.__new__(Mpc) holds no controller: every method's self goes through the same guard
// as the other bound classes (common.hpp).
template <>
class type_caster<bind::PyMpc> : public constructed_caster<bind::PyMpc> {};
}  // namespace detail
}  // namespace pybind11

namespace bind {

namespace {

void translate(std::exception_ptr p) {
  try {
    if (p) std::rethrow_exception(p);
  } catch (const ControllerSettingError& e) {
    py::object type = py::module_::import("crane3d.errors").attr("ControllerSettingError");
    py::object exc = type(e.what());
    exc.attr("field") = e.field();
    exc.attr("value") = e.value();
    PyErr_SetObject(type.ptr(), exc.ptr());
  } catch (const InvalidMeasurementError& e) {
    py::object type = py::module_::import("crane3d.errors").attr("InvalidMeasurementError");
    py::object exc = type(e.what());
    exc.attr("index") = e.index();
    exc.attr("value") = e.value();
    PyErr_SetObject(type.ptr(), exc.ptr());
  }
}

}  // namespace

void exposeMpc(py::module_& m) {
  py::register_exception_translator(&translate);

  py::class_<PyMpc>(m, "Mpc", "Nonlinear MPC with an EKF (see crane3d.MPC for the documented API)")
      .def(py::init([](const Crane& c, double dt, int horizon, const Vec8& target,
                       const Vec2& u_min, const Vec2& u_max, const Vec8& q, const Vec2& r,
                       std::optional<Vec8> q_terminal, double max_rope_angle,
                       double rope_angle_weight, int max_iterations, int max_rollouts,
                       double tolerance, const std::string& method, double rtol, double atol,
                       const Vec8& process_std, const Vec4& measurement_std,
                       const Vec8& initial_std, int history_capacity) {
             MpcOptions o;
             o.dt = dt;
             o.horizon = horizon;
             o.u_min = u_min;
             o.u_max = u_max;
             o.q = q;
             o.r = r;
             if (q_terminal) o.q_terminal = *q_terminal;
             o.max_rope_angle = max_rope_angle;
             o.rope_angle_weight = rope_angle_weight;
             o.max_iterations = max_iterations;
             o.max_rollouts = max_rollouts;
             o.tolerance = tolerance;
             o.step.method = methodFromName(method);
             o.step.rtol = rtol;
             o.step.atol = atol;
             o.estimator.step = o.step;
             o.estimator.process_std = process_std;
             o.estimator.measurement_std = measurement_std;
             o.estimator.initial_std = initial_std;
             o.history_capacity = history_capacity;
             py::gil_scoped_release release;  // the Riccati iteration of the terminal weight
             return new PyMpc(c, o, target);
           }),
           py::arg("crane"), py::arg("dt"), py::arg("horizon"), py::arg("target"), py::arg("u_min"),
           py::arg("u_max"), py::arg("q"), py::arg("r"), py::arg("q_terminal"),
           py::arg("max_rope_angle"), py::arg("rope_angle_weight"), py::arg("max_iterations"),
           py::arg("max_rollouts"), py::arg("tolerance"), py::arg("method"), py::arg("rtol"),
           py::arg("atol"), py::arg("process_std"), py::arg("measurement_std"),
           py::arg("initial_std"), py::arg("history_capacity") = 12000)
      .def(
          "__call__",
          [](PyMpc& s, double t, const Vec4& y) {
            return Vec2(s.locked([&](Mpc& c) { return c(t, y); }));
          },
          py::arg("t"), py::arg("y"))
      .def(
          "solve_from_state",
          [](PyMpc& s, double t, const Vec8& x) {
            return Vec2(s.locked([&](Mpc& c) { return c.solveFromState(t, x); }));
          },
          py::arg("t"), py::arg("x"))
      .def(
          "set_target", [](PyMpc& s, const Vec8& x) { s.locked([&](Mpc& c) { c.setTarget(x); }); },
          py::arg("target"))
      .def(
          "set_reference",
          [](PyMpc& s, const RowMatrixX8& x_ref, const RowMatrixX2& u_ref) {
            s.locked([&](Mpc& c) { c.setReference(x_ref, u_ref); });
          },
          py::arg("x_ref"), py::arg("u_ref"))
      .def("reset", [](PyMpc& s) { s.locked([](Mpc& c) { c.reset(); }); })
      .def(
          "cost",
          [](PyMpc& s, double t, const Vec8& x0, const RowMatrixX2& U) {
            return s.locked([&](Mpc& c) { return c.cost(t, x0, U); });
          },
          py::arg("t"), py::arg("x0"), py::arg("U"))
      // reads take the lock too: another thread may be in a solve (without the GIL)
      .def_property_readonly(
          "plan", [](PyMpc& s) { return s.locked([](Mpc& c) { return RowMatrixX2(c.plan()); }); })
      .def_property_readonly(
          "predicted",
          [](PyMpc& s) { return s.locked([](Mpc& c) { return RowMatrixX8(c.predicted()); }); })
      .def_property_readonly(
          "estimate",
          [](PyMpc& s) { return s.locked([](Mpc& c) { return Vec8(c.estimator().state()); }); })
      .def_property_readonly(
          "covariance",
          [](PyMpc& s) {
            return s.locked([](Mpc& c) { return Mpc::Mat8(c.estimator().covariance()); });
          })
      .def_property_readonly("calls",
                             [](PyMpc& s) { return s.locked([](Mpc& c) { return c.calls(); }); })
      .def_property_readonly(
          "terminal_weight",
          [](PyMpc& s) { return s.locked([](Mpc& c) { return Mpc::Mat8(c.terminalWeight()); }); })
      .def("history", [](PyMpc& s) {
        const std::vector<MpcStats> h = s.locked([](Mpc& c) { return c.history(); });
        const auto n = static_cast<py::ssize_t>(h.size());
        py::array_t<double> t(n), cost(n), cost0(n), time(n), cpu(n);
        py::array_t<long> it(n), trials(n), resets(n), steps(n);
        py::array_t<bool> conv(n), fb(n);
        for (py::ssize_t i = 0; i < n; ++i) {
          const MpcStats& st = h[static_cast<size_t>(i)];
          t.mutable_at(i) = st.t;
          cost.mutable_at(i) = st.cost;
          cost0.mutable_at(i) = st.cost_initial;
          time.mutable_at(i) = st.solve_time;
          cpu.mutable_at(i) = st.solve_cpu_time;
          it.mutable_at(i) = st.iterations;
          trials.mutable_at(i) = st.failed_trials;
          resets.mutable_at(i) = st.estimator_resets;
          steps.mutable_at(i) = st.integrator_steps;
          conv.mutable_at(i) = st.converged;
          fb.mutable_at(i) = st.fallback;
        }
        py::dict d;
        d["t"] = t;
        d["iterations"] = it;
        d["cost"] = cost;
        d["cost_initial"] = cost0;
        d["solve_time"] = time;
        d["solve_cpu_time"] = cpu;
        d["converged"] = conv;
        d["fallback"] = fb;
        d["failed_trials"] = trials;
        d["estimator_resets"] = resets;
        d["integrator_steps"] = steps;
        return d;
      });
}

}  // namespace bind
