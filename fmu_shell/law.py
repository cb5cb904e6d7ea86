"""The shell shared by the three controller slaves: a sampled-data law behind FMI.

A controller slave sets :attr:`LawSlave.PARAMS` and :attr:`LawSlave.LAW` (a parameter
dataclass and a :class:`fmu_src.controllers.SampledDataLaw`) and declares its outputs and
parameters as class constants (:attr:`LawSlave.STATE_OUTPUTS`, ...), which are registered here
under the dataclass field names and in the order of ``LAW.OUTPUTS``. The ten inputs of
:data:`fmu_src.controllers.INPUTS` are registered here, consecutively, so the law reads them
as one slice of the value list.

Semantics (MODEL.md §7): outputs are the law's ``output(x)`` for the current inputs and
states, evaluated when read (once per change of inputs or states); ``do_step(t_k, H)``
advances the adaptive states by forward Euler with the inputs of ``t_k``.

:class:`ShapedAdaptiveController` and :class:`ShapedPDController` are the general laws of
:mod:`fmu_src.general` for a shape fixed by class constants (``M`` channels, order ``N``,
regressor lengths from ``REGRESSOR``); a shaped FMU's slave script is a two-line subclass
written by :mod:`orchestration.build.shapes`.
"""

from dataclasses import fields

from fmu_src.controllers import INPUTS
from fmu_src.general import (
    GeneralAdaptiveLaw,
    GeneralAdaptiveParams,
    GeneralPDLaw,
    GeneralPDParams,
    Shape,
    reference_name,
    split_regressor,
    state_name,
    weight_suffixes,
)

from .design import ShapedConstants, register_constants
from .slave import AdcosimSlave

INPUT_UNITS = {
    "q1": ("rad", "joint 1 angle"),
    "q2": ("rad", "joint 2 angle"),
    "qd1": ("rad/s", "joint 1 rate"),
    "qd2": ("rad/s", "joint 2 rate"),
    "yd1": ("rad", "reference angle of joint 1"),
    "yd2": ("rad", "reference angle of joint 2"),
    "yd1_dot": ("rad/s", "reference rate of joint 1"),
    "yd2_dot": ("rad/s", "reference rate of joint 2"),
    "yd1_ddot": ("rad/s2", "reference acceleration of joint 1"),
    "yd2_ddot": ("rad/s2", "reference acceleration of joint 2"),
}
"""Unit and description of each controller input."""


def error_dependencies(i):
    """Inputs of ``e_i = q_i − yd_i``."""
    return (f"q{i}", f"yd{i}")


def state_error_dependencies(i):
    """Inputs of ``e_i`` and ``ė_i``: those of the sliding variable ``s_i = ė_i + λ_i e_i`` and of
    the PD command ``v_i = −Kp_i e_i − Kd_i ė_i``."""
    return (f"q{i}", f"qd{i}", f"yd{i}", f"yd{i}_dot")


class LawSlave(AdcosimSlave):
    """A controller FMU around one sampled-data control law.

    A controller of the arm declares its variables as class constants and registers them here:
    the arm outputs (``V_DEPENDENCIES``, ``SLIDING``), then its ``STATE_OUTPUTS`` and its
    ``REAL_PARAMETERS`` (rows ``(name, unit, description)``, ``{i}`` one per joint).

    A slave script's class still defines a method of its own (an ``__init__`` that only calls
    this one will do): pythonfmu's runtime runs the script again at each instantiation and
    releases its module namespace once too often, and the functions the script defines hold it
    (a script without one crashes the host at its second instance).
    """

    PARAMS = None
    LAW = None
    V_DEPENDENCIES = None
    """``i -> input names`` that ``v_i`` is fed through from (None: no arm outputs, as in the
    shaped controllers, which register their own)."""
    SLIDING = True
    """Whether the arm outputs include the sliding variables ``s1 s2``."""
    STATE_OUTPUTS = ()
    """Rows ``(name, unit, description)`` of the outputs after the arm's (the law's states)."""
    REAL_PARAMETERS = ()
    """Rows ``(name, unit, description)`` of the Real parameters."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._x = self.block(self._register_inputs())
        self.law = None
        if self.V_DEPENDENCIES is not None:
            self._register_arm_outputs(self.V_DEPENDENCIES, self.SLIDING)
            for pattern, unit, what in self.STATE_OUTPUTS:
                for i in (1, 2) if "{i}" in pattern else (None,):
                    self.real_output(pattern.format(i=i), unit, what.format(i=i))
            self._register_real_parameters(self.REAL_PARAMETERS)

    def _register_inputs(self):
        """Register the law's inputs, consecutively; their names in order."""
        for name in INPUTS:
            unit, description = INPUT_UNITS[name]
            self.real_input(name, 0.0, unit, description)
        return INPUTS

    def _register_arm_outputs(self, v_dependencies, sliding=True):
        """The outputs every law of the arm begins with, in this order: ``v1 v2`` (commanded
        torques, N·m, fed through from ``v_dependencies(i)``), ``e1 e2`` and, if ``sliding``,
        the sliding variables ``s1 s2``."""
        for i in (1, 2):
            self.real_output(f"v{i}", "N.m", f"commanded torque of joint {i} (before the dead-zone)", v_dependencies(i))
        for i in (1, 2):
            self.real_output(f"e{i}", "rad", f"tracking error q{i} - yd{i}", error_dependencies(i))
        for i in (1, 2) if sliding else ():
            self.real_output(f"s{i}", "rad/s", f"sliding variable s{i} = de{i}/dt + lambda{i}*e{i}",
                             state_error_dependencies(i))

    def _register_real_parameters(self, rows):
        """Real parameters from ``(name, unit, description)`` rows, defaults from ``PARAMS()``; a
        name with ``{i}`` stands for one per joint (1, then 2), ``{i}`` filled in the text too."""
        defaults = self.PARAMS()
        for pattern, unit, what in rows:
            for i in (1, 2) if "{i}" in pattern else (None,):
                name = pattern.format(i=i)
                self.real_parameter(name, getattr(defaults, name), unit, what.format(i=i))

    def _check_registration(self):
        """The registered parameters and outputs must match the law's (called at build)."""
        expected = [f.name for f in fields(self.PARAMS)]
        if sorted(self._parameter_names) != sorted(expected):
            raise RuntimeError(f"{self.modelName}: parameters {self._parameter_names} != {expected}")
        outputs = [self.vars[vr].name for vr in self._output_vr_list]
        if tuple(outputs) != tuple(self.LAW.OUTPUTS):
            raise RuntimeError(f"{self.modelName}: outputs {outputs} != {self.LAW.OUTPUTS}")

    def _build(self, params):
        self._check_registration()
        self.law = self.LAW(self.PARAMS(**params))

    def _outputs(self, t):
        return self.law.output(self._store[self._x])

    def _step(self, t, h):
        self.law.update(self._store[self._x], h)

    def _core_state(self):
        return self.law.get_state()

    def _set_core_state(self, state):
        self.law.set_state(state)


# -- shaped controllers: m channels, order n (MODEL.md §8) ----------------------------------------

class ShapedLawSlave(ShapedConstants, LawSlave):
    """A general law for the shape of the class constants ``M``, ``N`` and ``REGRESSOR``.

    Inputs ``y1 .. yM, y1_d1 …`` (the states x_1 .. x_N, block by block) and ``yd1 .. ydM,
    yd1_d1 … yd1_dN …`` (the reference and N derivatives); units are the user's plant's, so
    none are declared.
    """

    REGRESSOR = None
    """Default regressor per channel, ``"expr; expr"`` (None: ``"1"``); its lengths are fixed."""

    @classmethod
    def shape(cls):
        regressor = cls.REGRESSOR or ("1",) * cls.M
        return Shape(cls.M, cls.N, tuple(len(split_regressor(text)) for text in regressor)).validate()

    def _register_inputs(self):
        m, n = self.M, self.N
        names = []
        for k in range(n):
            for i in range(1, m + 1):
                names.append(state_name(i, k))
                what = "output" if k == 0 else f"derivative {k} of the output"
                self.real_input(names[-1], 0.0, None, f"channel {i}: {what} y{i} (state x_{k + 1})")
        for k in range(n + 1):
            for i in range(1, m + 1):
                names.append(reference_name(i, k))
                what = "reference" if k == 0 else f"derivative {k} of the reference"
                self.real_input(names[-1], 0.0, None, f"channel {i}: {what} yd{i}")
        return tuple(names)

    def _channel_dependencies(self, i, order):
        """Inputs ``y_i .. y_i^(order−1)`` and ``yd_i .. yd_i^(order−1)`` of channel ``i``."""
        return tuple(state_name(i, k) for k in range(order)) + tuple(reference_name(i, k) for k in range(order))

    def _check_registration(self):
        expected = list(self._defaults().flat())
        if sorted(self._parameter_names) != sorted(expected):
            raise RuntimeError(f"{self.modelName}: parameters {self._parameter_names} != {expected}")

    def _build(self, params):
        self._check_registration()
        self.law = self.LAW(self.PARAMS.from_flat(self.shape(), params))


class ShapedAdaptiveController(ShapedLawSlave):
    """Controller A (the direct adaptive controller) for M channels of order N."""

    description = ("Direct adaptive controller for uncertain MIMO systems of order n with time-varying "
                   "delay and dead-zone inputs (Li, Chen, Fu, Sun), general shape; adcosim")
    PARAMS = GeneralAdaptiveParams
    LAW = GeneralAdaptiveLaw

    def _defaults(self):
        shape = self.shape()
        return GeneralAdaptiveParams(shape, regressor=tuple(self.REGRESSOR or ("1",) * self.M),
                                     constants=tuple(self.PARAMETERS))

    def _build(self, params):
        self._check_registration()
        self.law = self.LAW(self.PARAMS.from_flat(self.shape(), params, self.PARAMETERS))

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        m, n = self.M, self.N
        shape = self.shape()
        inputs = tuple(self._input_names)
        rng = range(1, m + 1)
        for i in rng:
            self.real_output(f"v{i}", None, f"command of channel {i} (before the dead-zone)", inputs)
        for i in rng:
            self.real_output(f"e{i}", None, f"tracking error e{i} = y{i} - yd{i}", self._channel_dependencies(i, 1))
        for i in rng:
            self.real_output(f"s{i}", None, f"sliding variable s{i} = e{i}^(n-1) + lambda{i}_1 e{i}^(n-2) + ...",
                             self._channel_dependencies(i, n))
        for i, l in zip(rng, shape.lengths):
            for j, suffix in enumerate(weight_suffixes(i, l), start=1):
                self.real_output(f"W_hat{suffix}", None, f"adaptive weight {j} of channel {i} (state)")
        d = self._defaults().flat()
        for i in rng:
            for k in range(1, n):
                name = f"lambda{i}_{k}"
                self.real_parameter(name, d[name], None,
                                    f"channel {i}: coefficient of e{i}^(n-1-{k}) in s{i}; > 0, Hurwitz")
        for i in rng:
            self.real_parameter(f"K1_{i}", d[f"K1_{i}"], None, f"feedback gain K1 of channel {i}, >= 0")
            self.real_parameter(f"beta{i}", d[f"beta{i}"], "1", f"lower bound beta of the input gain of channel {i}, > 0")
        for i, l in zip(rng, shape.lengths):
            for j, suffix in enumerate(weight_suffixes(i, l), start=1):
                self.real_parameter(f"Omega{suffix}", d[f"Omega{suffix}"], None,
                                    f"adaptation gain of W_hat{suffix} (diagonal of Omega_{i}), >= 0")
                self.real_parameter(f"W_hat{suffix}_0", d[f"W_hat{suffix}_0"], None,
                                    f"initial adaptive weight W_hat{suffix}(0)")
        self.real_parameter("gamma1", d["gamma1"], None, "gamma1 of the robust gain rho, >= 0")
        self.real_parameter("gamma2", d["gamma2"], "1", "gamma2 of rho, >= 0 with gamma2*max(1/beta_i) < 1")
        self.real_parameter("alpha", d["alpha"], None, "alpha = alpha_ii of every channel, > 0")
        self.real_parameter("eps_s", d["eps_s"], None, "boundary layer of sat(s, eps_s), > 0")
        self.real_parameter("tau_bar", d["tau_bar"], "1", "bound of the delay rates dtau/dt <= tau_bar, 0 <= tau_bar < 1")
        self.real_parameter("eps_Y", d["eps_Y"], None,
                            "regularization of 1/s_i in Upsilon_i = ... s_i/(s_i^2 + eps_Y^2), > 0 [gap]")
        measured = ", ".join(state_name(i, k) for k in range(n - 1) for i in rng)
        for i, l in zip(rng, shape.lengths):
            self.string_parameter(f"Phi{i}", d[f"Phi{i}"],
                                  f"regressor Phi_B{i} of channel {i}: {l} expression(s) of {measured} separated "
                                  f"by ';' (bd_{i}{i} = W_{i}^T Phi_B{i}); its time derivative is taken exactly")
        for i in rng:
            for k in range(1, n + 1):
                block = ", ".join(state_name(j, k - 1) for j in rng)
                self.string_parameter(f"rho{i}_{k}", d[f"rho{i}_{k}"],
                                      f"bound rho_{i}{k} of the delayed term, an expression of {block} (block x_{k}); "
                                      "0: none [gap: the paper leaves rho open]")
        register_constants(self)


class ShapedPDController(ShapedLawSlave):
    """PD, ``v_i = -sum_k Kp_ik e_i^(k)``, for M channels of order N."""

    description = "PD baseline v_i = -sum_k Kp_ik e_i^(k), general shape (Li, Chen, Fu, Sun comparison); adcosim"
    PARAMS = GeneralPDParams
    LAW = GeneralPDLaw

    def _defaults(self):
        return GeneralPDParams(self.shape())

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        m, n = self.M, self.N
        rng = range(1, m + 1)
        for i in rng:
            self.real_output(f"v{i}", None, f"command of channel {i} (before the dead-zone)",
                             self._channel_dependencies(i, n))
        for i in rng:
            self.real_output(f"e{i}", None, f"tracking error e{i} = y{i} - yd{i}", self._channel_dependencies(i, 1))
        d = self._defaults().flat()
        for i in rng:
            for k in range(n):
                self.real_parameter(f"Kp{i}_{k}", d[f"Kp{i}_{k}"], None,
                                    f"channel {i}: gain on the error derivative e{i}^({k}), >= 0")
