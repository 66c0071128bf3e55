/*
 * flexswim: the FMI 3.0 front of the Swimmer FMU, between the host and pythonfmu3's wrapper.
 *
 * The FMI 3.0 counterpart of status_shim.c (read its header first): pythonfmu3 0.3's C++ wrapper
 * turns every Python exception into fmi3Fatal, and filters the slave's messages, errors included,
 * by the categories the host named in fmi3SetDebugLogging. This library is the FMU's binary: it
 * loads pythonfmu3's wrapper from the same folder (NAME.pythonfmu.so beside NAME.so), forwards the
 * FMI 3.0 functions to it, and
 *   - returns fmi3Error, not fmi3Fatal, from a call in which the slave logged an error (a refusal
 *     or a reported internal error of this instance, which stays usable); the wrapper's generic
 *     "Fatal py exception" line of that call is then left out, the slave's message has the reason;
 *   - asks the wrapper for every message and passes those of status warning and above to the host
 *     whatever its debug-logging setting; status ok messages follow the host's setting and
 *     categories (fmi3SetDebugLogging), as the standard asks;
 *   - answers itself, with fmi3Error and a logged reason, the functions pythonfmu3 implements by
 *     throwing a C++ exception through its C interface (which would terminate the host process),
 *     and fmi3InstantiateScheduledExecution (NULL: the FMU is co-simulation only).
 * A fatal status with no error logged by the slave (the wrapper itself failed) stays fmi3Fatal.
 *
 * The exit-time defect (pythonfmu issue 229) is pythonfmu3's too: its global shared_ptr to the
 * interpreter state is destroyed by a static destructor at exit, then reset again by its library
 * destructor (finalizePythonInterpreter), reading freed memory. As in status_shim.c, this library
 * pins itself and registers an exit handler after loading the wrapper, so the handler runs first:
 * it calls finalizePythonInterpreter, which empties the shared_ptr before the two later releases.
 *
 * The forwarding functions are generated from the FMI 3.0 standard's header (fmi3FunctionTypes.h,
 * the copy pythonfmu3 ships) by status_shim3.py, into status_shim3_forwards.inc, included at the
 * end; each is declared with the header's function type, so the compiler checks its signature.
 * Built by flexswim.fmu.fmi.build with the machine's C compiler (cc, or $CC).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define EXPORT __attribute__((visibility("default")))

/* One instance: the wrapper's, the host's callbacks and logging settings. */
typedef struct {
    fmi3Instance inner;
    fmi3InstanceEnvironment host_environment;
    fmi3LogMessageCallback host_log;
    fmi3IntermediateUpdateCallback host_intermediate_update;
    int host_logging;     /* the host's loggingOn */
    size_t n_categories;  /* the host's categories for status ok messages; 0 = all */
    char** categories;
    int error_logged;     /* the slave logged an error during the current call */
} Front;

static struct {
    void* handle;
    void (*release_python_state)(void);
    fmi3InstantiateCoSimulationTYPE* instantiate_co_simulation;
    fmi3InstantiateModelExchangeTYPE* instantiate_model_exchange;
    fmi3FreeInstanceTYPE* free_instance;
    fmi3SetDebugLoggingTYPE* set_debug_logging;
    char error[4400];
} wrapper;
static pthread_once_t wrapper_once = PTHREAD_ONCE_INIT;

static void lookup_forwarded(void* handle); /* generated: status_shim3_forwards.inc */

static void release_python_state_first(void) { wrapper.release_python_state(); }

static void load_wrapper(void) {
    Dl_info self;
    if (!dladdr((void*)&load_wrapper, &self) || !self.dli_fname) {
        snprintf(wrapper.error, sizeof wrapper.error, "cannot locate the FMU binary");
        return;
    }
    /* NAME.so -> NAME.pythonfmu.so, in the same folder */
    size_t n = strlen(self.dli_fname);
    if (n < 3 || strcmp(self.dli_fname + n - 3, ".so") != 0 || n + 16 > 4096) {
        snprintf(wrapper.error, sizeof wrapper.error, "unexpected FMU binary name %s", self.dli_fname);
        return;
    }
    char path[4096];
    memcpy(path, self.dli_fname, n - 3);
    strcpy(path + n - 3, ".pythonfmu.so");
    /* RTLD_LOCAL: the wrapper's fmi3 symbols stay private to this library. */
    void* handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        snprintf(wrapper.error, sizeof wrapper.error, "cannot load %s: %s", path, dlerror());
        return;
    }
    wrapper.instantiate_co_simulation = (fmi3InstantiateCoSimulationTYPE*)dlsym(handle, "fmi3InstantiateCoSimulation");
    wrapper.instantiate_model_exchange = (fmi3InstantiateModelExchangeTYPE*)dlsym(handle, "fmi3InstantiateModelExchange");
    wrapper.free_instance = (fmi3FreeInstanceTYPE*)dlsym(handle, "fmi3FreeInstance");
    wrapper.set_debug_logging = (fmi3SetDebugLoggingTYPE*)dlsym(handle, "fmi3SetDebugLogging");
    if (!wrapper.instantiate_co_simulation || !wrapper.free_instance || !wrapper.set_debug_logging) {
        snprintf(wrapper.error, sizeof wrapper.error, "%s lacks an FMI 3.0 co-simulation function", path);
        return;
    }
    lookup_forwarded(handle);
    wrapper.handle = handle;
    /* The exit-time mend (see the top): pin this library, then register the handler. */
    wrapper.release_python_state = (void (*)(void))dlsym(handle, "finalizePythonInterpreter");
    if (wrapper.release_python_state && dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE))
        atexit(release_python_state_first);
}

static int wanted(const Front* f, fmi3Status status, fmi3String category) {
    if (status >= fmi3Warning) return 1;
    if (!f->host_logging) return 0;
    if (f->n_categories == 0) return 1;
    for (size_t i = 0; i < f->n_categories; i++)
        if (category && strcmp(f->categories[i], category) == 0) return 1;
    return 0;
}

static void front_log(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category,
                      fmi3String message) {
    Front* f = (Front*)environment;
    if (status == fmi3Error) f->error_logged = 1;
    if (status == fmi3Fatal && f->error_logged) return; /* the slave's own message has the reason */
    if (f->host_log && wanted(f, status, category))
        f->host_log(f->host_environment, status, category, message);
}

static void front_intermediate_update(fmi3InstanceEnvironment environment, fmi3Float64 time,
                                      fmi3Boolean setRequested, fmi3Boolean getAllowed,
                                      fmi3Boolean stepFinished, fmi3Boolean canReturnEarly,
                                      fmi3Boolean* earlyReturnRequested, fmi3Float64* earlyReturnTime) {
    Front* f = (Front*)environment;
    if (f->host_intermediate_update)
        f->host_intermediate_update(f->host_environment, time, setRequested, getAllowed, stepFinished,
                                    canReturnEarly, earlyReturnRequested, earlyReturnTime);
}

static void set_categories(Front* f, size_t n, const fmi3String categories[]) {
    for (size_t i = 0; i < f->n_categories; i++) free(f->categories[i]);
    free(f->categories);
    f->categories = NULL;
    f->n_categories = 0;
    if (n == 0 || !categories) return;
    f->categories = calloc(n, sizeof(char*));
    if (!f->categories) return;
    for (size_t i = 0; i < n; i++)
        if (categories[i] && (f->categories[f->n_categories] = strdup(categories[i]))) f->n_categories++;
}

static fmi3Status settle(Front* f, fmi3Status status) {
    if (status == fmi3Fatal && f->error_logged) status = fmi3Error;
    f->error_logged = 0;
    return status;
}

/* A call this library answers itself: fmi3Error with the reason logged (status error). */
static fmi3Status refuse(Front* f, const char* function) {
    char message[256];
    snprintf(message, sizeof message,
             "%s is not supported by this FMU (pythonfmu3 implements it by throwing a C++ exception "
             "through its C interface, which would terminate the host)", function);
    if (f->host_log) f->host_log(f->host_environment, fmi3Error, "logStatusError", message);
    f->error_logged = 0;
    return fmi3Error;
}

/* A new Front for the host's environment and logger; NULL if out of memory or no wrapper. */
static Front* new_front(fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
                        fmi3Boolean loggingOn) {
    pthread_once(&wrapper_once, load_wrapper);
    if (!wrapper.handle) {
        if (logMessage) logMessage(environment, fmi3Fatal, "logStatusFatal", wrapper.error);
        return NULL;
    }
    Front* f = calloc(1, sizeof(Front));
    if (!f) return NULL;
    f->host_environment = environment;
    f->host_log = logMessage;
    f->host_logging = loggingOn;
    return f;
}

EXPORT const char* fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3IntermediateUpdateCallback intermediateUpdate) {
    Front* f = new_front(instanceEnvironment, logMessage, loggingOn);
    if (!f) return NULL;
    f->host_intermediate_update = intermediateUpdate;
    /* the wrapper logs everything (loggingOn); this library filters */
    f->inner = wrapper.instantiate_co_simulation(
        instanceName, instantiationToken, resourcePath, visible, fmi3True, eventModeUsed, earlyReturnAllowed,
        requiredIntermediateVariables, nRequiredIntermediateVariables, f, front_log,
        intermediateUpdate ? front_intermediate_update : NULL);
    if (!f->inner) {
        free(f);
        return NULL;
    }
    return f;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                 fmi3String resourcePath, fmi3Boolean visible,
                                                 fmi3Boolean loggingOn,
                                                 fmi3InstanceEnvironment instanceEnvironment,
                                                 fmi3LogMessageCallback logMessage) {
    Front* f = new_front(instanceEnvironment, logMessage, loggingOn);
    if (!f) return NULL;
    if (!wrapper.instantiate_model_exchange) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no model exchange in this FMU");
        free(f);
        return NULL;
    }
    f->inner = wrapper.instantiate_model_exchange(instanceName, instantiationToken, resourcePath, visible,
                                                  fmi3True, f, front_log);
    if (!f->inner) {
        free(f);
        return NULL;
    }
    return f;
}

EXPORT fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "scheduled execution is not supported: this FMU is co-simulation only");
    return NULL;
}

EXPORT void fmi3FreeInstance(fmi3Instance instance) {
    Front* f = (Front*)instance;
    if (!f) return;
    wrapper.free_instance(f->inner);
    set_categories(f, 0, NULL);
    free(f);
}

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                      const fmi3String categories[]) {
    Front* f = (Front*)instance;
    if (!f) return fmi3Error;
    f->host_logging = loggingOn;
    set_categories(f, nCategories, categories);
    f->error_logged = 0;
    /* the wrapper keeps logging everything, in every category; this library filters */
    return settle(f, wrapper.set_debug_logging(f->inner, fmi3True, 0, NULL));
}

#include "status_shim3_forwards.inc"
