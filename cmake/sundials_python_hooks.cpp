// crane3d: for a SUNDIALS 7 built for its Python module (SUNDIALS_ENABLE_PYTHON, as in the
// sundials4py wheel) and linked statically. Its C objects keep a "python" pointer each
// (context, logger, CVODES memory, linear and nonlinear solvers, ...) and hand it, when they
// are freed, to functions that the Python module defines, so the libraries alone leave these
// symbols undefined. Outside that module nothing ever sets the pointers, they are null, and
// there is nothing to free: these definitions do nothing. cmake/crane3dSundials.cmake adds
// this file to the programs that link crane3d::cvodes, only for such a SUNDIALS.
extern "C" {
void SUNContextFunctionTable_Destroy(void*) {}
void SUNLoggerFunctionTable_Destroy(void*) {}
void SUNLinearSolverFunctionTable_Destroy(void*) {}
void SUNNonlinearSolverFunctionTable_Destroy(void*) {}
void SUNDomEigEstimatorFunctionTable_Destroy(void*) {}
void SUNStepperFunctionTable_Destroy(void*) {}
void cvode_user_supplied_fn_table_destroy(void*) {}
}
