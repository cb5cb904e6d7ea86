"""The communication points of the hand-written loops (``fmpy_loop.py``, ``monolithic_program.py``).

``t_k = k·H`` for ``k = 0 .. N``, ``N = round(stop / H)``, each computed from ``k`` (not summed),
as adcosim's master computes them (MODEL.md §7): the loops' rows equal the co-simulation's bit
for bit only on the same grid.
"""


def communication_points(stop, step):
    """``(t_k, last)`` for each communication point, ``t_k`` in s; ``last`` is true at ``t_N``,
    where a loop records its row and stops without stepping."""
    n = round(stop / step)
    return ((k * step, k == n) for k in range(n + 1))
