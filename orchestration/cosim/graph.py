"""The connection graph: direct feed-through, algebraic loops, Gauss-Seidel order.

Pure functions on names, shared by the scenario validation (which knows only model
descriptions) and the master (which knows slaves, possibly mock ones).
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

from ..errors import AlgebraicLoopError

__all__ = ["find_algebraic_loop", "gauss_seidel_order"]

Edge = tuple[str, str, str, str]  # (source instance, output, target instance, input)


def find_algebraic_loop(feedthrough: Mapping[str, Mapping[str, Sequence[str]]],
                        connections: Iterable[Edge]) -> list[str] | None:
    """Find a cycle of direct feed-through through connections, if any.

    Parameters
    ----------
    feedthrough : mapping
        Instance -> (output -> inputs of that instance the output depends on directly).
    connections : iterable of (str, str, str, str)
        ``(source instance, output, target instance, input)``.

    Returns
    -------
    list of str or None
        The cycle as ``"instance.variable"`` names in signal order, the first repeated
        at the end; ``None`` if the graph is acyclic.
    """
    successors: dict[str, list[str]] = {}
    sources = set()
    for src, out, dst, inp in connections:
        successors.setdefault(f"{src}.{out}", []).append(f"{dst}.{inp}")
        sources.add(f"{src}.{out}")
    for instance, outputs in feedthrough.items():
        for out, inputs in outputs.items():
            for inp in inputs:
                successors.setdefault(f"{instance}.{inp}", []).append(f"{instance}.{out}")
    state: dict[str, int] = {}  # 1 = on the DFS path, 2 = done
    for root in sorted(successors):
        if state.get(root):
            continue
        path = [root]
        iters = [iter(successors.get(root, ()))]
        state[root] = 1
        while iters:
            node = next(iters[-1], None)
            if node is None:
                state[path.pop()] = 2
                iters.pop()
            elif state.get(node) == 1:
                cycle = path[path.index(node):]
                first = next((i for i, v in enumerate(cycle) if v in sources), 0)
                cycle = cycle[first:] + cycle[:first]
                return cycle + cycle[:1]
            elif not state.get(node):
                state[node] = 1
                path.append(node)
                iters.append(iter(successors.get(node, ())))
    return None


def gauss_seidel_order(instances: Sequence[str],
                       feedthrough: Mapping[str, Mapping[str, Sequence[str]]],
                       connections: Iterable[Edge]) -> list[str]:
    """Order in which a Gauss-Seidel master sets inputs and reads outputs.

    Instance A must come before B when a connection leads from an output of A that
    depends directly on A's inputs to an input of B. Outputs without direct
    feed-through (e.g. the plant's states) are valid before any input is set, so they
    impose no order; among the instances free to go next, the one with the fewest
    not yet placed upstream instances (over all connections) goes first, so the order
    reads in signal direction (reference -> controller -> plant). Remaining ties keep
    the order of ``instances``.

    Parameters
    ----------
    instances : sequence of str
        Instance names in declaration order.
    feedthrough : mapping
        Instance -> (output -> inputs it depends on directly).
    connections : iterable of (str, str, str, str)
        ``(source instance, output, target instance, input)``.

    Returns
    -------
    list of str
        Every instance once, upstream first.

    Raises
    ------
    AlgebraicLoopError
        If the direct feed-through forms a cycle (the loop is named), or if the
        instances form a cycle that this component-level order cannot resolve.
    """
    connections = list(connections)
    loop = find_algebraic_loop(feedthrough, connections)
    if loop is not None:
        raise AlgebraicLoopError(loop)
    before: dict[str, set[str]] = {name: set() for name in instances}
    upstream: dict[str, set[str]] = {name: set() for name in instances}
    for src, out, dst, _ in connections:
        if src != dst:
            upstream[dst].add(src)
        if feedthrough.get(src, {}).get(out):
            before[dst].add(src)
    order: list[str] = []
    placed: set[str] = set()
    while len(order) < len(instances):
        ready = [n for n in instances if n not in placed and before[n] <= placed]
        if not ready:
            rest = [n for n in instances if n not in placed]
            raise AlgebraicLoopError(rest + rest[:1])
        best = min(ready, key=lambda n: len(upstream[n] - placed))
        order.append(best)
        placed.add(best)
    return order
