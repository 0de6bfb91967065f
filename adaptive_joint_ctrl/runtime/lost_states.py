"""A controller's status from the states it never got: the fraction of its control
instants without a state, on ``/diagnostics``, and the ERROR it raises.

Its counters are the controller's ``steps`` (answered instants) and ``states_lost`` (the
instants a gap skipped); ``report`` runs at each diagnostics refresh.
"""

from __future__ import annotations

from adaptive_joint_ctrl.runtime.diagnostics import NodeDiagnostics

# The status turns ERROR once more than this fraction of the control instants since the
# first answer had no state (lost on the way, crowded out of the reader's queue by other
# messages, or skipped by a pause): the arm was not controlled at those instants.
LOST_STATES_LIMIT = 0.01


class LostStatesReport:
    """The lost states' fraction and ERROR on ``diagnostics``.

    Parameters
    ----------
    diagnostics : NodeDiagnostics
        The controller's, with the ``steps`` and ``states_lost`` counters.
    """

    def __init__(self, diagnostics: NodeDiagnostics) -> None:
        self._diagnostics = diagnostics
        # The ERROR the lost states raised, if any: cleared by them alone.
        self.error = ""

    def report(self) -> None:
        """ERROR while more than ``LOST_STATES_LIMIT`` of the instants had no state."""
        diagnostics = self._diagnostics
        counters = diagnostics.counters
        lost = counters["states_lost"]
        instants = lost + counters["steps"]
        fraction = lost / instants if instants else 0.0
        diagnostics.set_value("states_lost_fraction", f"{fraction:.4f}")
        if fraction > LOST_STATES_LIMIT:
            self.error = (
                f"{lost} of {instants} states lost ({fraction:.1%}, more than "
                f"{LOST_STATES_LIMIT:.0%}): the arm went without control at those instants")
            diagnostics.set_error(self.error)
        elif self.error:
            # Its own error only: another (a reference generator gone) stays.
            self.error = ""
            diagnostics.set_error("")
