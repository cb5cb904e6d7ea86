"""FMU ``Reference``: the reference trajectory of MODEL.md §3.

Per joint ``yd = A·sin(ω t + φ) + offset`` with analytic first and second derivatives; the
defaults give the paper's ``yd = (sin t, cos t)``. No inputs; the outputs are evaluated at
the communication time from the step counter. The numerics are
:class:`fmu_src.reference.Reference`.
"""

from _adcosim_b53d4ca88871bec1.fmu_shell import AdcosimSlave
from _adcosim_b53d4ca88871bec1.fmu_src.reference import Reference as ReferenceModel


class Reference(AdcosimSlave):
    """Sinusoidal reference of both joints and its derivatives."""

    description = "Reference trajectory yd_i = A_i sin(omega_i t + phi_i) + offset_i; adcosim"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in (1, 2):
            self.real_output(f"yd{i}", "rad", f"reference angle of joint {i}")
        for i in (1, 2):
            self.real_output(f"yd{i}_dot", "rad/s", f"reference rate of joint {i}")
        for i in (1, 2):
            self.real_output(f"yd{i}_ddot", "rad/s2", f"reference acceleration of joint {i}")
        d = ReferenceModel().flat()
        for i in (1, 2):
            self.real_parameter(f"A{i}", d[f"A{i}"], "rad", f"amplitude of the joint {i} reference")
            self.real_parameter(f"omega{i}", d[f"omega{i}"], "rad/s", f"angular frequency of the joint {i} reference")
            self.real_parameter(f"phi{i}", d[f"phi{i}"], "rad",
                                f"phase of the joint {i} reference" + (" (pi/2: yd2 = cos t)" if i == 2 else ""))
            self.real_parameter(f"offset{i}", d[f"offset{i}"], "rad", f"constant offset of the joint {i} reference")
        self.reference = None

    def _build(self, p):
        self.reference = ReferenceModel.from_flat(p).validate()

    def _outputs(self, t):
        return self.reference.outputs(t)

    def _step(self, t, h):
        pass
