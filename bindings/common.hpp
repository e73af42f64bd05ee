// crane3d._core: what the expose*() translation units share. The bindings are array
// plumbing and error translation only: formulas, parameter metadata, validation and the
// batch policy live in include/crane3d/.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <mutex>
#include <string>

#include "crane3d/crane3d.hpp"
#include "crane3d/model/batch.hpp"
#include "crane3d/sim/integrate.hpp"
#include "crane3d/sim/scenarios.hpp"

namespace bind {

namespace py = pybind11;
using namespace crane3d;

// The bound model. Parameters are fixed at construction (CraneModel precomputes from them).
class Crane {
 public:
  explicit Crane(const Params& p) : model_(p) {}
  const CraneModel& model() const { return model_; }

 private:
  CraneModel model_;
};

// Crane.stepper: Crane.step with dt and the options fixed and checked once, called with
// (x, u) only: a controller or an environment calling it every few microseconds pays
// neither the keyword parsing nor the validation again.
// It keeps a crane3d::Stepper, whose integrator its calls on one thread reuse; a call that
// finds it busy (another Python thread, the GIL released) steps with a copy instead.
struct Stepper {
  explicit Stepper(crane3d::Stepper s) : own(std::move(s)) {}
  crane3d::Stepper own;
  std::mutex busy;  // held while a call uses `own`
};

// What Crane.params returns: the crane's parameters, read-only (assigning to a field of a
// copy that the crane never sees again would silently do nothing).
struct FrozenParams : Params {
  explicit FrozenParams(const Params& p) : Params(p) {}
};

// A domain failure in row `row` of a batch (-1 for a single input).
struct BatchDomainError {
  DomainStatus status;
  long row;
};

// Objects made by cls.__new__(cls) without __init__ hold no C++ value: pybind11 would hand
// uninitialised memory to the method. Every load of a bound class goes through this.
inline void requireConstructed(py::handle src) {
  if (src.is_none() || !py::detail::get_type_info(Py_TYPE(src.ptr()))) return;
  auto* inst = reinterpret_cast<py::detail::instance*>(src.ptr());
  for (auto vh : py::detail::values_and_holders(inst))
    if (!vh.holder_constructed())
      throw py::type_error(std::string(Py_TYPE(src.ptr())->tp_name) +
                           " object is not initialised (created by __new__ without __init__)");
}

// Any object NumPy can turn into an array; the name is what signatures and stubs show.
class ArrayLike : public py::object {
 public:
  static bool any(PyObject*) { return true; }
  PYBIND11_OBJECT_DEFAULT(ArrayLike, object, any)
};

// Arguments taken as they come, so that the checks of expose_*.cpp (not pybind11's
// casts) decide and their errors name the parameter; the class names what signatures and
// stubs show (see handle_type_name below).
#define CRANE3D_ANY_ARG(Name)                   \
  class Name : public py::object {              \
   public:                                      \
    static bool any(PyObject*) { return true; } \
    PYBIND11_OBJECT_DEFAULT(Name, object, any)  \
  };
CRANE3D_ANY_ARG(OutArray)   // out=: a float64 array to write into, or None
CRANE3D_ANY_ARG(RealArg)    // a parameter value
CRANE3D_ANY_ARG(BoolArg)    // actuator
CRANE3D_ANY_ARG(StrArg)     // friction
CRANE3D_ANY_ARG(ParamsArg)  // Crane(params=...)
#undef CRANE3D_ANY_ARG

// A read-only view of float64 rows of a fixed width: (width,) is one row, (N, width) a
// batch. C-contiguous float64 is used in place; other real dtypes and layouts are
// converted through numpy.asarray (whose own errors are the answer); anything else is a
// TypeError, a wrong shape a ValueError naming the argument.
struct Rows {
  py::array arr;  // keeps the data alive
  const double* data = nullptr;
  py::ssize_t n = 0;
  bool single = false;
};
Rows rows(py::handle obj, py::ssize_t width, const char* name);
// One u for all rows, or one per row.
void matchRows(const Rows& x, const Rows& u, const char* xn, const char* un);

void exposeErrors(py::module_& m);
void exposeParams(py::module_& m);
void exposeModel(py::module_& m);
void exposeIntegration(py::module_& m);
void exposeMpc(py::module_& m);
void exposeEkf(py::module_& m);

// Params from kwargs on top of p (shared by Crane's constructor and the pickles).
Params paramsFromKwargs(Params p, const py::kwargs& kw);
py::dict toDict(const Params& p);

}  // namespace bind

namespace pybind11 {
namespace detail {

template <class T>
class constructed_caster : public type_caster_base<T> {
 public:
  bool load(handle src, bool convert) {
    if (!type_caster_base<T>::load(src, convert)) return false;
    bind::requireConstructed(src);
    return true;
  }
};

template <>
class type_caster<bind::Crane> : public constructed_caster<bind::Crane> {};
template <>
class type_caster<bind::Stepper> : public constructed_caster<bind::Stepper> {};
template <>
class type_caster<crane3d::Params> : public constructed_caster<crane3d::Params> {};
template <>
class type_caster<bind::FrozenParams> : public constructed_caster<bind::FrozenParams> {};
template <>
class type_caster<crane3d::SolverOptions> : public constructed_caster<crane3d::SolverOptions> {};
template <>
class type_caster<crane3d::QuadraticCost> : public constructed_caster<crane3d::QuadraticCost> {};

template <>
struct handle_type_name<bind::ArrayLike> {
  static constexpr auto name = const_name("numpy.typing.ArrayLike");
};
template <>
struct handle_type_name<bind::OutArray> {
  static constexpr auto name = const_name("numpy.typing.NDArray[numpy.float64] | None");
};
template <>
struct handle_type_name<bind::RealArg> {
  static constexpr auto name = const_name("float");
};
template <>
struct handle_type_name<bind::BoolArg> {
  static constexpr auto name = const_name("bool");
};
template <>
struct handle_type_name<bind::StrArg> {
  static constexpr auto name = const_name("str");
};
template <>
struct handle_type_name<bind::ParamsArg> {
  static constexpr auto name = const_name("Params | None");
};

}  // namespace detail
}  // namespace pybind11
