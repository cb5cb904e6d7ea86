"""FMU ``NeuralController``: the adaptive neural baseline of MODEL.md §6 (controller C).

[gap] A reconstruction after Zhang & Ge (Automatica 2007), whose text we do not have: one
sigmoid network per joint (inputs q1, q2, qd1, qd2, nu_i and a bias), sigma-modified
adaptation, switched off inside the band |s_i| < c_s_i. Outputs ``v1 v2 e1 e2 s1 s2 W_hat1
W_hat2 psi_hat1 psi_hat2`` from the current inputs when read (direct feed-through,
declared). The numerics are :class:`fmu_src.controllers.NeuralLaw`.
"""

from fmu_shell.law import LawSlave
from fmu_src.controllers import NeuralLaw, NeuralParams

_GAP = " [gap: reconstruction of Zhang & Ge 2007]"

_PARAMETERS = tuple((f"{stem}{{i}}", unit, f"joint {{i}}: {what}{_GAP}") for stem, unit, what in (
    ("lambda", "1/s", "sliding-surface slope, > 0"),
    ("k1_", "N.m.s/rad", "linear feedback gain k_i1, >= 0"),
    ("k3_", None, "robustifying gain k_i3, >= 0"),
    ("eta", "rad/s", "width eta_i of tanh(s_i/eta_i), > 0"),
    ("gamma0_", None, "adaptation gain gamma_i0 of psi_hat_i, >= 0"),
    ("c_s", "rad/s", "half-width of the band |s_i| < c_s_i where adaptation is off, >= 0"),
    ("sigma", None, "sigma-modification of psi_hat_i, >= 0"),
)) + (
    ("sigma_w", None, f"sigma-modification of the output weights W_hat, >= 0{_GAP}"),
    ("sigma_v", None, f"sigma-modification of the input weights V_hat, >= 0{_GAP}"),
    ("Gamma_w", None, f"adaptation gain of W_hat (times the identity), >= 0{_GAP}"),
    ("Gamma_v", None, f"adaptation gain of V_hat (times the identity), >= 0{_GAP}"),
)
"""The Real parameters (name, unit, description); ``{i}``: one per joint."""


def _v_dependencies(i):
    """v_i: the network sees q1, q2, qd1, qd2 and nu_i = -yd_i'' + lambda_i*(qd_i - yd_i')."""
    return ("q1", "q2", "qd1", "qd2", f"yd{i}", f"yd{i}_dot", f"yd{i}_ddot")


class NeuralController(LawSlave):
    """Adaptive neural baseline controller, one network per joint."""

    description = ("Adaptive neural baseline controller, reconstructed after Zhang & Ge (2007) "
                   "[gap]; adcosim")
    PARAMS = NeuralParams
    LAW = NeuralLaw

    V_DEPENDENCIES = staticmethod(_v_dependencies)
    STATE_OUTPUTS = (("W_hat{i}", None, "norm of the output weights of the joint {i} network (state)"),
                     ("psi_hat{i}", "N.m", "robust gain psi_hat{i} (state)"))
    REAL_PARAMETERS = _PARAMETERS

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        d = NeuralParams()
        self.integer_parameter("n_hidden", d.n_hidden, "hidden nodes per joint network, 1..1000")
        for i in (1, 2):
            self.integer_parameter(f"seed{i}", getattr(d, f"seed{i}"),
                                   f"seed of random.Random for the initial V_hat of joint {i} "
                                   f"(uniform in [-0.5, 0.5]) [gap]")
