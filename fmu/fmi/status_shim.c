/*
 * flexswim: the FMI 2.0 front of the Swimmer FMU, between the host and pythonfmu's wrapper.
 *
 * pythonfmu 0.7's C wrapper turns every Python exception into fmi2Fatal ("all instances
 * irreparably corrupted"), and sends even error messages to the host's logger only when the host
 * turned debug logging on. The slave refuses bad parameters and inputs by raising, after logging
 * the reason at status error, and keeps its instance intact (swimmer_core.guard_entry). This
 * library is the FMU's binary: it loads pythonfmu's wrapper from the same folder
 * (NAME.pythonfmu.so beside NAME.so), forwards every FMI 2.0 function to it, and
 *   - returns fmi2Error, not fmi2Fatal, from a call in which the slave logged an error (a refusal
 *     or a reported internal error of this instance); the wrapper's generic "Fatal py exception"
 *     line of that call is then left out, since the slave's own message carries the reason;
 *   - always asks the wrapper for its log, and passes messages of status warning and above to the
 *     host whatever its debug-logging setting; status ok messages follow the host's setting and
 *     categories (fmi2SetDebugLogging), as the standard asks.
 * A fatal status with no error logged by the slave (the wrapper itself failed) stays fmi2Fatal.
 *
 * It also mends an exit-time defect of the wrapper (pythonfmu issue 229): the wrapper's global
 * shared_ptr to its interpreter state is destroyed by a static destructor at exit, and then its
 * library destructor (finalizePythonInterpreter) resets the same shared_ptr, releasing freed
 * memory a second time; glibc then may abort ("corrupted double-linked list") after the host's
 * work is done. This library registers an exit handler after loading the wrapper, so it runs
 * before the wrapper's static destructors: it calls finalizePythonInterpreter first, which empties
 * the shared_ptr; the two later releases then find it empty. This library pins itself (it is
 * never unloaded), so the handler runs at exit only, never at a host's dlclose.
 * Built by flexswim.fmu.fmi.build with the machine's C compiler (cc, or $CC).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* FMI 2.0 types, as the standard's headers define them for the default platform. */
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void*);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* One instance: the wrapper's component, the host's callbacks and the ones given to the wrapper. */
typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    int host_logging;     /* the host's loggingOn */
    size_t n_categories;  /* the host's categories for status ok messages; 0 = all */
    char** categories;
    int error_logged;     /* the slave logged an error during the current call */
} Shim;

/* The wrapper's functions, looked up once. */
#define FMI2_FUNCTIONS(X) \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetDebugLogging) X(fmi2SetupExperiment) \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) \
    X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative) \
    X(fmi2SetRealInputDerivatives) X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) \
    X(fmi2GetStatus) X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) \
    X(fmi2GetStringStatus)

static struct {
    void* handle;
    void (*release_python_state)(void);
    char error[4400];
#define SLOT(name) void* name;
    FMI2_FUNCTIONS(SLOT)
#undef SLOT
} wrapper;
static pthread_once_t wrapper_once = PTHREAD_ONCE_INIT;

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
    /* RTLD_LOCAL: the wrapper's fmi2 symbols stay private to this library. */
    wrapper.handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!wrapper.handle) {
        snprintf(wrapper.error, sizeof wrapper.error, "cannot load %s: %s", path, dlerror());
        return;
    }
#define LOOKUP(name)                                                                               \
    wrapper.name = dlsym(wrapper.handle, #name);                                                   \
    if (!wrapper.name) {                                                                           \
        snprintf(wrapper.error, sizeof wrapper.error, "%s has no %s", path, #name);                \
        wrapper.handle = NULL;                                                                     \
        return;                                                                                    \
    }
    FMI2_FUNCTIONS(LOOKUP)
#undef LOOKUP
    /* The exit-time mend (see the top): pin this library, then register the handler. */
    wrapper.release_python_state = (void (*)(void))dlsym(wrapper.handle, "finalizePythonInterpreter");
    if (wrapper.release_python_state && dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE))
        atexit(release_python_state_first);
}

static int wanted(const Shim* s, fmi2Status status, fmi2String category) {
    if (status >= fmi2Warning) return 1;
    if (!s->host_logging) return 0;
    if (s->n_categories == 0) return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (category && strcmp(s->categories[i], category) == 0) return 1;
    return 0;
}

/* The wrapper passes each message as the format, with no arguments: it is forwarded as it came. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Shim* s = (Shim*)env;
    if (status == fmi2Error) s->error_logged = 1;
    if (status == fmi2Fatal && s->error_logged) return; /* the slave's own message has the reason */
    if (s->host.logger && wanted(s, status, category))
        s->host.logger(s->host.componentEnvironment, name, status, category, message);
}

static void shim_step_finished(fmi2ComponentEnvironment env, fmi2Status status) {
    Shim* s = (Shim*)env;
    if (s->host.stepFinished) s->host.stepFinished(s->host.componentEnvironment, status);
}

static void set_categories(Shim* s, size_t n, const fmi2String categories[]) {
    for (size_t i = 0; i < s->n_categories; i++) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
    if (n == 0 || !categories) return;
    s->categories = calloc(n, sizeof(char*));
    if (!s->categories) return;
    for (size_t i = 0; i < n; i++)
        if (categories[i] && (s->categories[s->n_categories] = strdup(categories[i]))) s->n_categories++;
}

static fmi2Status settle(Shim* s, fmi2Status status) {
    if (status == fmi2Fatal && s->error_logged) status = fmi2Error;
    s->error_logged = 0;
    return status;
}

EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    pthread_once(&wrapper_once, load_wrapper);
    if (!functions) return NULL;
    if (!wrapper.handle) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal, "logStatusFatal",
                              wrapper.error);
        return NULL;
    }
    Shim* s = calloc(1, sizeof(Shim));
    if (!s) return NULL;
    s->host = *functions;
    s->mine = *functions;
    s->mine.logger = shim_logger;
    s->mine.stepFinished = functions->stepFinished ? shim_step_finished : NULL;
    s->mine.componentEnvironment = s;
    s->host_logging = loggingOn;
    typedef fmi2Component (*instantiate_t)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                           const fmi2CallbackFunctions*, fmi2Boolean, fmi2Boolean);
    s->inner = ((instantiate_t)wrapper.fmi2Instantiate)(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                                        &s->mine, visible, 1);
    if (!s->inner) {
        free(s);
        return NULL;
    }
    return s;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Shim* s = (Shim*)c;
    if (!s) return;
    ((void (*)(fmi2Component))wrapper.fmi2FreeInstance)(s->inner);
    set_categories(s, 0, NULL);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[]) {
    Shim* s = (Shim*)c;
    if (!s) return fmi2Error;
    s->host_logging = loggingOn;
    set_categories(s, nCategories, categories);
    /* the wrapper keeps logging everything; this library filters */
    fmi2Status status = ((fmi2Status(*)(fmi2Component, fmi2Boolean, size_t, const fmi2String*))
                             wrapper.fmi2SetDebugLogging)(s->inner, 1, 0, NULL);
    return settle(s, status);
}

/* A forwarded call: the instance's wrapper component in place of the shim, the status settled. */
#define FORWARD(name, PARAMS, TYPES, ARGS)                                                          \
    EXPORT fmi2Status name PARAMS {                                                                \
        Shim* s = (Shim*)c;                                                                        \
        if (!s) return fmi2Error;                                                                  \
        s->error_logged = 0;                                                                       \
        return settle(s, ((fmi2Status(*) TYPES)wrapper.name) ARGS);                                \
    }

FORWARD(fmi2SetupExperiment,
        (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
         fmi2Boolean stopTimeDefined, fmi2Real stopTime),
        (fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real),
        (s->inner, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (fmi2Component), (s->inner))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (fmi2Component), (s->inner))
FORWARD(fmi2Terminate, (fmi2Component c), (fmi2Component), (s->inner))
FORWARD(fmi2Reset, (fmi2Component c), (fmi2Component), (s->inner))
FORWARD(fmi2CancelStep, (fmi2Component c), (fmi2Component), (s->inner))

#define GETSET(get, set, T)                                                                        \
    FORWARD(get, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]),          \
            (fmi2Component, const fmi2ValueReference*, size_t, T*), (s->inner, vr, nvr, value))    \
    FORWARD(set, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const T value[]),    \
            (fmi2Component, const fmi2ValueReference*, size_t, const T*), (s->inner, vr, nvr, value))
GETSET(fmi2GetReal, fmi2SetReal, fmi2Real)
GETSET(fmi2GetInteger, fmi2SetInteger, fmi2Integer)
GETSET(fmi2GetBoolean, fmi2SetBoolean, fmi2Boolean)
GETSET(fmi2GetString, fmi2SetString, fmi2String)

FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate* state), (fmi2Component, fmi2FMUstate*),
        (s->inner, state))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate state), (fmi2Component, fmi2FMUstate),
        (s->inner, state))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* state), (fmi2Component, fmi2FMUstate*),
        (s->inner, state))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate state, size_t* size),
        (fmi2Component, fmi2FMUstate, size_t*), (s->inner, state, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size),
        (fmi2Component, fmi2FMUstate, fmi2Byte*, size_t), (s->inner, state, bytes, size))
FORWARD(fmi2DeSerializeFMUstate,
        (fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state),
        (fmi2Component, const fmi2Byte*, size_t, fmi2FMUstate*), (s->inner, bytes, size, state))
FORWARD(fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference vUnknown[], size_t nUnknown,
         const fmi2ValueReference vKnown[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]),
        (fmi2Component, const fmi2ValueReference*, size_t, const fmi2ValueReference*, size_t,
         const fmi2Real*, fmi2Real*),
        (s->inner, vUnknown, nUnknown, vKnown, nKnown, dvKnown, dvUnknown))
FORWARD(fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         const fmi2Real value[]),
        (fmi2Component, const fmi2ValueReference*, size_t, const fmi2Integer*, const fmi2Real*),
        (s->inner, vr, nvr, order, value))
FORWARD(fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[],
         fmi2Real value[]),
        (fmi2Component, const fmi2ValueReference*, size_t, const fmi2Integer*, fmi2Real*),
        (s->inner, vr, nvr, order, value))
FORWARD(fmi2DoStep,
        (fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
         fmi2Boolean noSetFMUStatePriorToCurrentPoint),
        (fmi2Component, fmi2Real, fmi2Real, fmi2Boolean),
        (s->inner, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Status* value),
        (fmi2Component, fmi2StatusKind, fmi2Status*), (s->inner, kind, value))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Real* value),
        (fmi2Component, fmi2StatusKind, fmi2Real*), (s->inner, kind, value))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Integer* value),
        (fmi2Component, fmi2StatusKind, fmi2Integer*), (s->inner, kind, value))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2Boolean* value),
        (fmi2Component, fmi2StatusKind, fmi2Boolean*), (s->inner, kind, value))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind kind, fmi2String* value),
        (fmi2Component, fmi2StatusKind, fmi2String*), (s->inner, kind, value))
