// crane3d._core: the extended Kalman filter on its own (include/crane3d/ekf.hpp), for
// controllers that need the state (an LQR, any state-feedback design) and a crane that
// measures positions and encoder angles only. Shapes and defaults come from crane3d.ekf;
// the GIL is released around every predict and update (each integrates the model), and a
// lock keeps one filter to one call at a time.
#include <mutex>

#include "common.hpp"
#include "crane3d/control/ekf.hpp"

namespace bind {

namespace {
using Vec8 = Eigen::Matrix<double, 8, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using Vec2 = Eigen::Matrix<double, 2, 1>;
}  // namespace

class PyEkf {
 public:
  PyEkf(const Crane& c, double dt, const EkfOptions& o) : ekf_(c.model(), dt, o) {}
  template <class F>
  auto locked(F&& f) {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> g(mutex_);
    return f(ekf_);
  }

 private:
  Ekf ekf_;
  std::mutex mutex_;
};

}  // namespace bind

namespace pybind11 {
namespace detail {
// Ekf.__new__(Ekf) holds no filter: self goes through the guard of common.hpp.
template <>
class type_caster<bind::PyEkf> : public constructed_caster<bind::PyEkf> {};
}  // namespace detail
}  // namespace pybind11

namespace bind {

namespace {

// Ekf::predict turns any failed step into a restart from the next measurement, which is
// right for an estimate that left the domain but would hide a NaN or a unit error in u.
void checkControl(const Vec2& u, const char* name) {
  for (int i = 0; i < 2; ++i)
    if (!(std::abs(u[i]) <= kMaxControllerMagnitude))
      throw py::value_error(py::str("{}[{}] = {!r} must be finite and at most 1e6 in magnitude")
                                .format(name, i, u[i])
                                .cast<std::string>());
}

}  // namespace

void exposeEkf(py::module_& m) {
  py::class_<PyEkf>(m, "Ekf", "Extended Kalman filter (see crane3d.Ekf for the documented API)")
      .def(py::init([](const Crane& c, double dt, const Vec8& process_std,
                       const Vec4& measurement_std, const Vec8& initial_std,
                       const std::string& method, double rtol, double atol) {
             EkfOptions o;
             o.process_std = process_std;
             o.measurement_std = measurement_std;
             o.initial_std = initial_std;
             o.step.method = methodFromName(method);
             o.step.rtol = rtol;
             o.step.atol = atol;
             return new PyEkf(c, dt, o);
           }),
           py::arg("crane"), py::arg("dt"), py::arg("process_std"), py::arg("measurement_std"),
           py::arg("initial_std"), py::arg("method"), py::arg("rtol"), py::arg("atol"))
      .def(
          "predict",
          [](PyEkf& s, const Vec2& u) {
            checkControl(u, "u");
            s.locked([&](Ekf& f) { f.predict(u); });
          },
          py::arg("u"))
      .def(
          "update",
          [](PyEkf& s, const Vec4& y) {
            return Vec8(s.locked([&](Ekf& f) {
              f.update(y);
              return f.state();
            }));
          },
          py::arg("y"))
      // predict and update under one lock: no other thread's call can fall between them
      .def(
          "step",
          [](PyEkf& s, const Vec4& y, const Vec2& u_prev) {
            checkControl(u_prev, "u_prev");
            return Vec8(s.locked([&](Ekf& f) {
              validateMeasurement(y);  // before the predict: a refused y changes nothing
              f.predict(u_prev);
              f.update(y);
              return f.state();
            }));
          },
          py::arg("y"), py::arg("u_prev"))
      .def("reset", [](PyEkf& s) { s.locked([](Ekf& f) { f.reset(); }); })
      // reads take the lock too: another thread may be in a predict (without the GIL)
      .def_property_readonly(
          "state", [](PyEkf& s) { return s.locked([](Ekf& f) { return Vec8(f.state()); }); })
      .def_property_readonly(
          "covariance",
          [](PyEkf& s) { return s.locked([](Ekf& f) { return Ekf::Covariance(f.covariance()); }); })
      .def_property_readonly(
          "initialized", [](PyEkf& s) { return s.locked([](Ekf& f) { return f.initialized(); }); })
      .def_property_readonly("resets",
                             [](PyEkf& s) { return s.locked([](Ekf& f) { return f.resets(); }); })
      .def_property_readonly("dt",
                             [](PyEkf& s) { return s.locked([](Ekf& f) { return f.dt(); }); });
}

}  // namespace bind
