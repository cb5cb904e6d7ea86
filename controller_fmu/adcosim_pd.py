"""FMU ``PDController``: the PD baseline of MODEL.md §5 (controller B), ``v = −Kp∘e − Kd∘ė``.

Outputs ``v1 v2 e1 e2`` from the current inputs when read (direct feed-through, declared).
The numerics are :class:`fmu_src.controllers.PDLaw`.
"""

from fmu_shell.law import LawSlave, error_dependencies, state_error_dependencies
from fmu_src.controllers import PDLaw, PDParams


class PDController(LawSlave):
    """PD control of both joints with the paper's gains."""

    description = "PD baseline v = -Kp*e - Kd*de/dt (Li, Chen, Fu, Sun comparison); adcosim"
    PARAMS = PDParams
    LAW = PDLaw

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.real_output("v1", "N.m", "commanded torque of joint 1 (before the dead-zone)", state_error_dependencies(1))
        self.real_output("v2", "N.m", "commanded torque of joint 2 (before the dead-zone)", state_error_dependencies(2))
        self.real_output("e1", "rad", "tracking error q1 - yd1", error_dependencies(1))
        self.real_output("e2", "rad", "tracking error q2 - yd2", error_dependencies(2))
        d = PDParams()
        for i in (1, 2):
            self.real_parameter(f"Kp{i}", getattr(d, f"Kp{i}"), "N.m/rad", f"proportional gain of joint {i}, >= 0")
        for i in (1, 2):
            self.real_parameter(f"Kd{i}", getattr(d, f"Kd{i}"), "N.m.s/rad", f"derivative gain of joint {i}, >= 0")
