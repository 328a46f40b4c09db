"""cndsc: composite neural dynamic surface control of a voltage-driven 2-link arm.

Public API (everything else is internal):

- configuration: :func:`load_config`, :class:`Config`, :class:`ConfigError`
- symbolic model: :func:`build_closed_loop` -> :class:`ClosedLoop` (named CasADi
  Functions), :class:`StateLayout`
- numerics: :func:`simulate` -> :class:`SimulationResult`, :class:`NumpyClosedLoop`
"""

from .closed_loop import ClosedLoop, build_closed_loop
from .config import Config, ConfigError, load_config, to_toml
from .layout import StateLayout
from .numpy_model import NumpyClosedLoop
from .simulation import SimulationResult, simulate

__all__ = [
    "Config",
    "ConfigError",
    "load_config",
    "to_toml",
    "ClosedLoop",
    "build_closed_loop",
    "StateLayout",
    "NumpyClosedLoop",
    "SimulationResult",
    "simulate",
]
__version__ = "0.1.0"
