"""The plant's state layout: the concatenation of the states the line's components declare.

Every roller declares its surface speed, every span its stretch, every roll (unwind, rewind)
its radius (:attr:`tensionctl.line.Roller.states`, :attr:`tensionctl.line.Span.states`), every
carriage its position and speed (:attr:`tensionctl.carriage.Carriage.states`).  The layout
orders them by kind (speeds, stretches, radii, carriage positions, carriage speeds, and the angle
of an eccentric roll, :mod:`tensionctl.eccentric`, which a run's scenario adds: each kind
one contiguous block, which the
compiled kernels and the linear models rely on) and in web order within a kind.  Code asks the
layout for "the radius of roll X" (:meth:`PlantLayout.radius`), never an index or a name prefix.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Iterable

from .signals import Signal, SignalKind, signal

__all__ = ["PlantLayout", "STATE_KINDS"]

STATE_KINDS: tuple[SignalKind, ...] = (SignalKind.SPEED, SignalKind.STRETCH, SignalKind.RADIUS, SignalKind.POSITION,
                                       SignalKind.CARRIAGE_SPEED, SignalKind.ANGLE)
"""The kinds of plant state, in the order of their blocks in the state vector."""


@dataclass(frozen=True)
class PlantLayout:
    """The plant's states in order.

    Attributes
    ----------
    signals : tuple of Signal
        One per state, in state-vector order.
    """

    signals: tuple[Signal, ...]

    @classmethod
    def of(cls, declared: Iterable[Signal]) -> "PlantLayout":
        """The layout of the states components declare (any order): grouped by
        :data:`STATE_KINDS`, in declaration order within a kind.

        Raises
        ------
        ValueError
            For a state of a kind that is not a plant state, or one declared twice.
        """
        declared = tuple(declared)
        for s in declared:
            if s.kind not in STATE_KINDS:
                raise ValueError(f"{s.name} is not a plant state ({s.kind.name.lower()})")
        if len(set(declared)) != len(declared):
            raise ValueError("a state is declared twice")
        return cls(tuple(s for kind in STATE_KINDS for s in declared if s.kind is kind))

    @functools.cached_property
    def names(self) -> tuple[str, ...]:
        """Text names in order (``v_<roller>``, ``lambda_<span>``, ``R_<roll>``)."""
        return tuple(s.name for s in self.signals)

    @functools.cached_property
    def _at(self) -> dict[Signal, int]:
        return {s: k for k, s in enumerate(self.signals)}

    def __len__(self) -> int:
        return len(self.signals)

    def index(self, state: Signal | str) -> int:
        """Position of a state in the state vector.

        Raises
        ------
        ValueError
            If the plant has no such state (or ``state`` is no signal name), naming it.
        """
        key = signal(state) if isinstance(state, str) else state
        try:
            return self._at[key]
        except KeyError:
            raise ValueError(f"the plant has no state {key.name!r}; states: {', '.join(self.names)}") from None

    def speed(self, roller: str) -> int:
        """Position of the surface speed of ``roller``."""
        return self.index(Signal(SignalKind.SPEED, roller))

    def stretch(self, span: str) -> int:
        """Position of the stretch of ``span``."""
        return self.index(Signal(SignalKind.STRETCH, span))

    def position(self, carriage: str) -> int:
        """Position of the position state of ``carriage``."""
        return self.index(Signal(SignalKind.POSITION, carriage))

    def carriage_speed(self, carriage: str) -> int:
        """Position of the speed state of ``carriage``."""
        return self.index(Signal(SignalKind.CARRIAGE_SPEED, carriage))

    def radius(self, roll: str) -> int:
        """Position of the radius of roll ``roll``."""
        return self.index(Signal(SignalKind.RADIUS, roll))

    @functools.cached_property
    def _blocks(self) -> dict[SignalKind, slice]:
        out = {}
        for kind in STATE_KINDS:
            at = [k for k, s in enumerate(self.signals) if s.kind is kind]
            out[kind] = slice(at[0], at[-1] + 1) if at else slice(0, 0)
        return out

    def block(self, kind: SignalKind) -> slice:
        """The contiguous block of the states of ``kind`` (empty slice if none)."""
        return self._blocks[kind]

    def elements(self, kind: SignalKind) -> tuple[str, ...]:
        """The elements with a state of ``kind``, in order (for RADIUS: the rolls)."""
        return tuple(s.element for s in self.signals if s.kind is kind)
