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

import re
from dataclasses import dataclass

from .controllers import AdaptiveLaw, AdaptiveParams, NeuralLaw, NeuralParams, PDLaw, PDParams
from .deadzone import DeadZone
from .plant import ManipulatorParams
from .reference import Reference
from .transport_delay import TransportDelayParams

__all__ = ["Model", "MODELS", "CATALOG", "PARAMETERS", "CONTROLLERS", "ELEMENT_MODELS", "SHAPES", "parameters_of", "family_of",
           "shaped_identifier"]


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
    family : str
        ``"plant"``, ``"controller"``, ``"reference"`` or ``"element"`` (an FMU form of a
        connection element).
    element : str or None
        The connection element type (``orchestration.cosim.elements.ELEMENTS``) this FMU is
        the exported form of (SSP/OSP export, the loop's dead-zones).
    python_only : str or None
        Why the model has no standalone (C) build; None: it has one.
    standalone_in_selection : bool
        Whether a ``--standalone`` selection puts the standalone build in place of the Python
        FMU (False: a connection element whose expressions the build would fix).
    string_variants : tuple of str
        String parameters whose every allowed value is built (standalone variants).
    fixed_grid : bool
        The FMU fixes its internal grid at the first step (pythonfmu's
        ``canHandleVariableCommunicationStepSize`` off): later steps must be multiples of it.
    core : str or None
        The monolithic reference's core of a model that is not a controller (controllers run
        their ``law``); None: the monolithic reference refuses it.
    short, color : str or None
        A controller's short name (figure annotations, the report's claims) and colour.
    weight : str or None
        What a controller's output ``W_hat{i}`` is (a figure quantity), None if it has none.
    """

    identifier: str
    script: str
    parameters: type
    law: type | None = None
    controller: str | None = None
    label: str | None = None
    family: str = "controller"
    element: str | None = None
    python_only: str | None = None
    standalone_in_selection: bool = True
    string_variants: tuple = ()
    fixed_grid: bool = False
    core: str | None = None
    short: str | None = None
    color: str | None = None
    weight: str | None = None


MODELS = (
    Model("Manipulator", "plant_fmu/adcosim_manipulator.py", ManipulatorParams, family="plant",
          string_variants=("dynamics_form", "delay_source"), fixed_grid=True, core="plant"),
    Model("DeadZone", "plant_fmu/adcosim_deadzone.py", DeadZone, family="element", element="deadzone",
          core="deadzone"),
    Model("AdaptiveController", "controller_fmu/adcosim_adaptive.py", AdaptiveParams,
          AdaptiveLaw, "adaptive", "direct adaptive (A)", short="A", color="#1f4e9c", weight="W_hat"),
    Model("PDController", "controller_fmu/adcosim_pd.py", PDParams, PDLaw, "pd", "PD (B)", short="PD",
          color="#c0392b"),
    Model("NeuralController", "controller_fmu/adcosim_neural.py", NeuralParams, NeuralLaw,
          "neural", "adaptive neural (C)", python_only="its law stays Python-only", short="neural",
          color="#e08a00", weight="W_hat_norm"),
    Model("Reference", "controller_fmu/adcosim_reference.py", Reference, family="reference", core="reference"),
    Model("TransportDelay", "plant_fmu/adcosim_transport_delay.py", TransportDelayParams, family="element",
          element="delay", standalone_in_selection=False, fixed_grid=True, core="transport_delay"),
)
"""Every adcosim FMU, in build order."""

CATALOG = {m.identifier: m for m in MODELS}
"""Model identifier -> :class:`Model`."""

PARAMETERS = {m.identifier: m.parameters for m in MODELS}
"""Model identifier -> the core's parameter class of that model."""

CONTROLLERS = {m.controller: m for m in MODELS if m.controller is not None}
"""``--controller`` name -> :class:`Model`, in catalog order."""

ELEMENT_MODELS = {m.element: m.identifier for m in MODELS if m.element is not None}
"""Connection element type -> the model identifier of its FMU form (``deadzone``, ``delay``)."""

SHAPES = {"adaptive": ("AdaptiveController", "controller"), "pd": ("PDController", "controller"),
          "plant": ("DelayedPlant", "plant"), "reference": ("ShapedReference", "reference")}
"""Shape kind (``fmu = {shape = ...}``) -> (model identifier stem, family): a shaped FMU is
``<stem>_m<M>_n<N>[_l...]``, not a catalog entry (``orchestration.build.shapes``)."""

_SHAPED = re.compile(r"^(" + "|".join(stem for stem, _ in SHAPES.values()) + r")_m(\d+)_n(\d+)(?:_l(\d+(?:x\d+)*))?$")


def shaped_identifier(identifier: str):
    """``(shape kind, m, n, regressor lengths text or None)`` of a shaped FMU's model
    identifier, None for any other."""
    match = _SHAPED.match(identifier)
    if match is None:
        return None
    kind = next(k for k, (stem, _) in SHAPES.items() if stem == match[1])
    return kind, int(match[2]), int(match[3]), match[4]


def family_of(identifier: str) -> str | None:
    """The family of a catalog or shaped model identifier (``"plant"``, ``"controller"``,
    ``"reference"``, ``"element"``), None for an FMU adcosim does not know."""
    model = CATALOG.get(identifier)
    if model is not None:
        return model.family
    shaped = shaped_identifier(identifier)
    return SHAPES[shaped[0]][1] if shaped else None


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
