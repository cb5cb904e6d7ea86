"""Cost of one evaluation of controller A: the general core against the specialised 2-DOF law.

One evaluation is what a communication point costs the law: ``output(x)`` then
``update(x, H)`` with the same inputs (MODEL.md §7). Measured side by side, interleaved, on
the same varying inputs:

``specialised``
    The 2-DOF law as it was written before the general core (kept here, :class:`Specialised`,
    the same code as the commit before; it computed the signals twice per point).
``general m=2``
    :class:`fmu_src.controllers.AdaptiveLaw`: the general core with the paper's expressions
    (what the ``AdaptiveController`` FMU runs).
``general m=3, m=6``
    :class:`fmu_src.general.GeneralAdaptiveLaw`, n = 2, regressor ``cos(y_(i+1)) + 2`` per
    channel and the bound ``c·‖ẏ‖²``: the cost grows with m.

Target: general m=2 <= 1.5x specialised.

Usage::

    python benchmarks/bench_general.py [--points N] [--repeat R]
"""

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_src.controllers import AdaptiveLaw, AdaptiveParams, sat, sgn  # noqa: E402
from fmu_src.general import GeneralAdaptiveLaw, GeneralAdaptiveParams, Shape, state_name  # noqa: E402

H = 1e-3


class Specialised:
    """The specialised 2-DOF law of before (signals computed in output and again in update)."""

    def __init__(self, p):
        self.p = p
        self.W = [p.W_hat1_0, p.W_hat2_0]

    def _signals(self, x):
        p = self.p
        q1, q2, qd1, qd2, yd1, yd2, yd1_dot, yd2_dot, yd1_ddot, yd2_ddot = x
        lam1, lam2 = p.lambda1, p.lambda2
        e1, e2 = q1 - yd1, q2 - yd2
        ed1, ed2 = qd1 - yd1_dot, qd2 - yd2_dot
        s1, s2 = ed1 + lam1 * e1, ed2 + lam2 * e2
        nu1, nu2 = -yd1_ddot + lam1 * ed1, -yd2_ddot + lam2 * ed2
        phi1 = math.cos(q2) + 2.0
        phi2 = 1.0 + 0.5 * math.sin(q1)
        phid1 = -math.sin(q2) * qd2
        phid2 = 0.5 * math.cos(q1) * qd1
        return e1, e2, s1, s2, phi1 * nu1 + 0.5 * phid1 * s1, phi2 * nu2 + 0.5 * phid2 * s2

    def output(self, x):
        p = self.p
        e1, e2, s1, s2, psi1, psi2 = self._signals(x)
        W1, W2 = self.W
        rate2 = x[2] * x[2] + x[3] * x[3]
        r1 = (p.c_rho1 * rate2) ** 2
        r2 = (p.c_rho2 * rate2) ** 2
        scale = 2.0 * (1.0 - p.tau_bar) * p.alpha
        ups1 = r1 / scale * s1 / (s1 * s1 + p.eps_Y * p.eps_Y)
        ups2 = r2 / scale * s2 / (s2 * s2 + p.eps_Y * p.eps_Y)
        half_m_alpha = 0.5 * 2 * p.alpha
        u1_1 = -((p.K1_1 + half_m_alpha) * abs(s1) + abs(W1 * psi1) + abs(ups1)) / p.beta1
        u1_2 = -((p.K1_2 + half_m_alpha) * abs(s2) + abs(W2 * psi2) + abs(ups2)) / p.beta2
        rho = (p.gamma1 + p.gamma2 * math.sqrt(u1_1 * u1_1 + u1_2 * u1_2)) / p.rho_denominator
        sat1, sat2 = sat(s1, s2, p.eps_s)
        return (sgn(s1) * u1_1 - sat1 * rho / p.beta1, sgn(s2) * u1_2 - sat2 * rho / p.beta2, e1, e2, s1, s2, W1, W2)

    def update(self, x, step):
        p = self.p
        _, _, s1, s2, psi1, psi2 = self._signals(x)
        W = self.W
        self.W = [W[0] + step * (p.Omega1 * psi1 * p.alpha * s1), W[1] + step * (p.Omega2 * psi2 * p.alpha * s2)]


def general_law(m):
    rate = " + ".join(f"{state_name(i, 1)}*{state_name(i, 1)}" for i in range(1, m + 1))
    return GeneralAdaptiveLaw(GeneralAdaptiveParams(
        Shape(m, 2), regressor=tuple(f"cos({state_name(i % m + 1, 0)}) + 2" for i in range(1, m + 1)),
        bounds=tuple(("0", f"1.92*({rate})") for _ in range(m)), beta=(1.1,) * m))


def inputs(m, points):
    """Varying inputs (states and reference) of an m-channel, n = 2 controller."""
    size = 5 * m
    return [tuple(0.5 * math.sin(0.001 * k + 0.7 * j) for j in range(size)) for k in range(points)]


def time_law(law, xs, repeat):
    best = math.inf
    for _ in range(repeat):
        output, update = law.output, law.update
        tic = time.perf_counter()
        for x in xs:
            output(x)
            update(x, H)
        best = min(best, time.perf_counter() - tic)
    return best / len(xs) * 1e6


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    xs2 = inputs(2, args.points)
    p = AdaptiveParams()
    rows = {}
    for _ in range(args.repeat):   # interleaved, best of each
        for label, make, xs in (("specialised", lambda: Specialised(p), xs2), ("general m=2", lambda: AdaptiveLaw(p), xs2)):
            rows[label] = min(rows.get(label, math.inf), time_law(make(), xs, 1))
    for m in (3, 6):
        rows[f"general m={m}"] = time_law(general_law(m), inputs(m, args.points), args.repeat)
    base = rows["specialised"]
    print(f"controller A, one evaluation (output + update), best of {args.repeat} x {args.points} points")
    for label, us in rows.items():
        print(f"  {label:<14} {us:7.2f} us   {us / base:5.2f}x specialised")
    return 0


if __name__ == "__main__":
    sys.exit(main())
