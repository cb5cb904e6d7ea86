/* adcosim's FMI 3.0 co-simulation layer (the shape of the Reference FMUs' fmi3Functions.c):
 * each fmi3* function checks its arguments and the instance's mode against the table below,
 * calls the instance core (adcosim_runtime.c) and sets the next mode. An illegal call returns
 * fmi3Error with one log line naming the call and the mode, and changes nothing.
 *
 * - fmi3InstantiateCoSimulation: the instantiation token is the build's GUID; event mode and
 *   early return are not used (hasEventMode = false), an instance asking for event mode is
 *   refused.
 * - Value references: the independent variable "time" is 0 (as in the Reference FMUs), the
 *   model's variable k (FMI 2.0 value reference k) is k + 1 (ADC3_OFFSET).
 * - Float64 = Real, Int32 = Integer, String; scalar variables only, so nValues must equal
 *   nValueReferences.
 * - fmi3DoStep: eventHandlingNeeded, terminateSimulation and earlyReturn are false,
 *   lastSuccessfulTime is the instance's time after the step.
 * - FMU state: the core's (the same serialized state as the FMI 2.0 build's). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "adcosim_model.h"

#define ADC3_OFFSET 1u   /* value reference 0 is time */

/* which call is legal in which mode (FMI 3.0, co-simulation without event mode; reading values
   before initialization is allowed, as in the Python build) */
#define M_ENTER_INIT ADC_MODE_INSTANTIATED
#define M_EXIT_INIT ADC_MODE_INITIALIZATION
#define M_TERMINATE ADC_MODE_STEP
#define M_GET (ADC_MODE_INSTANTIATED | ADC_MODE_INITIALIZATION | ADC_MODE_STEP | ADC_MODE_TERMINATED | ADC_MODE_ERROR)
#define M_SET (ADC_MODE_INSTANTIATED | ADC_MODE_INITIALIZATION | ADC_MODE_STEP)
#define M_DO_STEP ADC_MODE_STEP

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Adc3Logger;

static fmi3Status adc3_status(int status) {
    return status == ADC_OK ? fmi3OK : status == ADC_DISCARD ? fmi3Discard : fmi3Error;
}

static void adc3_logger(void *env, const char *instance, int status, const char *category, const char *message) {
    const Adc3Logger *l = env;
    (void)instance;
    if (l->log != NULL) l->log(l->env, adc3_status(status), category, message);
}

/* the instance if the call is legal in its mode, else NULL (logged) */
static Instance *adc3_enter(fmi3Instance instance, int modes, const char *call) {
    Instance *m = instance;
    if (m != NULL && (m->mode & modes)) return m;  /* the legal call, without a call */
    if (m != NULL) adc_allowed(m, modes, call);
    return NULL;
}

static int adc3_scalars(Instance *m, size_t nvr, size_t nValues, const char *what) {
    if (nvr == nValues) return 1;
    adc_fail(m, ADC_ERROR, "%s: %zu values for %zu value references; every variable of %s is a scalar",
             what, nValues, nvr, ADC_MODEL_IDENTIFIER);
    return 0;
}

static fmi3Status adc3_unsupported(fmi3Instance instance, const char *what) {
    if (instance != NULL) adc_fail(instance, ADC_ERROR, "%s is not supported by %s (FMI 3.0 co-simulation without "
                                   "event mode)", what, ADC_MODEL_IDENTIFIER);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3SetDebugLogging");
    (void)nCategories; (void)categories;
    if (m == NULL) return fmi3Error;
    m->logging_on = loggingOn;
    return fmi3OK;
}

static fmi3Instance adc3_refuse(fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage, const char *why) {
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", why);
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    return adc3_refuse(instanceEnvironment, logMessage, "this FMU is co-simulation only");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    return adc3_refuse(instanceEnvironment, logMessage, "this FMU is co-simulation only");
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Adc3Logger *l;
    Instance *m;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed)
        return adc3_refuse(instanceEnvironment, logMessage, "event mode is not supported (hasEventMode = false): "
                           "instantiate with eventModeUsed = false");
    if (nRequiredIntermediateVariables != 0)
        return adc3_refuse(instanceEnvironment, logMessage, "intermediate updates are not provided");
    if ((l = malloc(sizeof *l)) == NULL) return NULL;  /* lives as long as the instance (its log_env) */
    l->env = instanceEnvironment;
    l->log = logMessage;
    m = adc_new(instanceName, instantiationToken, adc3_logger, l, loggingOn);
    if (m == NULL) free(l);
    return m;
}

void fmi3FreeInstance(fmi3Instance instance) {
    void *l = NULL;
    if (adc_free(instance, &l)) free(l);  /* an instance freed already is not touched */
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *m = adc3_enter(instance, M_ENTER_INIT, "fmi3EnterInitializationMode");
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (m == NULL) return fmi3Error;
    if (!isfinite(startTime))
        return adc3_status(adc_fail(m, ADC_ERROR, "fmi3EnterInitializationMode: startTime = %.17g is not finite",
                                    startTime));
    adc_setup(m, startTime);
    m->mode = ADC_MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *m = adc3_enter(instance, M_EXIT_INIT, "fmi3ExitInitializationMode");
    int status;
    if (m == NULL) return fmi3Error;
    status = adc_exit_initialization(m);
    m->mode = status == ADC_OK ? ADC_MODE_STEP : ADC_MODE_ERROR;
    return adc3_status(status);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3EnterEventMode"); }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *m = adc3_enter(instance, M_TERMINATE, "fmi3Terminate");
    if (m == NULL) return fmi3Error;
    m->mode = ADC_MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3Reset");
    return m == NULL ? fmi3Error : adc3_status(adc_reset(m));
}

/* value reference 0 (time) anywhere: one call of the core per value */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    Instance *m = adc3_enter(instance, M_GET, "fmi3GetFloat64");
    size_t i;
    if (m == NULL || !adc3_scalars(m, nValueReferences, nValues, "fmi3GetFloat64")) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    if (adc_null(m, valueReferences, "valueReferences", "fmi3GetFloat64")
        || adc_null(m, values, "values", "fmi3GetFloat64"))
        return fmi3Error;
    for (i = 0; i < nValueReferences; i++)
        if (valueReferences[i] == 0) break;
    if (i == nValueReferences)
        return adc3_status(adc_get_real(m, valueReferences, nValueReferences, values, ADC3_OFFSET));
    for (i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] == 0) values[i] = adc_time(m);
        else if (adc_get_real(m, &valueReferences[i], 1, &values[i], ADC3_OFFSET) != ADC_OK) return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *m = adc3_enter(instance, M_SET, "fmi3SetFloat64");
    if (m == NULL || !adc3_scalars(m, nValueReferences, nValues, "fmi3SetFloat64")) return fmi3Error;
    return adc3_status(adc_set_real(m, valueReferences, nValueReferences, values, ADC3_OFFSET));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    Instance *m = adc3_enter(instance, M_GET, "fmi3GetInt32");
    if (m == NULL || !adc3_scalars(m, nValueReferences, nValues, "fmi3GetInt32")) return fmi3Error;
    return adc3_status(adc_get_int(m, valueReferences, nValueReferences, values, ADC3_OFFSET));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    Instance *m = adc3_enter(instance, M_SET, "fmi3SetInt32");
    if (m == NULL || !adc3_scalars(m, nValueReferences, nValues, "fmi3SetInt32")) return fmi3Error;
    return adc3_status(adc_set_int(m, valueReferences, nValueReferences, values, ADC3_OFFSET));
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3String values[], size_t nValues) {
    Instance *m = adc3_enter(instance, M_GET, "fmi3GetString");
    if (m == NULL || !adc3_scalars(m, nValueReferences, nValues, "fmi3GetString")) return fmi3Error;
    return adc3_status(adc_get_string(m, valueReferences, nValueReferences, values, ADC3_OFFSET));
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
    Instance *m = adc3_enter(instance, M_SET, "fmi3SetString");
    if (m == NULL || !adc3_scalars(m, nValueReferences, nValues, "fmi3SetString")) return fmi3Error;
    return adc3_status(adc_set_string(m, valueReferences, nValueReferences, values, ADC3_OFFSET));
}

/* the types this FMU has no variable of: none is fine, any value reference is refused */
static fmi3Status adc3_none(fmi3Instance instance, int modes, const fmi3ValueReference vr[], size_t nvr,
                            const char *call) {
    Instance *m = adc3_enter(instance, modes, call);
    return m == NULL ? fmi3Error : adc3_status(adc_no_variables(m, vr, nvr, call));
}

#define ADC3_NO_TYPE(TYPE, name)                                                                             \
    fmi3Status fmi3Get##name(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                             size_t nValueReferences, TYPE values[], size_t nValues) {                       \
        (void)values; (void)nValues;                                                                          \
        return adc3_none(instance, M_GET, valueReferences, nValueReferences, "fmi3Get" #name);               \
    }                                                                                                         \
    fmi3Status fmi3Set##name(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                             size_t nValueReferences, const TYPE values[], size_t nValues) {                 \
        (void)values; (void)nValues;                                                                          \
        return adc3_none(instance, M_SET, valueReferences, nValueReferences, "fmi3Set" #name);               \
    }
ADC3_NO_TYPE(fmi3Float32, Float32)
ADC3_NO_TYPE(fmi3Int8, Int8)
ADC3_NO_TYPE(fmi3UInt8, UInt8)
ADC3_NO_TYPE(fmi3Int16, Int16)
ADC3_NO_TYPE(fmi3UInt16, UInt16)
ADC3_NO_TYPE(fmi3UInt32, UInt32)
ADC3_NO_TYPE(fmi3Int64, Int64)
ADC3_NO_TYPE(fmi3UInt64, UInt64)
ADC3_NO_TYPE(fmi3Boolean, Boolean)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return adc3_none(instance, M_GET, valueReferences, nValueReferences, "fmi3GetBinary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)values; (void)nValues;
    return adc3_none(instance, M_SET, valueReferences, nValueReferences, "fmi3SetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)values;
    return adc3_none(instance, M_GET, valueReferences, nValueReferences, "fmi3GetClock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)values;
    return adc3_none(instance, M_SET, valueReferences, nValueReferences, "fmi3SetClock");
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

/* FMU states: the core's, in every mode */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3GetFMUState");
    void *s;
    if (m == NULL || adc_null(m, FMUState, "FMUState", "fmi3GetFMUState")) return fmi3Error;
    if ((s = adc_state_get(m, *FMUState)) == NULL) return fmi3Error;
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3SetFMUState");
    return m == NULL ? fmi3Error : adc3_status(adc_state_set(m, FMUState));
}

/* fmusim 0.0.39 passes the state itself where FMI 3.0 passes a pointer to it
 * (FMISaveFMUStateToFile: fmi3FreeFMUState(instance, FMUState)): such a state is recognized by
 * its tag and freed, instead of freeing whatever its first bytes are. */
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3FreeFMUState");
    int status;
    if (m == NULL) return fmi3Error;
    if (FMUState == NULL) return fmi3OK;
    if (adc_is_state(FMUState)) return adc3_status(adc_state_free(m, FMUState));
    if ((status = adc_state_free(m, *FMUState)) == ADC_OK) *FMUState = NULL;
    return adc3_status(status);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3SerializedFMUStateSize");
    return m == NULL ? fmi3Error : adc3_status(adc_state_size(m, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3SerializeFMUState");
    return m == NULL ? fmi3Error : adc3_status(adc_state_serialize(m, FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3DeserializeFMUState");
    void *s;
    if (m == NULL || adc_null(m, FMUState, "FMUState", "fmi3DeserializeFMUState")) return fmi3Error;
    if ((s = adc_state_deserialize(m, serializedState, size)) == NULL) return fmi3Error;
    if (adc_is_state(*FMUState)) adc_state_free(m, *FMUState);
    *FMUState = s;
    return fmi3OK;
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
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3GetNumberOfEventIndicators");
    if (m == NULL || adc_null(m, nEventIndicators, "nEventIndicators", "fmi3GetNumberOfEventIndicators"))
        return fmi3Error;
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    Instance *m = adc3_enter(instance, ADC_MODE_ANY, "fmi3GetNumberOfContinuousStates");
    if (m == NULL || adc_null(m, nContinuousStates, "nContinuousStates", "fmi3GetNumberOfContinuousStates"))
        return fmi3Error;
    *nContinuousStates = 0;
    return fmi3OK;
}

/* co-simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    /* FMI 3.0 enters step mode from event mode, which this FMU has not: a no-op in step mode */
    return adc3_enter(instance, ADC_MODE_INITIALIZATION | ADC_MODE_STEP, "fmi3EnterStepMode") == NULL ? fmi3Error
                                                                                                 : fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return adc3_unsupported(instance, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder = 0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *m = adc3_enter(instance, M_DO_STEP, "fmi3DoStep");
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL || adc_null(m, eventHandlingNeeded, "eventHandlingNeeded", "fmi3DoStep")
        || adc_null(m, terminateSimulation, "terminateSimulation", "fmi3DoStep")
        || adc_null(m, earlyReturn, "earlyReturn", "fmi3DoStep")
        || adc_null(m, lastSuccessfulTime, "lastSuccessfulTime", "fmi3DoStep"))
        return fmi3Error;
    status = adc_do_step(m, currentCommunicationPoint, communicationStepSize);
    if (status == ADC_ERROR) m->mode = ADC_MODE_ERROR;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = adc_time(m);
    return adc3_status(status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return adc3_unsupported(instance, "scheduled execution");
}
