"""The cascaded PI method: its settings, design and controller (gain-file section in
:mod:`tensionctl.design.gains`, compiled step in :mod:`tensionctl._kernels`)."""

from .controller import LoopDesign, PIController, PIGains, ZoneLoops, design_pi, pi_at_crossover, scale_gains
from .sequential import LineTuning
from .settings import Coupling, PILoop, PISettings, Trim

__all__ = ["Coupling", "LineTuning", "LoopDesign", "PIController", "PIGains", "PILoop", "PISettings", "Trim", "ZoneLoops", "design_pi", "pi_at_crossover", "scale_gains"]
