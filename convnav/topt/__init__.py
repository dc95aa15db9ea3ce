"""T-OPT: trajectory optimization for optimally convergent plans (paper sec. 2.4).

See ``convnav.topt.problem`` for the problem, ``convnav.topt.solve`` for the entry point.
"""

from convnav.topt.problem import Guess, Mode, Objective, ToptOptions, Transcription, Weights
from convnav.topt.result import Status, ToptResult
from convnav.topt.solve import BACKENDS, Topt

__all__ = ["BACKENDS", "Guess", "Mode", "Objective", "Status", "Topt", "ToptOptions",
           "ToptResult", "Transcription", "Weights"]
