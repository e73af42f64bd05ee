// crane3d._core: Params, its read-only form FrozenParams, and the Python face of the field
// table of include/crane3d/params.hpp (properties, dicts, pickles all come from it).
#include <cmath>
#include <limits>
#include <string>

#include "common.hpp"

namespace bind {

namespace {

std::string typeName(py::handle v) {
  return py::str(py::type::of(v).attr("__name__"));
}

// A Python real number as a double. Python ints beyond float64's range are a
// ParameterError (like any other value that is not finite), not a failed cast.
double asReal(py::handle v, const char* name) {
  if (py::isinstance<py::bool_>(v) || !(py::isinstance<py::float_>(v) ||
                                        py::isinstance<py::int_>(v) || py::hasattr(v, "__float__")))
    throw py::type_error(std::string("parameter '") + name + "' must be a real number, got " +
                         typeName(v));
  const double x = PyFloat_AsDouble(v.ptr());
  if (x == -1.0 && PyErr_Occurred()) {
    if (!PyErr_ExceptionMatches(PyExc_OverflowError)) throw py::error_already_set();
    PyErr_Clear();
    const bool negative = v < py::int_(0);
    throw ParameterError(name,
                         negative ? -std::numeric_limits<double>::infinity()
                                  : std::numeric_limits<double>::infinity(),
                         "must be finite (too large for a float64)");
  }
  return x;
}

FrictionKind asFriction(py::handle v) {
  if (!py::isinstance<py::str>(v))
    throw py::type_error(
        "parameter 'friction' must be a str ('none', 'viscous' or 'coulomb_viscous'), got " +
        typeName(v));
  return frictionFromName(v.cast<std::string>());
}

bool asFlag(py::handle v) {
  if (!py::isinstance<py::bool_>(v))
    throw py::type_error("parameter 'actuator' must be a bool, got " + typeName(v));
  return v.cast<bool>();
}

// The table entry of the real field called name, or nullptr.
const FieldInfo* findField(const std::string& name) {
  static const std::vector<FieldInfo> all = [] {
    std::vector<FieldInfo> f;
    const Params p;
    visitFields(p, [&f](const FieldInfo& i, const double&) { f.push_back(i); });
    return f;
  }();
  for (const FieldInfo& f : all)
    if (name == f.name) return &f;
  return nullptr;
}

// Sets one named field, checked; unknown names are a TypeError like any bad keyword.
void setNamed(Params& p, const std::string& name, py::handle v) {
  if (name == "friction") {
    p.friction = asFriction(v);
  } else if (name == "actuator") {
    p.actuator = asFlag(v);
  } else if (const FieldInfo* f = findField(name)) {
    const double x = asReal(v, f->name);
    checkField(*f, x);
    p.setField(f->name, x);
  } else {
    throw py::type_error("unknown parameter '" + name + "'");
  }
}

py::tuple paramNameTuple() {
  py::tuple t(kNp);
  for (int i = 0; i < kNp; ++i) t[i] = paramNames()[static_cast<std::size_t>(i)];
  return t;
}

// The field table for documentation and tooling: one dict per field, settings last.
py::tuple fieldTable() {
  const Params p;
  py::list rows;
  visitFields(p, [&rows](const FieldInfo& f, const double& v) {
    py::dict d;
    d["name"] = f.name;
    d["default"] = v;
    d["unit"] = f.unit;
    d["symbol"] = f.symbol;
    d["doc"] = f.doc;
    d["constraint"] = constraintText(f.constraint);
    d["index"] = f.index < 0 ? py::object(py::none()) : py::object(py::int_(f.index));
    rows.append(d);
  });
  py::dict fr;
  fr["name"] = "friction";
  fr["default"] = frictionName(p.friction);
  fr["unit"] = "";
  fr["symbol"] = "b(v)";
  fr["doc"] = "friction law: 'none', 'viscous' or 'coulomb_viscous'";
  fr["constraint"] = "one of the three names";
  fr["index"] = py::none();
  rows.append(fr);
  py::dict ac;
  ac["name"] = "actuator";
  ac["default"] = p.actuator;
  ac["unit"] = "";
  ac["symbol"] = "";
  ac["doc"] = "controls are normalised motor signals instead of forces";
  ac["constraint"] = "bool";
  ac["index"] = py::none();
  rows.append(ac);
  return py::tuple(rows);
}

bool sameParams(const Params& a, py::handle b) {
  return py::isinstance<Params>(b) && a == b.cast<const Params&>();
}

std::string fieldDoc(const FieldInfo& f) {
  std::string s = f.doc;
  if (*f.unit) s += std::string(" [") + f.unit + "]";
  return s + ", " + constraintText(f.constraint);
}

[[noreturn]] void frozen(const char* name) {
  throw py::attribute_error(
      std::string("cannot set '") + name +
      "': a Crane's parameters are fixed at construction. Use crane.with_params(" + name +
      "=...) for a changed crane, or p = crane.params.copy() for a mutable Params");
}

}  // namespace

Params paramsFromKwargs(Params p, const py::kwargs& kw) {
  for (auto item : kw) {
    if (!py::isinstance<py::str>(item.first))
      throw py::type_error("parameter names must be str, got " + typeName(item.first));
    setNamed(p, item.first.cast<std::string>(), item.second);
  }
  validateParams(p);
  return p;
}

py::dict toDict(const Params& p) {
  py::dict d;
  visitFields(p, [&d](const FieldInfo& f, const double& v) { d[f.name] = v; });
  d["friction"] = frictionName(p.friction);
  d["actuator"] = p.actuator;
  return d;
}

void exposeParams(py::module_& m) {
  py::class_<Params> params(m, "Params", R"doc(
Physical parameters of the crane (SI units). Params(**overrides) starts from the
laboratory defaults; invalid values raise crane3d.ParameterError (a ValueError) naming
the field, values of the wrong type a TypeError. friction is 'none', 'viscous' or
'coulomb_viscous'; actuator=True makes the controls normalised motor signals (see
docs/model.md). Params.fields() describes every field.)doc");
  params.def(py::init([](const py::kwargs& kw) { return paramsFromKwargs(Params(), kw); }))
      .def_property(
          "friction", [](const Params& p) { return std::string(frictionName(p.friction)); },
          [](Params& p, StrArg v) { p.friction = asFriction(v); },
          "friction law: 'none', 'viscous' or 'coulomb_viscous'")
      .def_property(
          "actuator", [](const Params& p) { return p.actuator; },
          [](Params& p, BoolArg v) { p.actuator = asFlag(v); },
          "controls are normalised motor signals when True (a bool)")
      .def("to_dict", &toDict, "all fields as a dict")
      .def_static(
          "from_dict", [](const py::dict& d) { return paramsFromKwargs(Params(), py::kwargs(d)); },
          py::arg("d"), "Params from a dict such as to_dict() gives")
      .def_static("fields", &fieldTable,
                  "one dict per field: name, default, unit, symbol, doc, constraint, index "
                  "(its column in jacobian_p, or None)")
      .def("__eq__", [](const Params& a, py::object b) { return sameParams(a, b); })
      .def("__ne__", [](const Params& a, py::object b) { return !sameParams(a, b); })
      .def("__repr__",
           [](const Params& p) {
             std::string s = "Params(";
             bool first = true;
             for (auto item : toDict(p)) {
               s += (first ? "" : ", ") + std::string(py::str(item.first)) + "=" +
                    std::string(py::repr(item.second));
               first = false;
             }
             return s + ")";
           })
      .def(
          "copy", [](const Params& p) { return Params(p); }, "a mutable copy")
      .def(py::pickle([](const Params& p) { return toDict(p); },
                      [](const py::dict& d) { return paramsFromKwargs(Params(), py::kwargs(d)); }))
      .def_property_readonly_static(
          "param_names", [](py::object) { return paramNameTuple(); },
          "the identified parameters: the columns of jacobian_p, the keys of dJ_dp");
  // __eq__ without __hash__ leaves the class unhashable, as a mutable value should be.

  py::class_<FrozenParams, Params> frozen_cls(m, "FrozenParams", R"doc(
The parameters of a Crane (Crane.params): a Params whose fields cannot be set, because the
crane would never see the change. crane.with_params(**changes) makes a changed crane;
.copy() gives a mutable Params.)doc");
  frozen_cls
      .def_property(
          "friction", [](const FrozenParams& p) { return std::string(frictionName(p.friction)); },
          [](FrozenParams&, StrArg) { frozen("friction"); },
          "friction law: 'none', 'viscous' or 'coulomb_viscous' (read-only)")
      .def_property(
          "actuator", [](const FrozenParams& p) { return p.actuator; },
          [](FrozenParams&, BoolArg) { frozen("actuator"); },
          "controls are normalised motor signals when True (read-only)")
      .def("__reduce__", [](const FrozenParams& p) {
        // unpickles (and copies) as the mutable Params(**fields): the crane it belonged to
        // is not part of it
        py::object make =
            py::module_::import("functools").attr("partial")(py::type::of<Params>(), **toDict(p));
        return py::make_tuple(make, py::tuple());
      });

  const Params defaults;
  visitFields(defaults, [&](const FieldInfo& f, const double&) {
    const char* name = f.name;
    const FieldInfo info = f;
    params.def_property(
        name, [name](const Params& p) { return p.field(name); },
        [info](Params& p, RealArg v) {
          const double x = asReal(v, info.name);
          checkField(info, x);  // a rejected value leaves the object as it was
          p.setField(info.name, x);
        },
        fieldDoc(f).c_str());
    frozen_cls.def_property(
        name, [name](const FrozenParams& p) { return p.field(name); },
        [name](FrozenParams&, RealArg) { frozen(name); }, (fieldDoc(f) + " (read-only)").c_str());
  });
}

}  // namespace bind
