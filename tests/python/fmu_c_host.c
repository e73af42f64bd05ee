/* A minimal FMI 2.0 Co-Simulation host in plain C, as an FMI tool loads an FMU: dlopen,
 * the fmi2* symbols, a printf-style logger. Used by test_fmu.py.
 *
 *   fmu_c_host LIBRARY GUID < controls
 *
 * stdin: "N h" then N lines "u_x u_y"; stdout: N + 1 lines of the 8 states (%.17g) after
 * each step, then the log lines of a second instance given m_load = -1 ("LOG status
 * category message") and its status ("STATUS s"). Exit code 0 unless the host itself
 * failed. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
  char buf[4096];
  va_list ap;
  (void)env;
  (void)name;
  va_start(ap, message);
  vsnprintf(buf, sizeof buf, message, ap);
  va_end(ap);
  printf("LOG %d %s %s\n", (int)status, category, buf);
}

#define LOAD(name)                                   \
  name##TYPE* name = (name##TYPE*)dlsym(lib, #name); \
  if (!name) {                                       \
    fprintf(stderr, "missing symbol %s\n", #name);   \
    return 2;                                        \
  }

int main(int argc, char** argv) {
  if (argc != 3) return 2;
  void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!lib) {
    fprintf(stderr, "%s\n", dlerror());
    return 2;
  }
  LOAD(fmi2Instantiate)
  LOAD(fmi2SetupExperiment)
  LOAD(fmi2EnterInitializationMode)
  LOAD(fmi2ExitInitializationMode)
  LOAD(fmi2SetReal)
  LOAD(fmi2GetReal)
  LOAD(fmi2DoStep)
  LOAD(fmi2Terminate)
  LOAD(fmi2FreeInstance)
  fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

  int n = 0;
  double h = 0;
  if (scanf("%d %lf", &n, &h) != 2 || n < 1) return 2;
  fmi2Component c =
      fmi2Instantiate("host", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
  if (!c) return 2;
  const fmi2ValueReference vx[8] = {0, 1, 2, 3, 4, 5, 6, 7}, vu[2] = {16, 17};
  fmi2Real x[8], u[2];
  if (fmi2SetupExperiment(c, fmi2True, 1e-8, 0.0, fmi2False, 0.0) != fmi2OK ||
      fmi2EnterInitializationMode(c) != fmi2OK || fmi2ExitInitializationMode(c) != fmi2OK)
    return 2;
  for (int k = 0; k <= n; ++k) {
    if (fmi2GetReal(c, vx, 8, x) != fmi2OK) return 2;
    for (int i = 0; i < 8; ++i) printf("%.17g%c", x[i], i < 7 ? ' ' : '\n');
    if (k == n) break;
    if (scanf("%lf %lf", &u[0], &u[1]) != 2) return 2;
    if (fmi2SetReal(c, vu, 2, u) != fmi2OK || fmi2DoStep(c, k * h, h, fmi2True) != fmi2OK) return 2;
  }
  fmi2Terminate(c);
  fmi2FreeInstance(c);

  fmi2Component bad =
      fmi2Instantiate("bad", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
  if (!bad) return 2;
  const fmi2ValueReference vm[1] = {22}; /* m_load */
  const fmi2Real minus_one[1] = {-1.0};
  printf("STATUS %d\n", (int)fmi2SetReal(bad, vm, 1, minus_one));
  fmi2FreeInstance(bad);
  dlclose(lib);
  return 0;
}
