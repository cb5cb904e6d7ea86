"""The shell shared by the three controller slaves: a sampled-data law behind FMI.

A controller slave sets :attr:`LawSlave.PARAMS` and :attr:`LawSlave.LAW` (a parameter
dataclass and a :class:`fmu_src.controllers.SampledDataLaw`), registers its parameters under
the dataclass field names and its outputs in the order of ``LAW.OUTPUTS``. The ten inputs of
:data:`fmu_src.controllers.INPUTS` are registered here, consecutively, so the law reads them
as one slice of the value list.

Semantics (MODEL.md §7): outputs are the law's ``output(x)`` for the current inputs and
states, evaluated when read (once per change of inputs or states); ``do_step(t_k, H)``
advances the adaptive states by forward Euler with the inputs of ``t_k``.
"""

from dataclasses import fields

from fmu_src.controllers import INPUTS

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


def sliding_dependencies(i):
    """Inputs of ``s_i = (qd_i − yd_i') + λ_i (q_i − yd_i)``."""
    return (f"q{i}", f"qd{i}", f"yd{i}", f"yd{i}_dot")


class LawSlave(AdcosimSlave):
    """A controller FMU around one sampled-data control law."""

    PARAMS = None
    LAW = None

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in INPUTS:
            unit, description = INPUT_UNITS[name]
            self.real_input(name, 0.0, unit, description)
        self._x = self.block(INPUTS)
        self.law = None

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
