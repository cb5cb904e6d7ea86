/* adcosim's FMI 3.0 co-simulation layer (the shape of the Reference FMUs' fmi3Functions.c):
 * a thin mapping of each fmi3* function onto the version-free core (adcosim_runtime.c,
 * adcosim_model.h), which checks the instance's mode and the arguments, does the work and moves
 * the mode on; here are only FMI 3.0's types, statuses, logger and the calls FMI 2.0 has not. An
 * illegal call returns fmi3Error with one log line naming the call and the mode, and changes
 * nothing.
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
#include "fmi3Functions.h"
#include "adcosim_model.h"

#define ADC3_OFFSET 1u   /* value reference 0 is time */

/* the host's logMessage and its environment: the logger's env in the instance */
typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Adc3Logger;

/* ADC_OK, ADC_DISCARD, ADC_ERROR as fmi3Status */
static fmi3Status adc3_status(int status) {
    return status == ADC_OK ? fmi3OK : status == ADC_DISCARD ? fmi3Discard : fmi3Error;
}

/* the core's log lines to logMessage (FMI 3.0 messages are plain text; the instance is implied) */
static void adc3_logger(void *env, const char *instance, int status, const char *category, const char *message) {
    const Adc3Logger *l = env;
    (void)instance;
    if (l->log != NULL) l->log(l->env, adc3_status(status), category, message);
}

/* a call this FMU does not provide: fmi3Error, logged */
static fmi3Status adc3_unsupported(fmi3Instance instance, const char *what) {
    if (instance != NULL) adc_fail(instance, ADC_ERROR, "%s is not supported by %s (FMI 3.0 co-simulation without "
                                   "event mode)", what, ADC_MODEL_IDENTIFIER);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    return adc3_status(adc_set_logging(instance, loggingOn, "fmi3SetDebugLogging"));
}

/* an instantiation refused before there is an instance: logged to the host's callback */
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
    Adc3Logger l;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed)
        return adc3_refuse(instanceEnvironment, logMessage, "event mode is not supported (hasEventMode = false): "
                           "instantiate with eventModeUsed = false");
    if (nRequiredIntermediateVariables != 0)
        return adc3_refuse(instanceEnvironment, logMessage, "intermediate updates are not provided");
    l.env = instanceEnvironment;
    l.log = logMessage;
    return adc_new(instanceName, instantiationToken, adc3_logger, &l, sizeof l, loggingOn);
}

void fmi3FreeInstance(fmi3Instance instance) { adc_free(instance); }

/* FMI 2.0's setup and enter in one */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return adc3_status(adc_setup(instance, startTime, 1, "fmi3EnterInitializationMode"));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return adc3_status(adc_exit_initialization(instance, "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3EnterEventMode"); }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return adc3_status(adc_move(instance, ADC_MODE_STEP, ADC_MODE_TERMINATED, "fmi3Terminate"));
}

fmi3Status fmi3Reset(fmi3Instance instance) { return adc3_status(adc_reset(instance, "fmi3Reset")); }

/* fmi3Get<NAME> and fmi3Set<NAME> of C type TYPE: the core's adc_values of type tag TAG, value
   reference k + 1 the model's k; a type of no variable (TAG 0) does not compare the counts */
#define ADC3_VALUES(NAME, TYPE, TAG)                                                                        \
    fmi3Status fmi3Get##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],             \
                             size_t nValueReferences, TYPE values[], size_t nValues) {                     \
        return adc3_status(adc_values(instance, TAG, 0, valueReferences, nValueReferences, values,          \
                                      TAG ? nValues : nValueReferences, ADC3_OFFSET, "fmi3Get" #NAME));     \
    }                                                                                                       \
    fmi3Status fmi3Set##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],             \
                             size_t nValueReferences, const TYPE values[], size_t nValues) {               \
        return adc3_status(adc_values(instance, TAG, 1, valueReferences, nValueReferences, (void *)values,  \
                                      TAG ? nValues : nValueReferences, ADC3_OFFSET, "fmi3Set" #NAME));     \
    }
ADC3_VALUES(Float64, fmi3Float64, 'R')
ADC3_VALUES(Int32, fmi3Int32, 'I')
ADC3_VALUES(String, fmi3String, 'S')
ADC3_VALUES(Float32, fmi3Float32, 0)
ADC3_VALUES(Int8, fmi3Int8, 0)
ADC3_VALUES(UInt8, fmi3UInt8, 0)
ADC3_VALUES(Int16, fmi3Int16, 0)
ADC3_VALUES(UInt16, fmi3UInt16, 0)
ADC3_VALUES(UInt32, fmi3UInt32, 0)
ADC3_VALUES(Int64, fmi3Int64, 0)
ADC3_VALUES(UInt64, fmi3UInt64, 0)
ADC3_VALUES(Boolean, fmi3Boolean, 0)

/* Binary and Clock, of no variable either (their own signatures) */
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)nValues;
    return adc3_status(adc_values(instance, 0, 0, valueReferences, nValueReferences, values, nValueReferences,
                                  ADC3_OFFSET, "fmi3GetBinary"));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes; (void)nValues;
    return adc3_status(adc_values(instance, 0, 1, valueReferences, nValueReferences, (void *)values,
                                  nValueReferences, ADC3_OFFSET, "fmi3SetBinary"));
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    return adc3_status(adc_values(instance, 0, 0, valueReferences, nValueReferences, values, nValueReferences,
                                  ADC3_OFFSET, "fmi3GetClock"));
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    return adc3_status(adc_values(instance, 0, 1, valueReferences, nValueReferences, (void *)values,
                                  nValueReferences, ADC3_OFFSET, "fmi3SetClock"));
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

/* FMU states: the core's, in every mode; fmi3FreeFMUState is lenient (adc_state_free: fmusim) */
ADC_STATE_FUNCTIONS(fmi3Status, adc3_status, fmi3Instance, fmi3FMUState, fmi3Byte, "FMUState", 1,
                    fmi3GetFMUState, fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize,
                    fmi3SerializeFMUState, fmi3DeserializeFMUState)

/* fmi3<NAME>: the directional and the adjoint derivatives (one signature), not provided */
#define ADC3_NO_DERIVATIVE(NAME)                                                                            \
    fmi3Status fmi3##NAME(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,    \
                          const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],     \
                          size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {                 \
        (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;             \
        (void)sensitivity; (void)nSensitivity;                                                              \
        return adc3_unsupported(instance, "fmi3" #NAME);                                                    \
    }
ADC3_NO_DERIVATIVE(GetDirectionalDerivative)
ADC3_NO_DERIVATIVE(GetAdjointDerivative)

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return adc3_unsupported(instance, "fmi3ExitConfigurationMode"); }

/* fmi3<NAME>(instance, valueReferences, nValueReferences, the rest of its parameters): a call on
   clocks, of which this FMU has none; UNUSED: the rest's names, cast to void */
#define ADC3_NO_CLOCK(NAME, UNUSED, ...)                                                                    \
    fmi3Status fmi3##NAME(fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                          size_t nValueReferences, __VA_ARGS__) {                                          \
        (void)valueReferences; (void)nValueReferences; UNUSED;                                              \
        return adc3_unsupported(instance, "fmi3" #NAME " (no clocks)");                                    \
    }
ADC3_NO_CLOCK(GetIntervalDecimal, ((void)intervals, (void)qualifiers),
              fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
ADC3_NO_CLOCK(GetIntervalFraction, ((void)counters, (void)resolutions, (void)qualifiers),
              fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
ADC3_NO_CLOCK(GetShiftDecimal, (void)shifts, fmi3Float64 shifts[])
ADC3_NO_CLOCK(GetShiftFraction, ((void)counters, (void)resolutions), fmi3UInt64 counters[], fmi3UInt64 resolutions[])
ADC3_NO_CLOCK(SetIntervalDecimal, (void)intervals, const fmi3Float64 intervals[])
ADC3_NO_CLOCK(SetIntervalFraction, ((void)counters, (void)resolutions),
              const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
ADC3_NO_CLOCK(SetShiftDecimal, (void)shifts, const fmi3Float64 shifts[])
ADC3_NO_CLOCK(SetShiftFraction, ((void)counters, (void)resolutions),
              const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])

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

/* fmi3<NAME>(instance, Float64 values[], n) of model exchange: not provided */
#define ADC3_ME_GET(NAME)                                                                                   \
    fmi3Status fmi3##NAME(fmi3Instance instance, fmi3Float64 values[], size_t n) {                          \
        (void)values; (void)n;                                                                              \
        return adc3_unsupported(instance, "model exchange");                                               \
    }
ADC3_ME_GET(GetContinuousStateDerivatives)
ADC3_ME_GET(GetEventIndicators)
ADC3_ME_GET(GetContinuousStates)
ADC3_ME_GET(GetNominalsOfContinuousStates)

/* a count this FMU has none of (event indicators, continuous states), in every mode: 0 */
static fmi3Status adc3_none(fmi3Instance instance, size_t *count, const char *what, const char *call) {
    Instance *m = adc_enter(instance, ADC_MODE_ANY, call);
    if (m == NULL || adc_null(m, count, what, call)) return fmi3Error;
    *count = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    return adc3_none(instance, nEventIndicators, "nEventIndicators", "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    return adc3_none(instance, nContinuousStates, "nContinuousStates", "fmi3GetNumberOfContinuousStates");
}

/* co-simulation */
/* FMI 3.0 enters step mode from event mode, which this FMU has not: a no-op in step mode */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return adc3_status(adc_move(instance, ADC_MODE_INITIALIZATION | ADC_MODE_STEP, 0, "fmi3EnterStepMode"));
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
    Instance *m = adc_enter(instance, ADC_MODE_STEP, "fmi3DoStep");
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m == NULL || adc_null(m, eventHandlingNeeded, "eventHandlingNeeded", "fmi3DoStep")
        || adc_null(m, terminateSimulation, "terminateSimulation", "fmi3DoStep")
        || adc_null(m, earlyReturn, "earlyReturn", "fmi3DoStep")
        || adc_null(m, lastSuccessfulTime, "lastSuccessfulTime", "fmi3DoStep"))
        return fmi3Error;
    status = adc_do_step(m, currentCommunicationPoint, communicationStepSize);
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
