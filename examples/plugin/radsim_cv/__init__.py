"""An example radsim plug-in: ``em-cv`` (constant velocity) and ``dyn-shift`` (box-centre shift)."""
from .methods import BoxShiftCorrector, ConstVelEgo

__all__ = ["BoxShiftCorrector", "ConstVelEgo"]
