"""The loop model: plant and controller matrices of one closed loop, the layer under
:mod:`.loops` (margins, disk margins, transfers) and :mod:`.sensitivity` (the input
sensitivity evaluators), which both read it and import nothing of each other for it.

The plant is the exact linear model of the line (the chosen material law, current radii) in
physical units, measured as its sensors read it (:meth:`LinearModel.measurement_matrix`: on a
damped web a load cell reads ``t_e + c λ̇/λ``, not the tension state t_e; and a cell reads its
:attr:`~tensionctl.line.Span.load_cell_gain` times that, so that the loop broken at an input
sees the gain); sampled designs see its zero-order-hold discretisation.  The controller is its linear form
(:meth:`Controller.as_statespace`), references held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import signals as sig
from ..design.base import Controller
from ..line import Line
from ..linear import LinearModel, linearize
from ..linear.model import Form, zoh
from ..materials import MaterialKind

__all__ = ["LoopModel", "loop_model", "plant_model", "PlantModels", "closed_matrices"]


@dataclass(frozen=True)
class LoopModel:
    """Plant and controller matrices of one closed loop (deviations, references at zero).

    ``x⁺ (or ẋ) = A x + B u``, measurements ``y = Cm x``; controller ``ξ⁺ = Ak ξ + Bk y``,
    ``u = Ck ξ + Dk y``.  ``dt`` is None for continuous loops.
    """

    A: np.ndarray
    B: np.ndarray
    Cm: np.ndarray
    Ak: np.ndarray
    Bk: np.ndarray
    Ck: np.ndarray
    Dk: np.ndarray
    dt: float | None
    inputs: tuple[str, ...]
    Bd: np.ndarray | None = None
    """Torque-disturbance input matrix (one column per roller), same time base."""
    states: tuple[str, ...] = ()
    """Plant state names (``t_<span>``, ``v_<roller>``)."""
    disturbances: tuple[str, ...] = ()
    Ac: np.ndarray | None = None
    """Continuous plant state matrix (1/s), shape (n, n); ``A`` is its zero-order hold when sampled."""
    Bc: np.ndarray | None = None
    """Continuous plant input matrix, shape (n, m), columns in ``inputs`` order."""
    Ct: np.ndarray | None = None
    """The span tensions a load cell measures (on a damped web ``t_e + c λ̇/λ``, not the state
    t_e) in the plant states, shape (n_spans, n), span order; None: the tension states themselves.
    The true tensions, without a cell's :attr:`~tensionctl.line.Span.load_cell_gain` (which
    ``Cm``, the controller's reading, carries): the disturbance-to-tension transfers are of the
    web's tension."""
    spans: tuple[str, ...] = ()
    """Span names, the rows of ``Ct``."""


def plant_model(line: Line, material: MaterialKind | str | None = None) -> LinearModel:
    """The plant a loop is closed around: the exact linear model of ``line`` in physical units
    with the law ``material`` (default the line's).  Build it once and hand it to
    :func:`loop_model` (and the functions built on it: ``loop_report``, ``tension_bandwidths``)
    as ``plant=`` to close several controllers around one plant."""
    return linearize(line, "exact", material=material)


class PlantModels:
    """Plant models (:func:`plant_model`) by line and law, each built once, for a study that
    closes many controllers around the same few plants (a check: every controller at every
    envelope point and plant form; a tuning run: every candidate on the same pairs).  Keyed on the
    line (frozen, hashed and compared by value) and the resolved law; unbounded, so keep one per
    study, not for the process.  The models are only read by :func:`loop_model`, which copies what
    it uses."""

    def __init__(self) -> None:
        self._models: dict[tuple[Line, MaterialKind], LinearModel] = {}

    def get(self, line: Line, material: MaterialKind | str | None = None) -> LinearModel:
        """:func:`plant_model` of ``line`` and ``material``, built on the first request."""
        key = (line, line.web.material if material is None else MaterialKind(material))
        if key not in self._models:
            self._models[key] = plant_model(line, material)
        return self._models[key]

    def __len__(self) -> int:
        return len(self._models)


def _check_plant(plant: LinearModel, line: Line, material: MaterialKind | str | None) -> None:
    """A handed-over plant must be :func:`plant_model` of ``line`` and ``material``: another
    would give the margins of another loop without a word."""
    law = line.web.material if material is None else MaterialKind(material)
    if (plant.form is not Form.EXACT or plant.scaled or plant.material is not law or plant.transport is not line.transport
            or plant.line != line):
        raise ValueError(f"the plant model handed over is not the exact linear model of line {line.name!r} on the "
                         f"{law.value} law at these radii (build it with plant_model(line, material))")


def loop_model(controller: Controller, line: Line | None = None, material: MaterialKind | str | None = None,
               discrete: bool | None = None, disturbances: bool = True, *,
               plant: LinearModel | None = None) -> LoopModel:
    """The loop of ``controller`` around the linear model of ``line`` (default the controller's)
    with the plant law ``material`` (default the line's).

    ``disturbances=False`` leaves ``Bd`` out (None): its zero-order hold is a third of the cost
    of the model on long lines and only :func:`disturbance_to_tension` needs it.  ``plant``:
    :func:`plant_model` of ``line`` and ``material``, already built (only read: every matrix of
    the loop model is a copy); checked to be that model (ValueError otherwise).
    """
    line = controller.line if line is None else line
    # the gains the controller schedules at this line's roll radii (it measures them)
    K = controller.as_statespace(discrete=discrete, radii=(line.unwind.radius, line.rewind.radius))
    dt = K.dt if K.isdtime(strict=True) else None
    if plant is None:
        model = plant_model(line, material)
    else:
        _check_plant(plant, line, material)
        model = plant
    A = model.A.toarray()
    B = model.B_u.toarray() / model.M[:, None]
    meas = [n for n in K.input_labels if not sig.signal(n).kind.is_reference]
    # the plant's measured signals: a tension is the load cell's reading (on a damped web
    # t_e + c λ̇/λ, with speed entries) times the cell's gain (its calibration error, which the
    # controller was designed without), a speed its state
    Cm = model.measurement_matrix(meas)
    for k, name in enumerate(meas):
        s = sig.signal(name)
        if s.kind is sig.SignalKind.TENSION:
            Cm[k] *= line.spans[line.span_index(s.element)].load_cell_gain
    order = [model.inputs.index(u) for u in K.output_labels]
    Ac, Bc = A, B[:, order]
    Bd = model.B_d.toarray() / model.M[:, None] if disturbances else None
    A, B = Ac, Bc
    if dt:
        m = Bc.shape[1]
        A, BB = zoh(Ac, Bc if Bd is None else np.hstack([Bc, Bd]), dt)
        B, Bd = BB[:, :m], (None if Bd is None else BB[:, m:])
    nm = len(meas)
    return LoopModel(A, B, Cm, np.asarray(K.A, float), np.asarray(K.B, float)[:, :nm],
                     np.asarray(K.C, float), np.asarray(K.D, float)[:, :nm], dt, tuple(K.output_labels),
                     Bd, model.states, model.disturbances, Ac, Bc, model.C_tension.toarray(),
                     tuple(s.name for s in model.line.spans))


def closed_matrices(lm: LoopModel, open_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State matrices with the inputs in ``open_mask`` not fed back; returns (A, Bw, Cz, Dz) with
    w injected at every plant input and z the controller outputs."""
    S = np.diag((~open_mask).astype(float))
    A = np.block([[lm.A + lm.B @ S @ lm.Dk @ lm.Cm, lm.B @ S @ lm.Ck], [lm.Bk @ lm.Cm, lm.Ak]])
    Bw = np.vstack([lm.B, np.zeros((lm.Ak.shape[0], lm.B.shape[1]))])
    Cz = np.hstack([lm.Dk @ lm.Cm, lm.Ck])
    return A, Bw, Cz, np.zeros((Cz.shape[0], Bw.shape[1]))
