/* adcosim's FMI 3.0 co-simulation layer: the one FMI layer (adcosim_runtime.c, written once)
 * compiled for FMI 3.0. Nothing of the model or of its bookkeeping is here: this file
 * includes adcosim_runtime.c, with its fmi2* entry points renamed to internal functions
 * (adc_fmi2*, neither exported nor visible), and maps each FMI 3.0 call onto them:
 *
 * - fmi3InstantiateCoSimulation: the instantiation token is the build's GUID; the host's
 *   logMessage gets every message of the layer (the FMI 2.0 logger's format printed first);
 *   event mode and early return are not used (hasEventMode = false), an instance asking for
 *   event mode is refused.
 * - fmi3EnterInitializationMode = fmi2SetupExperiment + fmi2EnterInitializationMode.
 * - Float64 = Real, Int32 = Integer, String, Boolean (none): scalar variables only, so
 *   nValues must equal nValueReferences.
 * - fmi3DoStep = fmi2DoStep; eventHandlingNeeded, terminateSimulation and earlyReturn are
 *   false, lastSuccessfulTime is the layer's own time after the step.
 * - FMU state: the same serialized state as FMI 2.0 (everything in it).
 *
 * The model part (model.c) is compiled unchanged, so an FMI 3.0 build does the same
 * operations in the same order as the FMI 2.0 build of the same model. */
#include <stdbool.h>
#include "fmi3Functions.h"
#include "fmi2Functions.h"

/* the FMI 2.0 entry points of adcosim_runtime.c become internal functions of this library */
#undef FMI2_Export
#define FMI2_Export
#define ADC_FMI2_INTERNAL(name) adc_##name
#undef fmi2GetTypesPlatform
#define fmi2GetTypesPlatform ADC_FMI2_INTERNAL(fmi2GetTypesPlatform)
#undef fmi2GetVersion
#define fmi2GetVersion ADC_FMI2_INTERNAL(fmi2GetVersion)
#undef fmi2Instantiate
#define fmi2Instantiate ADC_FMI2_INTERNAL(fmi2Instantiate)
#undef fmi2FreeInstance
#define fmi2FreeInstance ADC_FMI2_INTERNAL(fmi2FreeInstance)
#undef fmi2SetDebugLogging
#define fmi2SetDebugLogging ADC_FMI2_INTERNAL(fmi2SetDebugLogging)
#undef fmi2SetupExperiment
#define fmi2SetupExperiment ADC_FMI2_INTERNAL(fmi2SetupExperiment)
#undef fmi2EnterInitializationMode
#define fmi2EnterInitializationMode ADC_FMI2_INTERNAL(fmi2EnterInitializationMode)
#undef fmi2ExitInitializationMode
#define fmi2ExitInitializationMode ADC_FMI2_INTERNAL(fmi2ExitInitializationMode)
#undef fmi2Terminate
#define fmi2Terminate ADC_FMI2_INTERNAL(fmi2Terminate)
#undef fmi2Reset
#define fmi2Reset ADC_FMI2_INTERNAL(fmi2Reset)
#undef fmi2GetReal
#define fmi2GetReal ADC_FMI2_INTERNAL(fmi2GetReal)
#undef fmi2SetReal
#define fmi2SetReal ADC_FMI2_INTERNAL(fmi2SetReal)
#undef fmi2GetInteger
#define fmi2GetInteger ADC_FMI2_INTERNAL(fmi2GetInteger)
#undef fmi2SetInteger
#define fmi2SetInteger ADC_FMI2_INTERNAL(fmi2SetInteger)
#undef fmi2GetBoolean
#define fmi2GetBoolean ADC_FMI2_INTERNAL(fmi2GetBoolean)
#undef fmi2SetBoolean
#define fmi2SetBoolean ADC_FMI2_INTERNAL(fmi2SetBoolean)
#undef fmi2GetString
#define fmi2GetString ADC_FMI2_INTERNAL(fmi2GetString)
#undef fmi2SetString
#define fmi2SetString ADC_FMI2_INTERNAL(fmi2SetString)
#undef fmi2DoStep
#define fmi2DoStep ADC_FMI2_INTERNAL(fmi2DoStep)
#undef fmi2CancelStep
#define fmi2CancelStep ADC_FMI2_INTERNAL(fmi2CancelStep)
#undef fmi2GetStatus
#define fmi2GetStatus ADC_FMI2_INTERNAL(fmi2GetStatus)
#undef fmi2GetRealStatus
#define fmi2GetRealStatus ADC_FMI2_INTERNAL(fmi2GetRealStatus)
#undef fmi2GetIntegerStatus
#define fmi2GetIntegerStatus ADC_FMI2_INTERNAL(fmi2GetIntegerStatus)
#undef fmi2GetBooleanStatus
#define fmi2GetBooleanStatus ADC_FMI2_INTERNAL(fmi2GetBooleanStatus)
#undef fmi2GetStringStatus
#define fmi2GetStringStatus ADC_FMI2_INTERNAL(fmi2GetStringStatus)
#undef fmi2SetRealInputDerivatives
#define fmi2SetRealInputDerivatives ADC_FMI2_INTERNAL(fmi2SetRealInputDerivatives)
#undef fmi2GetRealOutputDerivatives
#define fmi2GetRealOutputDerivatives ADC_FMI2_INTERNAL(fmi2GetRealOutputDerivatives)
#undef fmi2GetDirectionalDerivative
#define fmi2GetDirectionalDerivative ADC_FMI2_INTERNAL(fmi2GetDirectionalDerivative)
#undef fmi2GetFMUstate
#define fmi2GetFMUstate ADC_FMI2_INTERNAL(fmi2GetFMUstate)
#undef fmi2SetFMUstate
#define fmi2SetFMUstate ADC_FMI2_INTERNAL(fmi2SetFMUstate)
#undef fmi2FreeFMUstate
#define fmi2FreeFMUstate ADC_FMI2_INTERNAL(fmi2FreeFMUstate)
#undef fmi2SerializedFMUstateSize
#define fmi2SerializedFMUstateSize ADC_FMI2_INTERNAL(fmi2SerializedFMUstateSize)
#undef fmi2SerializeFMUstate
#define fmi2SerializeFMUstate ADC_FMI2_INTERNAL(fmi2SerializeFMUstate)
#undef fmi2DeSerializeFMUstate
#define fmi2DeSerializeFMUstate ADC_FMI2_INTERNAL(fmi2DeSerializeFMUstate)

/* their prototypes, so the definitions below are checked against the FMI 2.0 types */
fmi2GetTypesPlatformTYPE fmi2GetTypesPlatform;
fmi2GetVersionTYPE fmi2GetVersion;
fmi2InstantiateTYPE fmi2Instantiate;
fmi2FreeInstanceTYPE fmi2FreeInstance;
fmi2SetDebugLoggingTYPE fmi2SetDebugLogging;
fmi2SetupExperimentTYPE fmi2SetupExperiment;
fmi2EnterInitializationModeTYPE fmi2EnterInitializationMode;
fmi2ExitInitializationModeTYPE fmi2ExitInitializationMode;
fmi2TerminateTYPE fmi2Terminate;
fmi2ResetTYPE fmi2Reset;
fmi2GetRealTYPE fmi2GetReal;
fmi2SetRealTYPE fmi2SetReal;
fmi2GetIntegerTYPE fmi2GetInteger;
fmi2SetIntegerTYPE fmi2SetInteger;
fmi2GetBooleanTYPE fmi2GetBoolean;
fmi2SetBooleanTYPE fmi2SetBoolean;
fmi2GetStringTYPE fmi2GetString;
fmi2SetStringTYPE fmi2SetString;
fmi2DoStepTYPE fmi2DoStep;
fmi2CancelStepTYPE fmi2CancelStep;
fmi2GetStatusTYPE fmi2GetStatus;
fmi2GetRealStatusTYPE fmi2GetRealStatus;
fmi2GetIntegerStatusTYPE fmi2GetIntegerStatus;
fmi2GetBooleanStatusTYPE fmi2GetBooleanStatus;
fmi2GetStringStatusTYPE fmi2GetStringStatus;
fmi2SetRealInputDerivativesTYPE fmi2SetRealInputDerivatives;
fmi2GetRealOutputDerivativesTYPE fmi2GetRealOutputDerivatives;
fmi2GetDirectionalDerivativeTYPE fmi2GetDirectionalDerivative;
fmi2GetFMUstateTYPE fmi2GetFMUstate;
fmi2SetFMUstateTYPE fmi2SetFMUstate;
fmi2FreeFMUstateTYPE fmi2FreeFMUstate;
fmi2SerializedFMUstateSizeTYPE fmi2SerializedFMUstateSize;
fmi2SerializeFMUstateTYPE fmi2SerializeFMUstate;
fmi2DeSerializeFMUstateTYPE fmi2DeSerializeFMUstate;

#include "adcosim_runtime.c"

/* ---------------------------------------------------------------------------------------- */
/* FMI 3.0 */

typedef struct {
    fmi2Component c;                   /* the instance of the one FMI layer */
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    char name[256];
} Adc3;

static void adc3_message(Adc3 *a, fmi3Status status, const char *category, const char *text) {
    if (a->log != NULL) a->log(a->env, status, category, text);
}

/* the FMI 2.0 logger of the layer: its message is a format (with '%' doubled) */
static void adc3_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...) {
    char text[4096];
    va_list args;
    (void)name;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    adc3_message(env, (fmi3Status)status, category, text);
}

static void *adc3_calloc(size_t n, size_t size) { return calloc(n, size); }

#define ADC3 Adc3 *a = (Adc3 *)instance
#define ADC3_STATUS(call) ((fmi3Status)(call))

static fmi3Status adc3_scalars(Adc3 *a, size_t nvr, size_t nValues, const char *what) {
    if (nvr == nValues) return fmi3OK;
    adc_fail(a->c, ADC_ERROR, "%s: %zu values for %zu value references; every variable of %s is a scalar",
             what, nValues, nvr, ADC_MODEL_IDENTIFIER);
    return fmi3Error;
}

static fmi3Status adc3_unsupported(fmi3Instance instance, const char *what) {
    ADC3;
    if (a != NULL) adc_fail(a->c, ADC_ERROR, "%s is not supported by %s (FMI 3.0 co-simulation without event mode)",
                            what, ADC_MODEL_IDENTIFIER);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ADC3;
    return ADC3_STATUS(fmi2SetDebugLogging(a->c, loggingOn, nCategories, categories));
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU is co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU is co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    fmi2CallbackFunctions callbacks;
    Adc3 *a = calloc(1, sizeof(Adc3));
    (void)earlyReturnAllowed; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (a == NULL) return NULL;
    a->env = instanceEnvironment;
    a->log = logMessage;
    snprintf(a->name, sizeof a->name, "%s", instanceName ? instanceName : "");
    if (eventModeUsed) {
        adc3_message(a, fmi3Error, "logStatusError",
                     "event mode is not supported (hasEventMode = false): instantiate with eventModeUsed = false");
        free(a);
        return NULL;
    }
    if (nRequiredIntermediateVariables != 0) {
        adc3_message(a, fmi3Error, "logStatusError", "intermediate updates are not provided");
        free(a);
        return NULL;
    }
    callbacks.logger = adc3_logger;
    callbacks.allocateMemory = adc3_calloc;
    callbacks.freeMemory = free;
    callbacks.stepFinished = NULL;
    callbacks.componentEnvironment = a;
    a->c = fmi2Instantiate(instanceName, fmi2CoSimulation, instantiationToken, resourcePath, &callbacks,
                           visible, loggingOn);
    if (a->c == NULL) { free(a); return NULL; }
    return a;
}

void fmi3FreeInstance(fmi3Instance instance) {
    ADC3;
    if (a == NULL) return;
    fmi2FreeInstance(a->c);
    free(a);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ADC3;
    fmi2Status status = fmi2SetupExperiment(a->c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime);
    if (status != fmi2OK) return ADC3_STATUS(status);
    return ADC3_STATUS(fmi2EnterInitializationMode(a->c));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { ADC3; return ADC3_STATUS(fmi2ExitInitializationMode(a->c)); }
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3EnterEventMode"); }
fmi3Status fmi3Terminate(fmi3Instance instance) { ADC3; return ADC3_STATUS(fmi2Terminate(a->c)); }
fmi3Status fmi3Reset(fmi3Instance instance) { ADC3; return ADC3_STATUS(fmi2Reset(a->c)); }

/* the independent variable "time" is the value reference after the model's last (ADC_NVR) */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    ADC3;
    size_t i;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3GetFloat64") != fmi3OK) return fmi3Error;
    for (i = 0; i < nValueReferences; i++)
        if (valueReferences[i] == (fmi3ValueReference)ADC_NVR) break;
    if (i == nValueReferences) return ADC3_STATUS(fmi2GetReal(a->c, valueReferences, nValueReferences, values));
    for (i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] == (fmi3ValueReference)ADC_NVR) values[i] = adc_time(a->c);
        else if (fmi2GetReal(a->c, &valueReferences[i], 1, &values[i]) != fmi2OK) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    ADC3;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3SetFloat64") != fmi3OK) return fmi3Error;
    return ADC3_STATUS(fmi2SetReal(a->c, valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    ADC3;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3GetInt32") != fmi3OK) return fmi3Error;
    return ADC3_STATUS(fmi2GetInteger(a->c, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    ADC3;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3SetInt32") != fmi3OK) return fmi3Error;
    return ADC3_STATUS(fmi2SetInteger(a->c, valueReferences, nValueReferences, values));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    ADC3;
    (void)values;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3GetBoolean") != fmi3OK) return fmi3Error;
    return ADC3_STATUS(fmi2GetBoolean(a->c, valueReferences, nValueReferences, NULL));  /* no Boolean variables */
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    ADC3;
    (void)values;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3SetBoolean") != fmi3OK) return fmi3Error;
    return ADC3_STATUS(fmi2SetBoolean(a->c, valueReferences, nValueReferences, NULL));
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3String values[], size_t nValues) {
    ADC3;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3GetString") != fmi3OK) return fmi3Error;
    return ADC3_STATUS(fmi2GetString(a->c, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
    ADC3;
    if (adc3_scalars(a, nValueReferences, nValues, "fmi3SetString") != fmi3OK) return fmi3Error;
    return ADC3_STATUS(fmi2SetString(a->c, valueReferences, nValueReferences, values));
}

/* the types this FMU has no variable of: any value reference is refused, none is fine */
#define ADC3_NO_TYPE(TYPE, name)                                                                             \
    fmi3Status fmi3Get##name(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                             size_t nValueReferences, TYPE values[], size_t nValues) {                       \
        (void)valueReferences; (void)values; (void)nValues;                                                  \
        return nValueReferences == 0 ? fmi3OK : adc3_unsupported(instance, "fmi3Get" #name " (no such variable)"); \
    }                                                                                                         \
    fmi3Status fmi3Set##name(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                             size_t nValueReferences, const TYPE values[], size_t nValues) {                 \
        (void)valueReferences; (void)values; (void)nValues;                                                  \
        return nValueReferences == 0 ? fmi3OK : adc3_unsupported(instance, "fmi3Set" #name " (no such variable)"); \
    }
ADC3_NO_TYPE(fmi3Float32, Float32)
ADC3_NO_TYPE(fmi3Int8, Int8)
ADC3_NO_TYPE(fmi3UInt8, UInt8)
ADC3_NO_TYPE(fmi3Int16, Int16)
ADC3_NO_TYPE(fmi3UInt16, UInt16)
ADC3_NO_TYPE(fmi3UInt32, UInt32)
ADC3_NO_TYPE(fmi3Int64, Int64)
ADC3_NO_TYPE(fmi3UInt64, UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return nValueReferences == 0 ? fmi3OK : adc3_unsupported(instance, "fmi3GetBinary (no such variable)");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
    return nValueReferences == 0 ? fmi3OK : adc3_unsupported(instance, "fmi3SetBinary (no such variable)");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return nValueReferences == 0 ? fmi3OK : adc3_unsupported(instance, "fmi3GetClock (no clocks)");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences; (void)values;
    return nValueReferences == 0 ? fmi3OK : adc3_unsupported(instance, "fmi3SetClock (no clocks)");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return adc3_unsupported(instance, "fmi3GetNumberOfVariableDependencies (see the model structure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return adc3_unsupported(instance, "fmi3GetVariableDependencies (see the model structure)");
}

/* FMU state: the FMI 2.0 layer's, with everything in it */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ADC3;
    return ADC3_STATUS(fmi2GetFMUstate(a->c, FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ADC3;
    return ADC3_STATUS(fmi2SetFMUstate(a->c, FMUState));
}

/* An FMU state is an AdcState (adcosim_runtime.c) whose data begin with ADC_STATE_MAGIC.
 * fmusim 0.0.39 passes the state itself where FMI 3.0 passes a pointer to it
 * (FMISaveFMUStateToFile: fmi3FreeFMUState(instance, FMUState)); such a state is recognized
 * by its magic and freed, instead of freeing whatever its first bytes are. */
static int adc3_is_state(const void *p) {
    const AdcState *s = p;
    return p != NULL && s->size >= sizeof ADC_STATE_MAGIC
           && memcmp(s->data, ADC_STATE_MAGIC, sizeof ADC_STATE_MAGIC) == 0;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ADC3;
    if (FMUState == NULL) return fmi3OK;
    if (adc3_is_state(FMUState)) {
        free(FMUState);  /* the state itself, not a pointer to it */
        return fmi3OK;
    }
    return ADC3_STATUS(fmi2FreeFMUstate(a->c, FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ADC3;
    return ADC3_STATUS(fmi2SerializedFMUstateSize(a->c, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    ADC3;
    return ADC3_STATUS(fmi2SerializeFMUstate(a->c, FMUState, (fmi2Byte *)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    ADC3;
    return ADC3_STATUS(fmi2DeSerializeFMUstate(a->c, (const fmi2Byte *)serializedState, size, FMUState));
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return adc3_unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return adc3_unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3ExitConfigurationMode"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return adc3_unsupported(instance, "fmi3GetIntervalDecimal (no clocks)");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return adc3_unsupported(instance, "fmi3GetIntervalFraction (no clocks)");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return adc3_unsupported(instance, "fmi3GetShiftDecimal (no clocks)");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return adc3_unsupported(instance, "fmi3GetShiftFraction (no clocks)");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return adc3_unsupported(instance, "fmi3SetIntervalDecimal (no clocks)");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return adc3_unsupported(instance, "fmi3SetIntervalFraction (no clocks)");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return adc3_unsupported(instance, "fmi3SetShiftDecimal (no clocks)");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return adc3_unsupported(instance, "fmi3SetShiftFraction (no clocks)");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3EvaluateDiscreteStates"); }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return adc3_unsupported(instance, "fmi3UpdateDiscreteStates (no event mode)");
}

/* model exchange: not provided */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { return adc3_unsupported(instance, "model exchange"); }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return adc3_unsupported(instance, "model exchange");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { (void)time; return adc3_unsupported(instance, "model exchange"); }

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return adc3_unsupported(instance, "model exchange");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return adc3_unsupported(instance, "model exchange");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return adc3_unsupported(instance, "model exchange");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return adc3_unsupported(instance, "model exchange");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return adc3_unsupported(instance, "model exchange");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)instance;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)instance;
    *nContinuousStates = 0;
    return fmi3OK;
}

/* co-simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return adc3_unsupported(instance, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder = 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    ADC3;
    fmi2Status status = fmi2DoStep(a->c, currentCommunicationPoint, communicationStepSize,
                                   noSetFMUStatePriorToCurrentPoint);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (earlyReturn) *earlyReturn = false;
    if (lastSuccessfulTime) *lastSuccessfulTime = adc_time(a->c);
    return ADC3_STATUS(status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return adc3_unsupported(instance, "scheduled execution");
}
