"""The LQR method: its settings, design and controller."""

from .controller import (InterconnectedCheck, LQRBlock, LQRController, LQRDesign, design_lqr, interconnected_check,
                         linearize_layout, measurement_map)
from .settings import LQRSettings, Structure

__all__ = ["InterconnectedCheck", "LQRBlock", "LQRController", "LQRDesign", "LQRSettings", "Structure", "design_lqr", "interconnected_check", "linearize_layout", "measurement_map"]
