// crane3d._core: the Python face of the C++ core. NumPy in and out, batches of rows,
// C++ errors as Python exceptions with their data, and the GIL released around all C++
// work. Array plumbing only: every formula lives in include/crane3d/.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <string>
#include <thread>
#include <vector>

#include "crane3d/crane3d.hpp"
#include "crane3d/scenarios.hpp"

namespace py = pybind11;
using namespace crane3d;

namespace {

// ---- errors ---------------------------------------------------------------------------
// A domain failure in row `row` of a batch (-1 for a single input).
struct BatchDomainError {
  DomainStatus status;
  long row;
};

py::object errorType(const char* name) {
  return py::module_::import("crane3d.errors").attr(name);
}

py::object domainInfo(const DomainStatus& st) {
  return py::make_tuple(st.values[0], st.values[1]);
}

void raise(py::object type, const std::string& msg, py::dict attrs) {
  py::object exc = type(msg);
  for (auto item : attrs) exc.attr(item.first) = item.second;
  PyErr_SetObject(type.ptr(), exc.ptr());
}

void translate(std::exception_ptr p) {
  try {
    if (p) std::rethrow_exception(p);
  } catch (const BatchDomainError& e) {
    py::dict a;
    a["condition"] = conditionName(e.status.condition);
    a["values"] = domainInfo(e.status);
    a["row"] = e.row < 0 ? py::object(py::none()) : py::object(py::int_(e.row));
    std::string msg = e.status.message();
    if (e.row >= 0) msg = "row " + std::to_string(e.row) + ": " + msg;
    raise(errorType("DomainError"), msg, a);
  } catch (const IntegrationDomainError& e) {
    py::dict a;
    a["condition"] = conditionName(e.status().condition);
    a["values"] = domainInfo(e.status());
    a["row"] = py::none();
    a["flag"] = e.flag();
    a["flag_name"] = e.flagName();
    a["time"] = e.time();
    a["solver_message"] = e.solverMessage();
    raise(errorType("IntegrationDomainError"), e.what(), a);
  } catch (const SolverError& e) {
    py::dict a;
    a["flag"] = e.flag();
    a["flag_name"] = e.flagName();
    a["time"] = e.time();
    a["solver_message"] = e.solverMessage();
    raise(errorType("SolverError"), e.what(), a);
  } catch (const DomainError& e) {
    py::dict a;
    a["condition"] = conditionName(e.condition());
    a["values"] = domainInfo(e.status());
    a["row"] = py::none();
    raise(errorType("DomainError"), e.what(), a);
  } catch (const ParameterError& e) {
    py::dict a;
    a["field"] = e.field();
    a["value"] = e.value();
    raise(errorType("ParameterError"), e.what(), a);
  }
}

// ---- parameters -----------------------------------------------------------------------
struct Field {
  const char* name;
  double Params::*member;
  const char* doc;
};

const std::vector<Field>& fields() {
  static const std::vector<Field> f = {
      {"m_cart", &Params::m_cart, "cart (trolley) mass m_C [kg]"},
      {"m_bridge", &Params::m_bridge, "bridge mass m_F [kg]"},
      {"m_load", &Params::m_load, "payload mass m [kg]"},
      {"rope_length", &Params::rope_length, "rope length l [m]"},
      {"g", &Params::g, "gravity [m/s^2]"},
      {"c_x", &Params::c_x, "viscous friction, x [N s/m]"},
      {"c_y", &Params::c_y, "viscous friction, y [N s/m]"},
      {"fc_x", &Params::fc_x, "Coulomb friction level, x [N]"},
      {"fc_y", &Params::fc_y, "Coulomb friction level, y [N]"},
      {"v_eps", &Params::v_eps, "Coulomb smoothing speed [m/s]"},
      {"gain_x", &Params::gain_x, "actuator stall force at signal 1, x [N]"},
      {"gain_y", &Params::gain_y, "actuator stall force at signal 1, y [N]"},
      {"emf_x", &Params::emf_x, "actuator back-EMF damping, x [N s/m]"},
      {"emf_y", &Params::emf_y, "actuator back-EMF damping, y [N s/m]"},
      {"inertia_x", &Params::inertia_x, "reflected rotor inertia, x [kg]"},
      {"inertia_y", &Params::inertia_y, "reflected rotor inertia, y [kg]"},
      {"rotor_fc_x", &Params::rotor_fc_x, "rotor Coulomb friction, x [N]"},
      {"rotor_fc_y", &Params::rotor_fc_y, "rotor Coulomb friction, y [N]"},
  };
  return f;
}

const char* frictionName(FrictionKind k) {
  switch (k) {
    case FrictionKind::none:
      return "none";
    case FrictionKind::viscous:
      return "viscous";
    case FrictionKind::coulomb_viscous:
      return "coulomb_viscous";
  }
  return "?";
}

FrictionKind frictionFromName(const std::string& s) {
  if (s == "none") return FrictionKind::none;
  if (s == "viscous") return FrictionKind::viscous;
  if (s == "coulomb_viscous") return FrictionKind::coulomb_viscous;
  throw ParameterError("friction", std::nan(""),
                       "must be 'none', 'viscous' or 'coulomb_viscous', got '" + s + "'");
}

double asReal(py::handle v, const std::string& name) {
  if (py::isinstance<py::bool_>(v) || !(py::isinstance<py::float_>(v) ||
                                        py::isinstance<py::int_>(v) || py::hasattr(v, "__float__")))
    throw py::type_error("parameter '" + name + "' must be a real number, got " +
                         std::string(py::str(py::type::of(v).attr("__name__"))));
  return v.cast<double>();
}

// Sets one named field; unknown names are a TypeError like any bad keyword argument.
void setField(Params& p, const std::string& name, py::handle v) {
  if (name == "friction") {
    p.friction = frictionFromName(v.cast<std::string>());
    return;
  }
  if (name == "actuator") {
    if (!py::isinstance<py::bool_>(v)) throw py::type_error("parameter 'actuator' must be a bool");
    p.actuator = v.cast<bool>();
    return;
  }
  for (const Field& f : fields())
    if (name == f.name) {
      p.*(f.member) = asReal(v, name);
      return;
    }
  throw py::type_error("unknown parameter '" + name + "'");
}

// The identified parameters in ParamIndex order: the columns of jacobian_p and the keys
// of cost_gradient's dJ_dp.
py::tuple paramNameTuple() {
  py::tuple t(kNp);
  for (int i = 0; i < kNp; ++i) t[i] = paramNames()[i];
  return t;
}

Params paramsFromKwargs(Params p, const py::kwargs& kw) {
  for (auto item : kw) setField(p, item.first.cast<std::string>(), item.second);
  validateParams(p);
  return p;
}

py::dict toDict(const Params& p) {
  py::dict d;
  for (const Field& f : fields()) d[f.name] = p.*(f.member);
  d["friction"] = frictionName(p.friction);
  d["actuator"] = p.actuator;
  return d;
}

bool paramsEqual(const Params& a, const Params& b) {
  for (const Field& f : fields())
    if (!(a.*(f.member) == b.*(f.member))) return false;
  return a.friction == b.friction && a.actuator == b.actuator;
}

// ---- array plumbing -------------------------------------------------------------------
// A read-only view of float64 rows of a fixed width: (width,) is one row, (N, width) a
// batch. C-contiguous float64 is used in place; other real dtypes are converted; anything
// else is a TypeError.
struct Rows {
  py::array arr;  // keeps the data alive
  const double* data = nullptr;
  py::ssize_t n = 0;
  bool single = false;
};

Rows rows(py::handle obj, py::ssize_t width, const char* name) {
  py::array a;
  if (py::isinstance<py::array_t<double, py::array::c_style>>(obj)) {
    a = py::reinterpret_borrow<py::array>(obj);  // the common case: used in place
  } else {
    a = py::array::ensure(obj);
    if (!a) throw py::type_error(std::string(name) + " must be an array of real numbers");
    const char kind = a.dtype().kind();
    if (kind != 'f' && kind != 'i' && kind != 'u' && kind != 'b')
      throw py::type_error(std::string(name) + " must hold real numbers, got dtype " +
                           std::string(py::str(a.dtype())));
    a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  }
  Rows r;
  if (a.ndim() == 1 && a.shape(0) == width) {
    r.single = true;
    r.n = 1;
  } else if (a.ndim() == 2 && a.shape(1) == width) {
    r.n = a.shape(0);
  } else {
    std::string shape = "(";
    for (py::ssize_t i = 0; i < a.ndim(); ++i)
      shape += (i ? ", " : "") + std::to_string(a.shape(i));
    shape += a.ndim() == 1 ? ",)" : ")";
    throw py::value_error(std::string(name) + " must have shape (" + std::to_string(width) +
                          ",) or (N, " + std::to_string(width) + "), got " + shape);
  }
  r.data = static_cast<const double*>(a.data());
  r.arr = std::move(a);
  return r;
}

// One u for all rows, or one per row.
void matchRows(const Rows& x, const Rows& u, const char* xn, const char* un) {
  if (u.single || u.n == x.n) return;
  throw py::value_error(std::string(un) + " has " + std::to_string(u.n) + " rows but " + xn +
                        " has " + std::to_string(x.n));
}

py::array_t<double> output(const Rows& x, std::vector<py::ssize_t> tail,
                           py::handle out = py::none()) {
  std::vector<py::ssize_t> shape;
  if (!x.single) shape.push_back(x.n);
  shape.insert(shape.end(), tail.begin(), tail.end());
  if (out.is_none()) return py::array_t<double>(shape);
  // out=: NumPy's convention for writing into a caller's array (no allocation, no
  // first-touch page faults on large batches). It must fit exactly.
  if (!py::isinstance<py::array_t<double, py::array::c_style>>(out))
    throw py::type_error("out must be a C-contiguous float64 array");
  auto o = py::reinterpret_borrow<py::array_t<double>>(out);
  bool ok = o.ndim() == static_cast<py::ssize_t>(shape.size()) && o.writeable();
  for (std::size_t i = 0; ok && i < shape.size(); ++i)
    ok = o.shape(static_cast<py::ssize_t>(i)) == shape[i];
  if (!ok) throw py::value_error("out must be a writeable array of the result's shape");
  return o;
}

// Runs body(data, row) for every row with one workspace per thread. Batches of at least
// kReleaseRows rows run without the GIL (below that, releasing and re-taking it costs more
// than the work: one row is ~50-100 ns), and from kThreadRows rows on two threads (this
// is a 2-core target; thread start-up pays from a few thousand rows). Reports the first
// failing row.
constexpr py::ssize_t kReleaseRows = 64;
constexpr py::ssize_t kThreadRows = 8192;

unsigned hardwareThreads() {
  static const unsigned n = std::max(1u, std::thread::hardware_concurrency());
  return n;
}

template <class Body>
void forRows(py::ssize_t n, Body&& body) {
  auto run = [&](py::ssize_t begin, py::ssize_t end, long& bad, DomainStatus& st) {
    CraneData d;
    for (py::ssize_t i = begin; i < end; ++i) {
      const DomainStatus s = body(d, i);
      if (!s) {
        bad = static_cast<long>(i);
        st = s;
        return;
      }
    }
  };
  long bad0 = -1, bad1 = -1;
  DomainStatus st0, st1;
  if (n < kReleaseRows) {
    run(0, n, bad0, st0);
  } else {
    py::gil_scoped_release release;
    if (n >= kThreadRows && hardwareThreads() > 1) {
      const py::ssize_t mid = n / 2;
      std::thread t([&] { run(mid, n, bad1, st1); });
      run(0, mid, bad0, st0);
      t.join();
    } else {
      run(0, n, bad0, st0);
    }
  }
  if (bad0 >= 0) throw BatchDomainError{st0, bad0};
  if (bad1 >= 0) throw BatchDomainError{st1, bad1};
}

long rowIndex(const Rows& r, long i) {
  return r.single ? -1 : i;
}

using MapState = Eigen::Map<const State>;
using MapControl = Eigen::Map<const Control>;

// ---- the model --------------------------------------------------------------------------
class Crane {
 public:
  explicit Crane(const Params& p) : model_(p) {}
  const CraneModel& model() const { return model_; }

  // x: already converted rows, so callers that need x's shape convert it once.
  template <class Fill>
  py::array_t<double> map(const Rows& x, py::handle uo, std::vector<py::ssize_t> tail, bool diff,
                          bool params, Fill&& fill, py::handle out_arg = py::none()) const {
    const Rows u = rows(uo, kNu, "u");
    matchRows(x, u, "x", "u");
    py::array_t<double> out = output(x, tail, out_arg);
    double* o = out.mutable_data();
    py::ssize_t stride = 1;
    for (auto t : tail) stride *= t;
    try {
      forRows(x.n, [&](CraneData& d, py::ssize_t i) {
        const MapState xi(x.data + kNx * i);
        const MapControl ui(u.data + (u.single ? 0 : kNu * i));
        DomainStatus st = diff ? model_.tryCalcDiff(d, xi, ui) : model_.tryCalc(d, xi, ui);
        if (st && params) model_.calcDiffParams(d, xi, ui);
        if (st) fill(d, i, o + stride * i);
        return st;
      });
    } catch (BatchDomainError& e) {
      e.row = rowIndex(x, e.row);
      throw;
    }
    return out;
  }

 private:
  CraneModel model_;
};

template <int R, int C>
void store(const Eigen::Matrix<double, R, C>& m, double* o) {
  Eigen::Map<Eigen::Matrix<double, R, C, (C > 1 ? Eigen::RowMajor : Eigen::ColMajor)>> dst(o);
  dst = m;
}

// Rows of angle pairs through one of the sensors.hpp conversions (which throw DomainError).
template <class Convert>
py::array_t<double> angleMap(py::handle obj, const char* name, Convert&& convert) {
  const Rows r = rows(obj, 2, name);
  py::array_t<double> out = output(r, {2});
  double* o = out.mutable_data();
  try {
    forRows(r.n, [&](CraneData&, py::ssize_t i) {
      try {
        store<2, 1>(convert(r.data[2 * i], r.data[2 * i + 1]), o + 2 * i);
      } catch (const DomainError& e) {
        return e.status();
      }
      return DomainStatus{};
    });
  } catch (BatchDomainError& e) {
    e.row = rowIndex(r, e.row);
    throw;
  }
  return out;
}

Params paramsOrDefault(const py::object& params, const py::kwargs& kw) {
  Params p = params.is_none() ? Params() : params.cast<Params>();
  return paramsFromKwargs(p, kw);
}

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
  d["stiff_steps"] = s.stiff_steps;
  d["recomputed_steps"] = s.recomputed_steps;
  return d;
}

using Grid = Eigen::Ref<const Eigen::VectorXd>;
using Controls = Eigen::Ref<const RowMatrixX2>;

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "crane3d C++ core (see the crane3d package for the documented API)";
  py::register_exception_translator(&translate);

  py::class_<Params>(m, "Params", R"doc(
Physical parameters of the crane (SI units). Params(**overrides) starts from the
laboratory defaults; invalid values raise crane3d.ParameterError (a ValueError) naming
the field. friction is 'none', 'viscous' or 'coulomb_viscous'; actuator=True makes the
controls normalised motor signals (see docs/model.md).)doc")
      .def(py::init([](const py::kwargs& kw) { return paramsFromKwargs(Params(), kw); }))
      .def_property(
          "friction", [](const Params& p) { return frictionName(p.friction); },
          [](Params& p, const std::string& s) { p.friction = frictionFromName(s); },
          "friction law: 'none', 'viscous' or 'coulomb_viscous'")
      .def_readwrite("actuator", &Params::actuator, "controls are motor signals when True")
      .def("to_dict", &toDict, "all fields as a dict")
      .def_static(
          "from_dict", [](const py::dict& d) { return paramsFromKwargs(Params(), py::kwargs(d)); },
          py::arg("d"))
      .def("__eq__",
           [](const Params& a, py::object b) {
             return py::isinstance<Params>(b) && paramsEqual(a, b.cast<Params>());
           })
      .def("__ne__",
           [](const Params& a, py::object b) {
             return !(py::isinstance<Params>(b) && paramsEqual(a, b.cast<Params>()));
           })
      .def("__repr__",
           [](const Params& p) {
             std::string s = "Params(";
             bool first = true;
             for (auto item : toDict(p)) {
               s += (first ? "" : ", ") + item.first.cast<std::string>() + "=" +
                    std::string(py::repr(item.second));
               first = false;
             }
             return s + ")";
           })
      .def("copy", [](const Params& p) { return p; })
      .def(py::pickle([](const Params& p) { return toDict(p); },
                      [](const py::dict& d) { return paramsFromKwargs(Params(), py::kwargs(d)); }))
      .def_property_readonly_static("param_names", [](py::object) { return paramNameTuple(); });
  auto params_cls = m.attr("Params");
  for (const Field& f : fields()) {
    double Params::*member = f.member;
    const std::string name = f.name;
    py::cpp_function get([member](const Params& p) { return p.*member; });
    py::cpp_function set([member, name](Params& p, py::handle v) {
      const double old = p.*member;
      p.*member = asReal(v, name);
      try {
        validateParams(p);
      } catch (...) {
        p.*member = old;  // a rejected value leaves the object as it was
        throw;
      }
    });
    params_cls.attr(f.name) = py::reinterpret_steal<py::object>(
        PyObject_CallFunctionObjArgs(reinterpret_cast<PyObject*>(&PyProperty_Type), get.ptr(),
                                     set.ptr(), Py_None, py::str(f.doc).ptr(), nullptr));
  }

  py::class_<Crane>(m, "Crane", R"doc(
The crane model. Crane(params=None, **overrides). Every evaluation takes one state x (8,)
with u (2,), or a batch x (N, 8) with u (N, 2) or (2,), and returns the matching shapes.
States outside the model's domain raise crane3d.DomainError naming the condition and row.)doc")
      .def(py::init([](py::object params, const py::kwargs& kw) {
             return Crane(paramsOrDefault(params, kw));
           }),
           py::arg("params") = py::none())
      .def_property_readonly(
          "params", [](const Crane& c) { return c.model().params(); }, "a copy of the parameters")
      .def_property_readonly_static("param_names", [](py::object) { return paramNameTuple(); })
      .def(
          "rhs",
          [](const Crane& c, py::handle x, py::handle u, py::handle out) {
            return c.map(
                rows(x, kNx, "x"), u, {kNx}, false, false,
                [](const CraneData& d, py::ssize_t, double* o) { store<kNx, 1>(d.f, o); }, out);
          },
          py::arg("x"), py::arg("u"), py::arg("out") = py::none(), "F(x, u): (8,) or (N, 8)")
      .def(
          "jacobian_x",
          [](const Crane& c, py::handle x, py::handle u, py::handle out) {
            return c.map(
                rows(x, kNx, "x"), u, {kNx, kNx}, true, false,
                [](const CraneData& d, py::ssize_t, double* o) { store<kNx, kNx>(d.df_dx, o); },
                out);
          },
          py::arg("x"), py::arg("u"), py::arg("out") = py::none(), "dF/dx: (8, 8) or (N, 8, 8)")
      .def(
          "jacobian_u",
          [](const Crane& c, py::handle x, py::handle u, py::handle out) {
            return c.map(
                rows(x, kNx, "x"), u, {kNx, kNu}, true, false,
                [](const CraneData& d, py::ssize_t, double* o) { store<kNx, kNu>(d.df_du, o); },
                out);
          },
          py::arg("x"), py::arg("u"), py::arg("out") = py::none(), "dF/du: (8, 2) or (N, 8, 2)")
      .def(
          "jacobian_p",
          [](const Crane& c, py::handle x, py::handle u) {
            return c.map(
                rows(x, kNx, "x"), u, {kNx, kNp}, false, true,
                [](const CraneData& d, py::ssize_t, double* o) { store<kNx, kNp>(d.df_dp, o); });
          },
          py::arg("x"), py::arg("u"), "dF/dp: (8, 16) or (N, 8, 16), columns Crane.param_names")
      .def(
          "adjoint_rhs",
          [](const Crane& c, py::handle x, py::handle u, py::handle lam) {
            const Rows l = rows(lam, kNx, "lam");
            const Rows xr = rows(x, kNx, "x");
            if (l.single != xr.single || l.n != xr.n)
              throw py::value_error("lam must have the shape of x");
            return c.map(xr, u, {kNx}, true, false,
                         [&](const CraneData& d, py::ssize_t i, double* o) {
                           Eigen::Map<State> out(o);
                           c.model().adjointRhs(d, MapState(l.data + kNx * i), State::Zero(), out);
                         });
          },
          py::arg("x"), py::arg("u"), py::arg("lam"), "-(dF/dx)^T lam: (8,) or (N, 8)")
      .def(
          "linearize",
          [](const Crane& c, py::handle x, py::handle u) {
            const Rows xr = rows(x, kNx, "x");
            py::array_t<double> B = output(xr, {kNx, kNu});
            double* b = B.mutable_data();
            py::array_t<double> A = c.map(xr, u, {kNx, kNx}, true, false,
                                          [&](const CraneData& d, py::ssize_t i, double* o) {
                                            store<kNx, kNx>(d.df_dx, o);
                                            store<kNx, kNu>(d.df_du, b + kNx * kNu * i);
                                          });
            return py::make_tuple(A, B);
          },
          py::arg("x"), py::arg("u"),
          "(A, B) = (dF/dx, dF/du) from one evaluation: the linearisation x' ~ A dx + B du")
      .def(
          "payload_position",
          [](const Crane& c, py::handle xo) {
            const Rows x = rows(xo, kNx, "x");
            py::array_t<double> out = output(x, {3});
            double* o = out.mutable_data();
            const double l = c.model().params().rope_length;
            try {
              forRows(x.n, [&](CraneData&, py::ssize_t i) {
                const MapState xi(x.data + kNx * i);
                DomainStatus st = c.model().checkInputs(xi, Control::Zero());
                if (st) store<3, 1>(payloadPosition(xi, l), o + 3 * i);
                return st;
              });
            } catch (BatchDomainError& e) {
              e.row = rowIndex(x, e.row);
              throw;
            }
            return out;
          },
          py::arg("x"), "payload position in world coordinates [m]: (3,) or (N, 3)")
      .def(py::pickle(
          [](const Crane& c) { return toDict(c.model().params()); },
          [](const py::dict& d) { return Crane(paramsFromKwargs(Params(), py::kwargs(d))); }))
      .def("__repr__", [](const Crane& c) {
        return "Crane(" + std::string(py::repr(py::cast(c.model().params()))) + ")";
      });

  m.def(
      "sensor_from_state",
      [](py::handle a) {
        return angleMap(a, "alpha", [](double ax, double ay) { return sensorFromState(ax, ay); });
      },
      py::arg("alpha"),
      "rope angles (alpha_x, alpha_y) -> encoder angles (beta_x, beta_y), eq. (4)");
  m.def(
      "state_from_sensor",
      [](py::handle b) {
        return angleMap(b, "beta", [](double bx, double by) { return stateFromSensor(bx, by); });
      },
      py::arg("beta"),
      "encoder angles (beta_x, beta_y) -> rope angles (alpha_x, alpha_y), eq. (4)");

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
  m.def(
      "transfer_scenario",
      [](int N, double T) {
        const Scenario s = transferScenario(N, T);
        return py::make_tuple(s.params, s.x0, s.t_grid, s.U, s.cost, s.options);
      },
      py::arg("N") = 100, py::arg("T") = 5.0);
}
