"""FMU ``AdaptiveController``: the direct adaptive controller of MODEL.md §4 (controller A).

Inputs: the ten signals of :data:`fmu_src.controllers.INPUTS`. Outputs ``v1 v2`` (commanded
torques) and the diagnostics ``e1 e2 s1 s2 W_hat1 W_hat2``, evaluated from the current inputs
when read (direct feed-through, declared). The numerics are
:class:`fmu_src.controllers.AdaptiveLaw`.
"""

from _adcosim_42e25f38a8a897e6.fmu_shell.law import LawSlave, error_dependencies, state_error_dependencies
from _adcosim_42e25f38a8a897e6.fmu_src.controllers import INPUTS, AdaptiveLaw, AdaptiveParams

_GAP_RHO = " [gap: rho_i2 = c_rho_i*|qd|^2; the paper leaves rho open; default 2*m2*l1*l2]"


class AdaptiveController(LawSlave):
    """Direct adaptive controller for the delayed, dead-zoned 2-DOF manipulator."""

    description = ("Direct adaptive controller for uncertain MIMO systems with time-varying delay "
                   "and dead-zone inputs (Li, Chen, Fu, Sun); adcosim")
    PARAMS = AdaptiveParams
    LAW = AdaptiveLaw

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.real_output("v1", "N.m", "commanded torque of joint 1 (before the dead-zone)", INPUTS)
        self.real_output("v2", "N.m", "commanded torque of joint 2 (before the dead-zone)", INPUTS)
        self.real_output("e1", "rad", "tracking error q1 - yd1", error_dependencies(1))
        self.real_output("e2", "rad", "tracking error q2 - yd2", error_dependencies(2))
        self.real_output("s1", "rad/s", "sliding variable s1 = de1/dt + lambda1*e1", state_error_dependencies(1))
        self.real_output("s2", "rad/s", "sliding variable s2 = de2/dt + lambda2*e2", state_error_dependencies(2))
        self.real_output("W_hat1", None, "adaptive weight W_hat1 (state)")
        self.real_output("W_hat2", None, "adaptive weight W_hat2 (state)")
        d = AdaptiveParams()
        for i in (1, 2):
            self.real_parameter(f"lambda{i}", getattr(d, f"lambda{i}"), "1/s",
                                f"sliding-surface slope of joint {i}, > 0")
        self.real_parameter("gamma1", d.gamma1, "N.m", "gamma1 of the robust gain rho = (gamma1 + gamma2*|u1|)/(1 - gamma2*max(1/beta)), >= 0")
        self.real_parameter("gamma2", d.gamma2, "1", "gamma2 of the robust gain rho, >= 0 with gamma2*max(1/beta_i) < 1")
        for i in (1, 2):
            self.real_parameter(f"Omega{i}", getattr(d, f"Omega{i}"), None,
                                f"adaptation gain of W_hat{i}: dW_hat{i}/dt = Omega{i}*Psi{i}*alpha*s{i}, >= 0")
        for i in (1, 2):
            self.real_parameter(f"K1_{i}", getattr(d, f"K1_{i}"), "N.m.s/rad",
                                f"feedback gain K1 of joint {i}, >= 0")
        for i in (1, 2):
            self.real_parameter(f"beta{i}", getattr(d, f"beta{i}"), "1",
                                f"lower bound beta0 of the input gain of joint {i}, > 0")
        self.real_parameter("alpha", d.alpha, "N.m.s/rad", "alpha = alpha11 = alpha22, > 0")
        self.real_parameter("eps_s", d.eps_s, "rad/s", "boundary layer of the saturation sat(s, eps_s), > 0")
        self.real_parameter("tau_bar", d.tau_bar, "1", "bound of the delay rates dtau/dt <= tau_bar, 0 <= tau_bar < 1")
        for i in (1, 2):
            self.real_parameter(f"W_hat{i}_0", getattr(d, f"W_hat{i}_0"), None,
                                f"initial adaptive weight W_hat{i}(0)")
        for i in (1, 2):
            self.real_parameter(f"c_rho{i}", getattr(d, f"c_rho{i}"), None,
                                f"coefficient of the delay bound of joint {i}, >= 0 (0 removes Upsilon){_GAP_RHO}")
        self.real_parameter("eps_Y", d.eps_Y, "rad/s",
                            "regularization of 1/s_i in Upsilon_i = ... s_i/(s_i^2 + eps_Y^2), > 0 [gap]")
