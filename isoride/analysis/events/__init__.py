"""Large loads in time: snubbers, bump stops and tyre lift-off on the linear model, under named
load cases (a bump, a pothole, a road profile, a launch, a torque reversal, a run-down or run-up).

Everything but the contacts stays linear: the generated M, C, K, the input maps [Khat, B] and
[Chat, 0] and the output rows Cq, Cv, Ca, Du, Dud. A contact acts on one deflection
d = a q + b u (an output row: an isolator's ``iso<i>_dx``/``_dy``, the suspension's
``susp_front``/``susp_rear``, a tyre's compression) beyond its clearance: with penetration
pen = sigma (d - offset) (sigma = +1 past the positive clearance, -1 past the negative one) its
force is F = spring(pen) + c pen_dot while in contact, and the contact holds only while pen > 0
and F > 0 (the force only pushes); its generalised force is -sigma F a^T. A tyre's force is in
the linear model already; lift-off removes it while its total load (the static load plus the
dynamic ``tyre_front``/``tyre_rear``) would be negative, and it lands again the same way.

Between two changes of contact state the equations are linear with constant matrices, so each
step is integrated exactly by the matrix exponential of an augmented system (as
:mod:`isoride.analysis.timeresp`), the inputs interpolated by a cubic through four interior
Chebyshev points of the step (exact for piecewise-linear inputs; the steps are split at every
kink of the input). Every change of state is located by bracketing the sign change of its event
function on the exact solution within the step (a root of min(pen, F), direction-aware), and the
integration restarts there with the new state; a contact grazed within one step is caught from
the penetration's cubic Hermite over the step. The energy balance of every result is computed by
Gauss-Legendre quadrature over each step of the same solution.


The package in the order of that pipeline: :mod:`.cases` (the load cases' inputs), :mod:`.plant`
(the contacts on the linear model), :mod:`.integrator` (one plant through its contact states),
:mod:`.statics` (the static start), :mod:`.prepare` (a parameter set's plant and sample grid),
:mod:`.results` (what a load case gives), :mod:`.batch` (many sets at once by the C integrator) and
:mod:`.quantities` (the study quantities: excursion, snubber force).
"""
from .batch import batch_peaks
from .cases import (DEFAULT_START, SETTLE, Bump, Combined, Launch, LoadCase, Pothole, Reversal, RoadProfile, RunDown,
                    RunUp, case_from_fields, load_case)
from .integrator import MAX_EVENTS, Trajectory, integrate
from .plant import Contact, Plant
from .quantities import ENGINES, case_peaks, excursions, snubber_forces
from .results import CasePeaks, ContactEvent, EventResult, MountEnvelope, event

__all__ = ["LoadCase", "Bump", "Pothole", "RoadProfile", "Launch", "Reversal", "RunDown", "RunUp", "Combined",
           "load_case", "case_from_fields", "Contact", "Plant", "Trajectory", "integrate", "EventResult",
           "MountEnvelope", "ContactEvent", "event", "SETTLE", "DEFAULT_START", "MAX_EVENTS", "excursions",
           "snubber_forces", "case_peaks", "CasePeaks", "ENGINES", "batch_peaks"]
