"""drake_exo: trajectory reshaping and BLF adaptive control of an upper-limb exoskeleton.

A reference implementation, on Drake, of the co-manipulation scheme of "Reference Trajectory
Reshaping Optimization and Control of Robotic Exoskeletons for Human-Robot Co-Manipulation"
(Fig. 2 of the paper): each block is a Drake system wired in one Diagram.
"""

from pathlib import Path

__version__ = "0.1.0"

#: The folder holding the model files, data files and scenarios (package://drake_exo/).
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
