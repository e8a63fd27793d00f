/* A minimal FMI 2.0 co-simulation host in C: loads an FMU's binary, runs N steps of h,
 * prints the value of one variable after each step. No Python in this program: the FMU
 * needs libpython, which the caller preloads. Usage: host UNZIPDIR MODEL GUID VR N H */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s %d %s] %s\n", name, status, category, message);
}

#define LOAD(T, f) T *f = (T *)dlsym(lib, #f); if (!f) { fprintf(stderr, "no %s\n", #f); return 2; }

int main(int argc, char **argv) {
    if (argc != 7) { fprintf(stderr, "usage: host UNZIPDIR MODEL GUID VR N H\n"); return 2; }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[4]);
    int n = atoi(argv[5]);
    double h = atof(argv[6]);
    char path[4096], uri[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2DoStepTYPE, fmi2DoStep)
    LOAD(fmi2GetRealTYPE, fmi2GetReal)
    LOAD(fmi2TerminateTYPE, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("c_host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 1; }
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning) return 1;
    if (fmi2EnterInitializationMode(c) > fmi2Warning || fmi2ExitInitializationMode(c) > fmi2Warning) return 1;
    for (int k = 0; k < n; k++) {
        fmi2Real v;
        if (fmi2DoStep(c, k * h, h, fmi2True) > fmi2Warning) { fprintf(stderr, "doStep failed at %d\n", k); return 1; }
        if (fmi2GetReal(c, &vr, 1, &v) > fmi2Warning) return 1;
        printf("%.17g\n", v);
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
