"""FMU ``AdaptiveController``: the direct adaptive controller of MODEL.md §4 (controller A).

Inputs: the ten signals of :data:`fmu_src.controllers.INPUTS`. Outputs ``v1 v2`` (commanded
torques) and the diagnostics ``e1 e2 s1 s2 W_hat1 W_hat2``, evaluated from the current inputs
when read (direct feed-through, declared). The numerics are
:class:`fmu_src.controllers.AdaptiveLaw`.
"""

from fmu_shell.law import LawSlave
from fmu_src.controllers import INPUTS, AdaptiveLaw, AdaptiveParams

_GAP_RHO = " [gap: rho_i2 = c_rho_i*|qd|^2; the paper leaves rho open; default 2*m2*l1*l2]"

_PARAMETERS = (
    ("lambda{i}", "1/s", "sliding-surface slope of joint {i}, > 0"),
    ("gamma1", "N.m", "gamma1 of the robust gain rho = (gamma1 + gamma2*|u1|)/(1 - gamma2*max(1/beta)), >= 0"),
    ("gamma2", "1", "gamma2 of the robust gain rho, >= 0 with gamma2*max(1/beta_i) < 1"),
    ("Omega{i}", None, "adaptation gain of W_hat{i}: dW_hat{i}/dt = Omega{i}*Psi{i}*alpha*s{i}, >= 0"),
    ("K1_{i}", "N.m.s/rad", "feedback gain K1 of joint {i}, >= 0"),
    ("beta{i}", "1", "lower bound beta0 of the input gain of joint {i}, > 0"),
    ("alpha", "N.m.s/rad", "alpha = alpha11 = alpha22, > 0"),
    ("eps_s", "rad/s", "boundary layer of the saturation sat(s, eps_s), > 0"),
    ("tau_bar", "1", "bound of the delay rates dtau/dt <= tau_bar, 0 <= tau_bar < 1"),
    ("W_hat{i}_0", None, "initial adaptive weight W_hat{i}(0)"),
    ("c_rho{i}", None, "coefficient of the delay bound of joint {i}, >= 0 (0 removes Upsilon)" + _GAP_RHO),
    ("eps_Y", "rad/s", "regularization of 1/s_i in Upsilon_i = ... s_i/(s_i^2 + eps_Y^2), > 0 [gap]"),
)
"""The Real parameters (name, unit, description); ``{i}``: one per joint."""


class AdaptiveController(LawSlave):
    """Direct adaptive controller for the delayed, dead-zoned 2-DOF manipulator."""

    description = ("Direct adaptive controller for uncertain MIMO systems with time-varying delay "
                   "and dead-zone inputs (Li, Chen, Fu, Sun); adcosim")
    PARAMS = AdaptiveParams
    LAW = AdaptiveLaw
    V_DEPENDENCIES = staticmethod(lambda i: INPUTS)
    STATE_OUTPUTS = (("W_hat{i}", None, "adaptive weight W_hat{i} (state)"),)
    REAL_PARAMETERS = _PARAMETERS

    def __init__(self, **kwargs):   # a method of this script's own keeps its namespace alive: see LawSlave
        super().__init__(**kwargs)
