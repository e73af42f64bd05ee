// crane3d._core: C++ exceptions as the crane3d.errors classes, with their data as
// attributes.
#include "common.hpp"

namespace bind {

namespace {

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

}  // namespace

void exposeErrors(py::module_&) {
  py::register_exception_translator(&translate);
}

}  // namespace bind
