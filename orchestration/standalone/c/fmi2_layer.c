/* adcosim's FMI 2.0 co-simulation layer (the shape of the Reference FMUs' fmi2Functions.c): a
 * thin mapping of each fmi2* function onto the version-free core (adcosim_runtime.c,
 * adcosim_model.h), which checks the instance's mode and the arguments, does the work and moves
 * the mode on; here are only FMI 2.0's types, statuses, logger and the calls FMI 3.0 has not.
 * An illegal call returns fmi2Error with one log line naming the call and the mode, and changes
 * nothing. */
#include "fmi2Functions.h"
#include "adcosim_model.h"

/* the calls only FMI 2.0 has: fmi2Get*Status, legal in step mode and when terminated */
#define M_STATUS (ADC_MODE_STEP | ADC_MODE_TERMINATED)

/* ADC_OK, ADC_DISCARD, ADC_ERROR as fmi2Status */
static fmi2Status adc2_status(int status) {
    return status == ADC_OK ? fmi2OK : status == ADC_DISCARD ? fmi2Discard : fmi2Error;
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

/* the host's callbacks are copied into the instance (its logger's env) */
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL) return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger) functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "this FMU is co-simulation only");
        return NULL;
    }
    return adc_new(instanceName, fmuGUID, adc2_logger, functions, sizeof *functions, loggingOn);
}

void fmi2FreeInstance(fmi2Component c) { adc_free(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    (void)n; (void)categories;
    return adc2_status(adc_set_logging(c, loggingOn, "fmi2SetDebugLogging"));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return adc2_status(adc_setup(c, startTime, 0, "fmi2SetupExperiment"));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return adc2_status(adc_move(c, ADC_MODE_INSTANTIATED, ADC_MODE_INITIALIZATION, "fmi2EnterInitializationMode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return adc2_status(adc_exit_initialization(c, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    return adc2_status(adc_move(c, ADC_MODE_STEP, ADC_MODE_TERMINATED, "fmi2Terminate"));
}

fmi2Status fmi2Reset(fmi2Component c) { return adc2_status(adc_reset(c, "fmi2Reset")); }

/* fmi2Get<NAME> and fmi2Set<NAME> of C type TYPE: the core's adc_values of type tag TAG (0: a type
   the model has no variable of) */
#define ADC2_VALUES(NAME, TYPE, TAG)                                                                        \
    fmi2Status fmi2Get##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, TYPE value[]) {    \
        return adc2_status(adc_values(c, TAG, 0, vr, nvr, value, nvr, 0, "fmi2Get" #NAME));                 \
    }                                                                                                       \
    fmi2Status fmi2Set##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const TYPE value[]) { \
        return adc2_status(adc_values(c, TAG, 1, vr, nvr, (void *)value, nvr, 0, "fmi2Set" #NAME));        \
    }
ADC2_VALUES(Real, fmi2Real, 'R')
ADC2_VALUES(Integer, fmi2Integer, 'I')
ADC2_VALUES(Boolean, fmi2Boolean, 0)
ADC2_VALUES(String, fmi2String, 'S')

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *m = adc_enter(c, ADC_MODE_STEP, "fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return m == NULL ? fmi2Error : adc2_status(adc_do_step(m, currentCommunicationPoint, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *m = c;
    if (m != NULL) adc_fail(m, ADC_ERROR, "fmi2CancelStep is not allowed: fmi2DoStep returns only when done");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *m = adc_enter(c, M_STATUS, "fmi2GetStatus");
    (void)s;
    if (m == NULL || adc_null(m, value, "value", "fmi2GetStatus")) return fmi2Error;
    *value = fmi2OK;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *m = adc_enter(c, M_STATUS, "fmi2GetRealStatus");
    if (m == NULL || adc_null(m, value, "value", "fmi2GetRealStatus")) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = adc_time(m); return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *m = adc_enter(c, M_STATUS, "fmi2GetIntegerStatus");
    (void)s; (void)value;
    return m == NULL ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *m = adc_enter(c, M_STATUS, "fmi2GetBooleanStatus");
    if (m == NULL || adc_null(m, value, "value", "fmi2GetBooleanStatus")) return fmi2Error;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Instance *m = adc_enter(c, M_STATUS, "fmi2GetStringStatus");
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
ADC_STATE_FUNCTIONS(fmi2Status, adc2_status, fmi2Component, fmi2FMUstate, fmi2Byte, "FMUstate", 0,
                    fmi2GetFMUstate, fmi2SetFMUstate, fmi2FreeFMUstate, fmi2SerializedFMUstateSize,
                    fmi2SerializeFMUstate, fmi2DeSerializeFMUstate)
