"""FMU ``PDController``: the PD baseline of MODEL.md §5 (controller B), ``v = −Kp∘e − Kd∘ė``.

Outputs ``v1 v2 e1 e2`` from the current inputs when read (direct feed-through, declared).
The numerics are :class:`fmu_src.controllers.PDLaw`.
"""

from fmu_shell.law import LawSlave, state_error_dependencies
from fmu_src.controllers import PDLaw, PDParams


class PDController(LawSlave):
    """PD control of both joints with the paper's gains."""

    description = "PD baseline v = -Kp*e - Kd*de/dt (Li, Chen, Fu, Sun comparison); adcosim"
    PARAMS = PDParams
    LAW = PDLaw
    V_DEPENDENCIES = staticmethod(state_error_dependencies)
    SLIDING = False
    REAL_PARAMETERS = (("Kp{i}", "N.m/rad", "proportional gain of joint {i}, >= 0"),
                       ("Kd{i}", "N.m.s/rad", "derivative gain of joint {i}, >= 0"))

    def __init__(self, **kwargs):   # a method of this script's own keeps its namespace alive: see LawSlave
        super().__init__(**kwargs)
