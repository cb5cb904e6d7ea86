"""The contract of every sampled-data control law (MODEL.md §7) and its small helpers.

At a communication point a law computes its outputs from its current inputs and states
(:meth:`SampledDataLaw.output`, pure), holds them over the step, and advances its adaptive
states by forward Euler with the inputs of that point (:meth:`SampledDataLaw.update`).
"""


def sgn(x):
    """Sign with ``sgn(0) = 0``."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


class SampledDataLaw:
    """Contract of a control law with explicit state.

    Implementers define ``OUTPUTS`` (the commands ``v1 .. vm`` first), :meth:`output`,
    :meth:`update` (when the law has adaptive states) and :meth:`reset`. State is exposed as
    a JSON-able dict. The inputs ``x`` are one flat sequence in the order of the law's inputs.
    """

    OUTPUTS = ("v1", "v2")

    def __init__(self, params):
        self.params = params.validate()
        self.steps = 0
        self.reset()

    def reset(self):
        """Back to the initial adaptive state."""
        self.steps = 0

    def output(self, x):
        """Outputs (see ``OUTPUTS``) for the inputs ``x``."""
        raise NotImplementedError

    def update(self, x, step):
        """Advance the adaptive states over ``step`` (s) by forward Euler with inputs ``x``."""
        self.steps += 1

    def get_state(self):
        """JSON-able snapshot of the state."""
        return {"steps": self.steps}

    def set_state(self, state):
        """Restore a snapshot taken by :meth:`get_state`."""
        self.steps = state["steps"]
