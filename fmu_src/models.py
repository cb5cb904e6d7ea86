"""Registry: FMU model identifier -> the core's parameter class of that model.

Every entry has ``from_flat(values)`` (FMU parameter names -> parameters, defaults for the
missing ones), ``flat()`` (the reverse) and ``validate()``, so the FMI shells, the monolithic
reference and the scenario checks build and validate a model's parameters the same way.
"""

from .controllers import AdaptiveParams, NeuralParams, PDParams
from .deadzone import DeadZone
from .plant import ManipulatorParams
from .reference import Reference
from .transport_delay import TransportDelayParams

PARAMETERS = {
    "Manipulator": ManipulatorParams,
    "DeadZone": DeadZone,
    "Reference": Reference,
    "AdaptiveController": AdaptiveParams,
    "PDController": PDParams,
    "NeuralController": NeuralParams,
    "TransportDelay": TransportDelayParams,
}


def parameters_of(model_identifier, values):
    """Validated parameters of ``model_identifier`` from FMU parameter names and values.

    Raises
    ------
    fmu_src.errors.ParameterError
        For a value out of range.
    KeyError
        For an unknown model identifier or parameter name.
    """
    return PARAMETERS[model_identifier].from_flat(values).validate()
