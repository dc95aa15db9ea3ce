"""convnav: optimally convergent trajectories for a robot that senses only the local slope.

The planning library. It never imports mujoco or rerun; the physics testbed lives in the
separate ``validation`` package.
"""

from convnav.errors import ConvnavError, HillError, InvalidParameterError, PlanFormatError

__version__ = "0.1.0"

__all__ = ["ConvnavError", "HillError", "InvalidParameterError", "PlanFormatError", "__version__"]
