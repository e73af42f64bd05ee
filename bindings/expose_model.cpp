// crane3d._core: Crane (the model over rows of NumPy arrays), the sensor conversions and
// the batch thread setting.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <unsupported/Eigen/AutoDiff>
#include <vector>

#include "common.hpp"

namespace bind {

// A read-only view of float64 rows of a fixed width: (width,) is one row, (N, width) a
// batch. C-contiguous float64 is used in place; other real dtypes and layouts are
// converted; anything else is a TypeError.
Rows rows(py::handle obj, py::ssize_t width, const char* name) {
  py::array a;
  if (py::isinstance<py::array_t<double, py::array::c_style>>(obj)) {
    a = py::reinterpret_borrow<py::array>(obj);  // the common case: used in place
  } else {
    // Through NumPy itself: its errors (MemoryError for a huge broadcast view, ValueError
    // for ragged lists) are the answer, where array_t::ensure would clear them and return
    // an empty handle.
    static const py::handle asarray =
        py::object(py::module_::import("numpy").attr("asarray")).release();
    a = asarray(obj);
    const char kind = a.dtype().kind();
    if (kind != 'f' && kind != 'i' && kind != 'u' && kind != 'b')
      throw py::type_error(std::string(name) + " must hold real numbers, got dtype " +
                           std::string(py::str(a.dtype())));
    a = asarray(a, py::arg("dtype") = py::dtype::of<double>(), py::arg("order") = "C");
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

namespace {

// Batches of at least this many rows run without the GIL: below it, releasing and
// re-taking it costs more than the work.
constexpr py::ssize_t kReleaseRows = 64;

// Byte ranges [begin, end) of the data: both are C-contiguous here.
bool overlaps(const void* a, py::ssize_t a_bytes, const void* b, py::ssize_t b_bytes) {
  if (a_bytes <= 0 || b_bytes <= 0) return false;
  const auto* pa = static_cast<const char*>(a);
  const auto* pb = static_cast<const char*>(b);
  return pa < pb + b_bytes && pb < pa + a_bytes;
}

py::ssize_t bytes(const Rows& r, py::ssize_t width) {
  return r.n * width * static_cast<py::ssize_t>(sizeof(double));
}

// Where a result goes: a new array, or the caller's out= (NumPy's convention for writing
// into a caller's array: no allocation, no first-touch page faults on large batches).
// If out shares memory with an input, rows would be overwritten before they are read, so
// the result is computed into a temporary and copied into out at the end (finish()):
// the result is always what it would be with out=None. The exception is out=x exactly for
// an elementwise result (rhs): each row is read before it is written, so it runs in place.
struct Output {
  py::array_t<double> result;  // what the caller gets
  py::array_t<double> work;    // what is written while rows are evaluated
  double* data() { return work.mutable_data(); }
  void finish() {
    if (!work.is(result))
      std::memcpy(result.mutable_data(), work.data(), static_cast<std::size_t>(result.nbytes()));
  }
};

Output output(const Rows& x, const std::vector<py::ssize_t>& tail, py::handle out,
              const std::vector<std::pair<const Rows*, py::ssize_t>>& inputs = {}) {
  std::vector<py::ssize_t> shape;
  if (!x.single) shape.push_back(x.n);
  shape.insert(shape.end(), tail.begin(), tail.end());
  if (out.is_none()) {
    py::array_t<double> a(shape);
    return Output{a, a};
  }
  if (!py::isinstance<py::array_t<double, py::array::c_style>>(out))
    throw py::type_error("out must be a C-contiguous float64 array");
  auto o = py::reinterpret_borrow<py::array_t<double>>(out);
  bool ok = o.ndim() == static_cast<py::ssize_t>(shape.size()) && o.writeable();
  for (std::size_t i = 0; ok && i < shape.size(); ++i)
    ok = o.shape(static_cast<py::ssize_t>(i)) == shape[i];
  if (!ok) throw py::value_error("out must be a writeable array of the result's shape");
  const bool elementwise = tail.size() == 1 && tail[0] == kNx;
  bool shared = false;
  for (const auto& [in, width] : inputs) {
    const bool same =
        elementwise && in == &x && in->data == o.data() && o.nbytes() == bytes(x, kNx);
    if (!same && overlaps(o.data(), o.nbytes(), in->data, bytes(*in, width))) shared = true;
  }
  if (!shared) return Output{o, o};
  return Output{o, py::array_t<double>(shape)};
}

// Runs body(data, row) over every row (without the GIL for batches, on the threads of
// crane3d/batch.hpp) and throws the first failing row's DomainError.
template <class Body>
void forRows(const Rows& r, Body&& body) {
  batch::Failure f;
  if (r.n < kReleaseRows) {
    f = batch::forRows(r.n, body);
  } else {
    py::gil_scoped_release release;
    f = batch::forRows(r.n, body);
  }
  if (f) throw BatchDomainError{f.status, r.single ? -1 : static_cast<long>(f.row)};
}

template <int R, int C>
void store(const Eigen::Matrix<double, R, C>& m, double* o) {
  Eigen::Map<Eigen::Matrix<double, R, C, (C > 1 ? Eigen::RowMajor : Eigen::ColMajor)>> dst(o);
  dst = m;
}

using MapState = Eigen::Map<const State>;
using MapControl = Eigen::Map<const Control>;

enum class Eval { value, diff, params };

// F, its Jacobians or dF/dp per row: fill(d, i, o) stores row i's result at o.
template <class Fill>
py::array_t<double> map(const Crane& c, const Rows& x, py::handle uo,
                        const std::vector<py::ssize_t>& tail, Eval what, Fill&& fill,
                        py::handle out_arg = py::none(),
                        std::vector<std::pair<const Rows*, py::ssize_t>> extra = {}) {
  const Rows u = rows(uo, kNu, "u");
  matchRows(x, u, "x", "u");
  extra.push_back({&x, kNx});
  extra.push_back({&u, kNu});
  Output out = output(x, tail, out_arg, extra);
  double* o = out.data();
  py::ssize_t stride = 1;
  for (auto t : tail) stride *= t;
  const CraneModel& model = c.model();
  forRows(x, [&](CraneData& d, std::ptrdiff_t i) {
    const MapState xi(x.data + kNx * i);
    const MapControl ui(u.data + (u.single ? 0 : kNu * i));
    DomainStatus st = what == Eval::value  ? model.tryCalc(d, xi, ui)
                      : what == Eval::diff ? model.tryCalcDiff(d, xi, ui)
                                           : model.tryCalcDiffParams(d, xi, ui);
    if (st) st = fill(d, i, o + stride * i);
    return st;
  });
  out.finish();
  return out.result;
}

// Rows of angle pairs through one of the sensors.hpp conversions (which throw DomainError).
template <class Convert>
py::array_t<double> angleMap(py::handle obj, const char* name, Convert&& convert) {
  const Rows r = rows(obj, 2, name);
  Output out = output(r, {2}, py::none());
  double* o = out.data();
  forRows(r, [&](CraneData&, std::ptrdiff_t i) {
    try {
      store<2, 1>(convert(r.data[2 * i], r.data[2 * i + 1]), o + 2 * i);
    } catch (const DomainError& e) {
      return e.status();
    }
    return DomainStatus{};
  });
  return out.result;
}

Params paramsOrDefault(const py::object& params, const py::kwargs& kw) {
  if (params.is_none()) return paramsFromKwargs(Params(), kw);
  if (!py::isinstance<Params>(params))
    throw py::type_error("params must be a crane3d.Params or None, got " +
                         std::string(py::str(py::type::of(params).attr("__name__"))));
  return paramsFromKwargs(params.cast<const Params&>(), kw);
}

DomainStatus ok() {
  return DomainStatus{};
}

}  // namespace

void exposeModel(py::module_& m) {
  py::class_<Crane>(m, "Crane", R"doc(
The crane model. Crane(params=None, **overrides). Every evaluation takes one state x (8,)
with u (2,), or a batch x (N, 8) with u (N, 2) or (2,), and returns the matching shapes.
Inputs of any real dtype and layout are converted to float64. States outside the model's
domain raise crane3d.DomainError naming the condition and row. out= (rhs, jacobian_x,
jacobian_u) writes into a C-contiguous float64 array of the result's shape; if it shares
memory with x or u the result is computed first and then copied, so it is the same as
without out=.)doc")
      .def(py::init([](ParamsArg params, const py::kwargs& kw) {
             return Crane(paramsOrDefault(params, kw));
           }),
           py::arg("params") = py::none())
      .def_property_readonly(
          "params", [](const Crane& c) { return FrozenParams(c.model().params()); },
          "the parameters, read-only (see with_params)")
      .def(
          "with_params",
          [](const Crane& c, const py::kwargs& kw) {
            return Crane(paramsFromKwargs(c.model().params(), kw));
          },
          "a new Crane with these parameters changed: crane.with_params(m_load=3.0)")
      .def_property_readonly_static("param_names",
                                    [](py::object) { return py::tuple(py::cast(paramNames())); })
      .def(
          "rhs",
          [](const Crane& c, ArrayLike x, ArrayLike u, OutArray out) {
            return map(
                c, rows(x, kNx, "x"), u, {kNx}, Eval::value,
                [](const CraneData& d, std::ptrdiff_t, double* o) {
                  store<kNx, 1>(d.f, o);
                  return ok();
                },
                out);
          },
          py::arg("x"), py::arg("u"), py::arg("out") = py::none(), "F(x, u): (8,) or (N, 8)")
      .def(
          "jacobian_x",
          [](const Crane& c, ArrayLike x, ArrayLike u, OutArray out) {
            return map(
                c, rows(x, kNx, "x"), u, {kNx, kNx}, Eval::diff,
                [](const CraneData& d, std::ptrdiff_t, double* o) {
                  store<kNx, kNx>(d.df_dx, o);
                  return ok();
                },
                out);
          },
          py::arg("x"), py::arg("u"), py::arg("out") = py::none(), "dF/dx: (8, 8) or (N, 8, 8)")
      .def(
          "jacobian_u",
          [](const Crane& c, ArrayLike x, ArrayLike u, OutArray out) {
            return map(
                c, rows(x, kNx, "x"), u, {kNx, kNu}, Eval::diff,
                [](const CraneData& d, std::ptrdiff_t, double* o) {
                  store<kNx, kNu>(d.df_du, o);
                  return ok();
                },
                out);
          },
          py::arg("x"), py::arg("u"), py::arg("out") = py::none(), "dF/du: (8, 2) or (N, 8, 2)")
      .def(
          "jacobian_p",
          [](const Crane& c, ArrayLike x, ArrayLike u) {
            return map(c, rows(x, kNx, "x"), u, {kNx, kNp}, Eval::params,
                       [](const CraneData& d, std::ptrdiff_t, double* o) {
                         store<kNx, kNp>(d.df_dp, o);
                         return ok();
                       });
          },
          py::arg("x"), py::arg("u"), "dF/dp: (8, 16) or (N, 8, 16), columns Crane.param_names")
      .def(
          "adjoint_rhs",
          [](const Crane& c, ArrayLike x, ArrayLike u, ArrayLike lam) {
            const Rows xr = rows(x, kNx, "x");
            const Rows l = rows(lam, kNx, "lam");
            if (l.single != xr.single || l.n != xr.n)
              throw py::value_error("lam must have the shape of x");
            return map(
                c, xr, u, {kNx}, Eval::diff, [&](const CraneData& d, std::ptrdiff_t i, double* o) {
                  Eigen::Map<State> res(o);
                  return c.model().tryAdjointRhs(d, MapState(l.data + kNx * i), State::Zero(), res);
                });
          },
          py::arg("x"), py::arg("u"), py::arg("lam"),
          "-(dF/dx)^T lam: (8,) or (N, 8); a lam that is not finite, or one so large that the "
          "result overflows, is a DomainError (non_finite_costate / non_finite_result)")
      .def(
          "linearize",
          [](const Crane& c, ArrayLike x, ArrayLike u) {
            const Rows xr = rows(x, kNx, "x");
            Output B = output(xr, {kNx, kNu}, py::none());
            double* b = B.data();
            py::array_t<double> A = map(c, xr, u, {kNx, kNx}, Eval::diff,
                                        [&](const CraneData& d, std::ptrdiff_t i, double* o) {
                                          store<kNx, kNx>(d.df_dx, o);
                                          store<kNx, kNu>(d.df_du, b + kNx * kNu * i);
                                          return ok();
                                        });
            return std::make_pair(A, B.result);
          },
          py::arg("x"), py::arg("u"),
          "(A, B) = (dF/dx, dF/du) from one evaluation: the linearisation x' ~ A dx + B du")
      .def(
          "hessian",
          [](const Crane& c, ArrayLike x, ArrayLike u) {
            // Forward-mode AD (10 directions: x, u) through calc and the analytic
            // calcDiff: the derivatives of the Jacobians, exact to rounding. At rest
            // (S = 0) AD meets the 0/0 of d sqrt(S^2) that calcDiff resolves by its limit,
            // and F is not twice differentiable there in every direction: central
            // differences of the analytic Jacobian stand in. The double evaluation that
            // map() runs first checks the domain and names failures.
            constexpr int kNz = kNx + kNu;
            using AD = Eigen::AutoDiffScalar<Eigen::Matrix<double, kNz, 1>>;
            const Rows xr = rows(x, kNx, "x");
            const Rows ur = rows(u, kNu, "u");
            const CraneModel& model = c.model();
            const CraneModelTpl<AD> ad_model = model.cast<AD>();
            return map(c, xr, u, {kNx, kNz, kNz}, Eval::diff,
                       [&](const CraneData&, std::ptrdiff_t i, double* o) {
                         Eigen::Matrix<double, kNz, 1> z;
                         z.head<kNx>() = Eigen::Map<const State>(xr.data + kNx * i);
                         z.tail<kNu>() =
                             Eigen::Map<const Control>(ur.data + (ur.single ? 0 : kNu * i));
                         CraneDataTpl<AD> d;
                         StateTpl<AD> xa;
                         ControlTpl<AD> ua;
                         for (int k = 0; k < kNx; ++k) xa[k] = AD(z[k], kNz, k);
                         for (int k = 0; k < kNu; ++k) ua[k] = AD(z[kNx + k], kNz, kNx + k);
                         ad_model.calc(d, xa, ua);
                         ad_model.calcDiff(d, xa, ua);
                         bool finite = true;
                         for (int r = 0; r < kNx; ++r)
                           for (int j = 0; j < kNz; ++j) {
                             const AD& e = j < kNx ? d.df_dx(r, j) : d.df_du(r, j - kNx);
                             for (int k = 0; k < kNz; ++k) {
                               const double v = e.derivatives()[k];
                               finite = finite && std::isfinite(v);
                               o[(r * kNz + j) * kNz + k] = v;
                             }
                           }
                         if (finite) return ok();
                         CraneData dp, dm;
                         for (int k = 0; k < kNz; ++k) {
                           // about the cube root of the machine epsilon: truncation ~ rounding
                           const double h = 6e-6 * std::max(1.0, std::abs(z[k]));
                           Eigen::Matrix<double, kNz, 1> zp = z, zm = z;
                           zp[k] += h;
                           zm[k] -= h;
                           DomainStatus st = model.tryCalcDiff(dp, zp.head<kNx>(), zp.tail<kNu>());
                           if (st) st = model.tryCalcDiff(dm, zm.head<kNx>(), zm.tail<kNu>());
                           if (!st) return st;
                           for (int r = 0; r < kNx; ++r)
                             for (int j = 0; j < kNz; ++j) {
                               const double jp = j < kNx ? dp.df_dx(r, j) : dp.df_du(r, j - kNx);
                               const double jm = j < kNx ? dm.df_dx(r, j) : dm.df_du(r, j - kNx);
                               const double v = (jp - jm) / (2 * h);
                               if (!std::isfinite(v)) {
                                 DomainStatus bad;
                                 bad.condition = DomainCondition::non_finite_result;
                                 bad.values = {{static_cast<double>((r * kNz + j) * kNz + k), v}};
                                 return bad;
                               }
                               o[(r * kNz + j) * kNz + k] = v;
                             }
                         }
                         return ok();
                       });
          },
          py::arg("x"), py::arg("u"),
          "second derivatives d2F_i / dz_j dz_k, z = (x, u): (8, 10, 10) or (N, 8, 10, 10); "
          "forward-mode AD through the analytic Jacobian, at rest (both rope angles 0) "
          "central differences of it")
      .def(
          "payload_position",
          [](const Crane& c, ArrayLike xo) {
            const Rows x = rows(xo, kNx, "x");
            Output out = output(x, {3}, py::none());
            double* o = out.data();
            const double l = c.model().params().rope_length;
            forRows(x, [&](CraneData&, std::ptrdiff_t i) {
              const MapState xi(x.data + kNx * i);
              DomainStatus st = c.model().checkInputs(xi, Control::Zero());
              if (st) store<3, 1>(payloadPosition(xi, l), o + 3 * i);
              return st;
            });
            return out.result;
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
      [](ArrayLike a) {
        return angleMap(a, "alpha", [](double ax, double ay) { return sensorFromState(ax, ay); });
      },
      py::arg("alpha"),
      "rope angles (alpha_x, alpha_y) -> encoder angles (beta_x, beta_y), eq. (4)");
  m.def(
      "sensor_jacobian",
      [](ArrayLike a) {
        const Rows r = rows(a, 2, "alpha");
        Output out = output(r, {2, 2}, py::none());
        double* o = out.data();
        forRows(r, [&](CraneData&, std::ptrdiff_t i) {
          Eigen::Matrix2d J;
          try {
            sensorFromState(r.data[2 * i], r.data[2 * i + 1], &J);
          } catch (const DomainError& e) {
            return e.status();
          }
          store<2, 2>(J, o + 4 * i);
          return DomainStatus{};
        });
        return out.result;
      },
      py::arg("alpha"),
      "d(beta)/d(alpha) of eq. (4) at the rope angles alpha: (2, 2) or (N, 2, 2)");
  m.def(
      "state_from_sensor",
      [](ArrayLike b) {
        return angleMap(b, "beta", [](double bx, double by) { return stateFromSensor(bx, by); });
      },
      py::arg("beta"),
      "encoder angles (beta_x, beta_y) -> rope angles (alpha_x, alpha_y), eq. (4)");

  m.def("set_num_threads", &batch::setNumThreads, py::arg("n"),
        "threads for large batches of the Crane methods: n >= 1, or 0 for the hardware's "
        "concurrency (the default)");
  m.def("get_num_threads", &batch::numThreads,
        "threads a large batch is split over (it is split only when each gets enough rows)");
}

}  // namespace bind
