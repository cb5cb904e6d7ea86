"""Shaped slaves of the plant class and of the reference (MODEL.md §8): m, n as class constants.

A shaped FMU's slave script (written by :mod:`orchestration.build.shapes`) subclasses
:class:`ShapedPlant` or :class:`ShapedReferenceSlave` and sets ``M`` and ``N``. The numerics
are :class:`fmu_src.general_plant.GeneralPlant` and
:class:`fmu_src.general_plant.ShapedReferenceParams`; these slaves register variables and
delegate. The expressions are String parameters, compiled and checked at
``fmi2ExitInitializationMode``: a bad one is refused with a logged message naming the
parameter, the expression and the problem.
"""

from fmu_src.general import state_name
from fmu_src.general_plant import (
    GeneralPlant,
    GeneralPlantParams,
    ShapedReferenceParams,
    delayed_names,
    initial_name,
)

from .design import ShapedConstants, register_constants
from .plant import PlantSlave
from .slave import AdcosimSlave


class ShapedPlant(ShapedConstants, PlantSlave):
    """A delayed plant of the class, ``B(x)·y^(n) = F(x(t − τ)) + D(x, t) + u``, M channels, order N."""

    description = ("Uncertain MIMO plant of order n with time-varying state delays, "
                   "B(x) dx_n/dt = F(x(t - tau(t))) + D(x, t) + u (Li, Chen, Fu, Sun class); adcosim")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        m, n = self.M, self.N
        rng = range(1, m + 1)
        for i in rng:
            self.real_input(f"u{i}", 0.0, None, f"input of channel {i} (after the dead-zone)")
        for name in delayed_names(m, n):
            self.real_input(name, 0.0, None, f"delayed state {name[:-4]}(t - tau_k(t)); read only if "
                            "delay_source = external")
        for k in range(n):
            for i in rng:
                self.real_output(state_name(i, k), None, f"channel {i}: " + ("output y" if k == 0 else
                                 f"derivative {k} of y") + f"{i} (state x_{k + 1})")
        d = GeneralPlantParams.defaults(m, n)
        for k in range(n):
            for i in rng:
                self.real_parameter(initial_name(i, k), d[initial_name(i, k)], None,
                                    f"initial {state_name(i, k)}; also the history before the start [gap]")
        for k in range(1, n + 1):
            self.real_parameter(f"tau{k}_max", d[f"tau{k}_max"], "s",
                                f"bound of the delay tau{k} of block x_{k}; sizes the history [gap]")
        self.real_parameter("max_step", d["max_step"], "s", "upper bound of the internal RK4 step, > 0 [gap]")
        states = ", ".join(state_name(i, k) for k in range(n) for i in rng)
        for i in rng:
            for j in range(i, m + 1):
                self.string_parameter(f"B{i}_{j}", d[f"B{i}_{j}"],
                                      f"B(x)[{i},{j}] (= [{j},{i}]; symmetric positive definite), expression of "
                                      f"{states}, t [gap: the syntax]")
        for i in rng:
            self.string_parameter(f"F{i}", d[f"F{i}"], f"F_{i}, expression of the delayed states "
                                  f"{', '.join(delayed_names(m, n))}")
        for i in rng:
            self.string_parameter(f"D{i}", d[f"D{i}"], f"disturbance D_{i}, expression of {states}, t")
        for k in range(1, n + 1):
            self.string_parameter(f"tau{k}", d[f"tau{k}"],
                                  f"delay tau{k}(t) of block x_{k} in F (s), expression of t, "
                                  f"0 <= tau{k} <= tau{k}_max")
        self.string_parameter("delay_source", d["delay_source"],
                              "internal: delayed states from the plant's own history; external: from the inputs "
                              "..._del [gap]")
        register_constants(self)
        self._u = self.block(tuple(f"u{i}" for i in rng))
        self._delayed = self.block(delayed_names(m, n))
        self.plant = None

    def _make_plant(self, p):
        return GeneralPlant(GeneralPlantParams.from_flat(self.M, self.N, p, self.PARAMETERS), t0=self.time)


class ShapedReferenceSlave(ShapedConstants, AdcosimSlave):
    """Per channel ``yd_i = A_i·sin(ω_i t + φ_i) + offset_i`` and its N derivatives."""

    description = "Reference yd_i = A_i sin(omega_i t + phi_i) + offset_i and n derivatives, M channels; adcosim"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        m, n = self.M, self.N
        for name in ShapedReferenceParams.names(m, n):
            self.real_output(name, None, f"reference {name}")
        for name, value in ShapedReferenceParams.defaults(m).items():
            self.real_parameter(name, value, "rad/s" if name.startswith("omega") else
                                ("rad" if name.startswith("phi") else None), f"reference parameter {name}")
        self.reference = None

    def _build(self, p):
        self.reference = ShapedReferenceParams.from_flat(self.M, self.N, p).validate()

    def _outputs(self, t):
        return self.reference.outputs(t)

    def _step(self, t, h):
        pass
