"""Close a tensionctl controller around the line's linear model with python-control, by name.

The plant's system (``linearize(line).ss``, or its ``discretize(Ts).ss`` for a sampled
controller) outputs every signal a controller may measure: the load-cell tensions and driven
speeds first, then every other span tension ``t_<span>`` and roller speed ``v_<roller>``.  A
controller's ``as_statespace()`` takes its measurements and references (``r_t_<span>``,
``r_v``) by those names and gives the motor inputs ``u_<roller>``, which the plant takes by
name too.  So ``control.interconnect`` wires the loop from the names alone: no index
bookkeeping, and no signal left unconnected.

The closed loop built that way is tensionctl's own loop model
(:mod:`tensionctl.analysis.loop_model`): ``tests/test_examples.py`` checks that both have the
same closed-loop eigenvalues, for a PI and an LQR, with warnings turned into errors.

Run it::

    python examples/interconnect.py [DESIGN_FILE] [CONTROLLER ...]
"""

from __future__ import annotations

import sys
from pathlib import Path

import control
import numpy as np
from scipy.optimize import linear_sum_assignment

from tensionctl import linearize, load_design
from tensionctl import signals as sig
from tensionctl.analysis.loop_model import closed_matrices, loop_model
from tensionctl.design import design_controller

DESIGN = Path(__file__).resolve().parents[1] / "designs" / "opp-film-4roll.yaml"


def controller_from(design_file: str | Path, name: str, continuous: bool = False):
    """``(line, controller)``: the controller ``name`` of ``design_file`` designed on its line;
    ``continuous``: without its sample time (a continuous loop)."""
    design = load_design(design_file)
    settings = design.controller(name)
    if continuous:
        settings = settings.model_copy(update={"sample_time": None})
    return design.line, design_controller(settings, design.line)


def closed_loop(line, ctrl) -> control.InterconnectedSystem:
    """The closed loop of ``ctrl`` around ``line``'s exact linear model (physical units, the
    line's own law), wired by ``control.interconnect`` from the signal names.

    Inputs: the controller's references and the plant's torque disturbances; outputs: the
    tensions the zones track (their load cells).
    """
    K = ctrl.as_statespace()  # continuous, or sampled at the controller's sample time
    model = linearize(line)
    plant = model.discretize(K.dt).ss if K.isdtime(strict=True) else model.ss
    references = [n for n in K.input_labels if sig.signal(n).kind in
                  (sig.SignalKind.TENSION_REFERENCE, sig.SignalKind.SPEED_REFERENCE)]
    measured = [n for n in K.input_labels if n not in references]
    tracked = [sig.tension(sig.signal(r).element) for r in references if r != sig.SPEED_REFERENCE]
    inputs = references + list(model.disturbances)
    return control.interconnect(
        [plant, K],
        inplist=inputs, inputs=inputs,
        outlist=tracked, outputs=tracked,
        # the plant's outputs this controller does not measure, said out loud rather than warned about
        ignore_outputs=[y for y in plant.output_labels if y not in measured and y not in tracked],
        name=f"{line.name}-{ctrl.name}-closed",
    )


def tensionctl_loop(line, ctrl) -> np.ndarray:
    """The closed-loop state matrix of the same loop from :func:`loop_model` (every input fed back)."""
    lm = loop_model(ctrl, line)
    return closed_matrices(lm, np.zeros(lm.B.shape[1], bool))[0]


def matched_eigenvalues(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The eigenvalues ``a`` and ``b`` (same count) paired up so that the total distance is
    least (an assignment, so repeated or close eigenvalues pair correctly)."""
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    return a[i], b[j]


def compare(design_file: str | Path, controller: str, continuous: bool = False
            ) -> tuple[float, control.InterconnectedSystem]:
    """The interconnected loop of ``controller`` and the largest
    ``|λ_interconnect - λ_tensionctl| / max(1, |λ|)`` over its closed-loop eigenvalues (for a
    sampled loop they are ``z``, so ``max(1, |z|)`` is 1)."""
    line, ctrl = controller_from(design_file, controller, continuous)
    closed = closed_loop(line, ctrl)
    A_ic = np.asarray(closed.A, float)
    A_tc = tensionctl_loop(line, ctrl)
    if A_ic.shape != A_tc.shape:
        raise AssertionError(f"{controller}: {A_ic.shape[0]} states by interconnect, {A_tc.shape[0]} in the loop model")
    a, b = matched_eigenvalues(np.linalg.eigvals(A_ic), np.linalg.eigvals(A_tc))
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))), closed


def main(argv: list[str]) -> int:
    design = argv[0] if argv else str(DESIGN)
    names = argv[1:] or ["pi", "lqr"]
    for name in names:
        for continuous in (False, True):
            err, sys_ = compare(design, name, continuous)
            where = f"sampled at {sys_.dt:g} s" if sys_.isdtime(strict=True) else "continuous"
            print(f"{name} ({where}): {sys_.nstates} states, inputs {', '.join(sys_.input_labels)}; closed-loop "
                  f"eigenvalues equal tensionctl's loop model to {err:.1e} (relative)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
