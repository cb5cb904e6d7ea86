/* adcosim's FMI 2.0 co-simulation layer (the shape of the Reference FMUs' fmi2Functions.c):
 * each fmi2* function checks its arguments and the instance's mode against the table below,
 * calls the instance core (adcosim_runtime.c) and sets the next mode. An illegal call returns
 * fmi2Error with one log line naming the call and the mode, and changes nothing. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "adcosim_model.h"

/* which call is legal in which mode (FMI 2.0, co-simulation; reading values before
   initialization is allowed, as in the Python build) */
#define ANY ADC_MODE_ANY
#define M_SETUP ADC_MODE_INSTANTIATED
#define M_ENTER_INIT ADC_MODE_INSTANTIATED
#define M_EXIT_INIT ADC_MODE_INITIALIZATION
#define M_TERMINATE ADC_MODE_STEP
#define M_GET (ADC_MODE_INSTANTIATED | ADC_MODE_INITIALIZATION | ADC_MODE_STEP | ADC_MODE_TERMINATED | ADC_MODE_ERROR)
#define M_SET (ADC_MODE_INSTANTIATED | ADC_MODE_INITIALIZATION | ADC_MODE_STEP)
#define M_DO_STEP ADC_MODE_STEP
#define M_STATUS (ADC_MODE_STEP | ADC_MODE_TERMINATED)

static fmi2Status adc2_status(int status) {
    return status == ADC_OK ? fmi2OK : status == ADC_DISCARD ? fmi2Discard : fmi2Error;
}

/* the instance if the call is legal in its mode, else NULL (logged) */
static Instance *adc2_enter(fmi2Component c, int modes, const char *call) {
    Instance *m = c;
    if (m != NULL && (m->mode & modes)) return m;  /* the legal call, without a call */
    if (m != NULL) adc_allowed(m, modes, call);
    return NULL;
}

/* the host's logger: FMI 2.0 messages are formats, so '%' is doubled */
static void adc2_logger(void *env, const char *instance, int status, const char *category, const char *message) {
    const fmi2CallbackFunctions *cb = env;
    char escaped[4096];
    size_t i = 0;
    if (cb->logger == NULL) return;
    for (; *message && i + 2 < sizeof escaped; message++) {
        if (*message == '%') escaped[i++] = '%';
        escaped[i++] = *message;
    }
    escaped[i] = 0;
    cb->logger(cb->componentEnvironment, instance, adc2_status(status), category, escaped);
}


const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *m;
    fmi2CallbackFunctions *cb;
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL) return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger) functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "this FMU is co-simulation only");
        return NULL;
    }
    cb = malloc(sizeof *cb);  /* the callbacks live as long as the instance (its log_env) */
    if (cb == NULL) return NULL;
    *cb = *functions;
    m = adc_new(instanceName, fmuGUID, adc2_logger, cb, loggingOn);
    if (m == NULL) free(cb);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    void *cb = NULL;
    if (adc_free(c, &cb)) free(cb);  /* an instance freed already is not touched */
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    Instance *m = adc2_enter(c, ANY, "fmi2SetDebugLogging");
    (void)n; (void)categories;
    if (m == NULL) return fmi2Error;
    m->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *m = adc2_enter(c, M_SETUP, "fmi2SetupExperiment");
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (m == NULL) return fmi2Error;
    if (!isfinite(startTime))
        return adc2_status(adc_fail(m, ADC_ERROR, "fmi2SetupExperiment: startTime = %.17g is not finite", startTime));
    adc_setup(m, startTime);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *m = adc2_enter(c, M_ENTER_INIT, "fmi2EnterInitializationMode");
    if (m == NULL) return fmi2Error;
    m->mode = ADC_MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *m = adc2_enter(c, M_EXIT_INIT, "fmi2ExitInitializationMode");
    int status;
    if (m == NULL) return fmi2Error;
    status = adc_exit_initialization(m);
    m->mode = status == ADC_OK ? ADC_MODE_STEP : ADC_MODE_ERROR;
    return adc2_status(status);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *m = adc2_enter(c, M_TERMINATE, "fmi2Terminate");
    if (m == NULL) return fmi2Error;
    m->mode = ADC_MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *m = adc2_enter(c, ANY, "fmi2Reset");
    if (m == NULL) return fmi2Error;
    return adc2_status(adc_reset(m));
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *m = adc2_enter(c, M_GET, "fmi2GetReal");
    return m == NULL ? fmi2Error : adc2_status(adc_get_real(m, vr, nvr, value, 0));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *m = adc2_enter(c, M_SET, "fmi2SetReal");
    return m == NULL ? fmi2Error : adc2_status(adc_set_real(m, vr, nvr, value, 0));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Instance *m = adc2_enter(c, M_GET, "fmi2GetInteger");
    return m == NULL ? fmi2Error : adc2_status(adc_get_int(m, vr, nvr, value, 0));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *m = adc2_enter(c, M_SET, "fmi2SetInteger");
    return m == NULL ? fmi2Error : adc2_status(adc_set_int(m, vr, nvr, value, 0));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Instance *m = adc2_enter(c, M_GET, "fmi2GetBoolean");
    (void)value;
    return m == NULL ? fmi2Error : adc2_status(adc_no_variables(m, vr, nvr, "fmi2GetBoolean"));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *m = adc2_enter(c, M_SET, "fmi2SetBoolean");
    (void)value;
    return m == NULL ? fmi2Error : adc2_status(adc_no_variables(m, vr, nvr, "fmi2SetBoolean"));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Instance *m = adc2_enter(c, M_GET, "fmi2GetString");
    return m == NULL ? fmi2Error : adc2_status(adc_get_string(m, vr, nvr, value, 0));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Instance *m = adc2_enter(c, M_SET, "fmi2SetString");
    return m == NULL ? fmi2Error : adc2_status(adc_set_string(m, vr, nvr, value, 0));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *m = adc2_enter(c, M_DO_STEP, "fmi2DoStep");
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL) return fmi2Error;
    status = adc_do_step(m, currentCommunicationPoint, communicationStepSize);
    if (status == ADC_ERROR) m->mode = ADC_MODE_ERROR;
    return adc2_status(status);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *m = c;
    if (m != NULL) adc_fail(m, ADC_ERROR, "fmi2CancelStep is not allowed: fmi2DoStep returns only when done");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *m = adc2_enter(c, M_STATUS, "fmi2GetStatus");
    (void)s;
    if (m == NULL || adc_null(m, value, "value", "fmi2GetStatus")) return fmi2Error;
    *value = fmi2OK;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *m = adc2_enter(c, M_STATUS, "fmi2GetRealStatus");
    if (m == NULL || adc_null(m, value, "value", "fmi2GetRealStatus")) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = adc_time(m); return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *m = adc2_enter(c, M_STATUS, "fmi2GetIntegerStatus");
    (void)s; (void)value;
    return m == NULL ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *m = adc2_enter(c, M_STATUS, "fmi2GetBooleanStatus");
    if (m == NULL || adc_null(m, value, "value", "fmi2GetBooleanStatus")) return fmi2Error;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Instance *m = adc2_enter(c, M_STATUS, "fmi2GetStringStatus");
    (void)s; (void)value;
    return m == NULL ? fmi2Error : fmi2Discard;
}

static fmi2Status adc2_unsupported(fmi2Component c, const char *what) {
    if (c != NULL) adc_fail(c, ADC_ERROR, "%s is not supported by %s", what, ADC_MODEL_IDENTIFIER);
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return adc2_unsupported(c, "fmi2SetRealInputDerivatives (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return adc2_unsupported(c, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder = 0)");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return adc2_unsupported(c, "fmi2GetDirectionalDerivative");
}

/* FMU states: the core's, in every mode */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *m = adc2_enter(c, ANY, "fmi2GetFMUstate");
    void *s;
    if (m == NULL || adc_null(m, state, "FMUstate", "fmi2GetFMUstate")) return fmi2Error;
    if ((s = adc_state_get(m, *state)) == NULL) return fmi2Error;
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Instance *m = adc2_enter(c, ANY, "fmi2SetFMUstate");
    return m == NULL ? fmi2Error : adc2_status(adc_state_set(m, state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *m = adc2_enter(c, ANY, "fmi2FreeFMUstate");
    int status;
    if (m == NULL || adc_null(m, state, "FMUstate", "fmi2FreeFMUstate")) return fmi2Error;
    if ((status = adc_state_free(m, *state)) == ADC_OK) *state = NULL;
    return adc2_status(status);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    Instance *m = adc2_enter(c, ANY, "fmi2SerializedFMUstateSize");
    return m == NULL ? fmi2Error : adc2_status(adc_state_size(m, state, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[], size_t size) {
    Instance *m = adc2_enter(c, ANY, "fmi2SerializeFMUstate");
    return m == NULL ? fmi2Error : adc2_status(adc_state_serialize(m, state, (unsigned char *)serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state) {
    Instance *m = adc2_enter(c, ANY, "fmi2DeSerializeFMUstate");
    void *s;
    if (m == NULL || adc_null(m, state, "FMUstate", "fmi2DeSerializeFMUstate")) return fmi2Error;
    if ((s = adc_state_deserialize(m, (const unsigned char *)serializedState, size)) == NULL) return fmi2Error;
    if (adc_is_state(*state)) adc_state_free(m, *state);
    *state = s;
    return fmi2OK;
}
