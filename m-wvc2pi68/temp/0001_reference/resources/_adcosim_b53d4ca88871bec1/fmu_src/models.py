"""The catalog of adcosim models: one entry per FMU, from which every list of models derives.

Each :class:`Model` says, for one FMU model identifier, which slave script builds it, which
parameter class of the core it takes (``from_flat(values)`` in FMU parameter names, ``flat()``,
``validate()``), which sampled-data law it wraps (controllers), and, for a controller, its
``--controller`` name and its legend label. The build (``orchestration.build.FMU_SCRIPTS``),
the scenario loader (built-in FMUs, controller choices), the monolithic reference (laws), the
studies (labels), the CLI (choices) and :data:`PARAMETERS` all read :data:`MODELS`; adding a
model is adding one entry here.

Standard library only: this module is also carried inside the FMUs (``resources/fmu_src``).
"""

from dataclasses import dataclass

from .controllers import AdaptiveLaw, AdaptiveParams, NeuralLaw, NeuralParams, PDLaw, PDParams
from .deadzone import DeadZone
from .plant import ManipulatorParams
from .reference import Reference
from .transport_delay import TransportDelayParams

__all__ = ["Model", "MODELS", "CATALOG", "PARAMETERS", "CONTROLLERS", "parameters_of"]


@dataclass(frozen=True)
class Model:
    """One FMU of the catalog.

    Parameters
    ----------
    identifier : str
        FMI model identifier (``<identifier>.fmu``, the slave class name).
    script : str
        The slave script, relative to the project root (``/``-separated).
    parameters : type
        The core's parameter class (``from_flat``, ``flat``, ``validate``).
    law : type or None
        The :class:`fmu_src.controllers.SampledDataLaw` a controller wraps.
    controller : str or None
        The ``--controller`` name of a controller (``None``: not a controller).
    label : str or None
        Legend label of a controller in figures and reports.
    """

    identifier: str
    script: str
    parameters: type
    law: type | None = None
    controller: str | None = None
    label: str | None = None


MODELS = (
    Model("Manipulator", "plant_fmu/adcosim_manipulator.py", ManipulatorParams),
    Model("DeadZone", "plant_fmu/adcosim_deadzone.py", DeadZone),
    Model("AdaptiveController", "controller_fmu/adcosim_adaptive.py", AdaptiveParams,
          AdaptiveLaw, "adaptive", "direct adaptive (A)"),
    Model("PDController", "controller_fmu/adcosim_pd.py", PDParams, PDLaw, "pd", "PD (B)"),
    Model("NeuralController", "controller_fmu/adcosim_neural.py", NeuralParams, NeuralLaw,
          "neural", "adaptive neural (C)"),
    Model("Reference", "controller_fmu/adcosim_reference.py", Reference),
    Model("TransportDelay", "plant_fmu/adcosim_transport_delay.py", TransportDelayParams),
)
"""Every adcosim FMU, in build order."""

CATALOG = {m.identifier: m for m in MODELS}
"""Model identifier -> :class:`Model`."""

PARAMETERS = {m.identifier: m.parameters for m in MODELS}
"""Model identifier -> the core's parameter class of that model."""

CONTROLLERS = {m.controller: m for m in MODELS if m.controller is not None}
"""``--controller`` name -> :class:`Model`, in catalog order."""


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
