"""Model forms: which material law, span model and roll equation a model of a line uses.

A line file names one form (its web's ``material``, its ``transport`` and its
``roll_equation``); a design may be made on another (``controllers[].material`` and
``controllers[].model``) and ``check`` holds every design on several
(``requirements.laws``/``transports``/``roll_equations``, or ``requirements.models``).  The
form is the one concept all of them share: a law and a line with the span model and roll
equation set.
"""

from __future__ import annotations

from dataclasses import dataclass

from .line import Line, RollEquation, Transport
from .materials import MaterialKind

__all__ = ["ModelForm"]


@dataclass(frozen=True)
class ModelForm:
    """One form of the line's model.

    Attributes
    ----------
    material : MaterialKind
        Tension-stretch law (paper Eq. 7 Neo-Hookean, or Hookean).
    transport : Transport
        Span model (mass balance, or the paper's kinematic Eq. 12).
    roll_equation : RollEquation
        Roll momentum balance (control volume, or the paper's Eqs. 1 and 4 as printed).
    """

    material: MaterialKind
    transport: Transport
    roll_equation: RollEquation

    @classmethod
    def of(cls, line: Line, material: MaterialKind | str | None = None) -> "ModelForm":
        """The line's own form (with another law if ``material`` is given)."""
        law = line.web.material if material is None else MaterialKind(material)
        return cls(law, line.transport, line.roll_equation)

    def on(self, line: Line) -> Line:
        """``line`` with this form's span model and roll equation (the same object when they
        are the line's already).  The law is not part of a line: pass :attr:`material` on."""
        if line.transport is self.transport and line.roll_equation is self.roll_equation:
            return line
        return line.replace(transport=self.transport, roll_equation=self.roll_equation)

    @property
    def label(self) -> str:
        """``neo-hookean / mass-balance / momentum``."""
        return f"{self.material.value} / {self.transport.value} / {self.roll_equation.value}"

    def as_dict(self) -> dict[str, str]:
        return {"material": self.material.value, "transport": self.transport.value,
                "roll_equation": self.roll_equation.value}
