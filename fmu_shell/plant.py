"""The shell of a plant slave: what the Manipulator and the plant of the class share.

A subclass registers its variables, sets ``self._u`` (the block of input value references)
and ``self._delayed`` (the delayed-state inputs, read only with ``delay_source = "external"``),
and implements :meth:`PlantSlave._make_plant`; everything else delegates to the core plant
(a :class:`fmu_src.stepping.SteppedPlant`).
"""

from .slave import AdcosimSlave


class PlantSlave(AdcosimSlave):
    """A slave around a core plant: outputs are its state, a step is its ``do_step``."""

    def _make_plant(self, p):  # pragma: no cover - abstract
        """The core plant for the flat parameter values ``p``, starting at ``self.time``."""
        raise NotImplementedError

    def _build(self, p):
        self.plant = self._make_plant(p)

    def _outputs(self, t):
        return self.plant.outputs

    def _step(self, t, h):
        store = self._store
        plant = self.plant
        plant.do_step(h, store[self._u], store[self._delayed] if plant.external else None)

    def _core_state(self):
        return self.plant.get_state()

    def _set_core_state(self, state):
        self.plant.set_state(state)
