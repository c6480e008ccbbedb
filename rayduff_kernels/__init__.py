"""rayduff_kernels — verified, vectorised numerics for the modified Rayleigh–Duffing oscillator.

The public API is assembled here from each module's ``__all__`` (no I/O, no dask):
the model (:mod:`.model`), scan options (:mod:`.options`), regime codes (:mod:`.types`),
grid scans (:func:`simulate`, adaptive duration by default: :mod:`.settle`), phase portraits
(:func:`trajectory`), harmonic balance, attractor catalogues and their merge
(:mod:`.attractors`), attractors followed along a parameter (:mod:`.tracking`), basin metrics
(:mod:`.basin_metrics`), basin integrity (:mod:`.integrity`) and final-state sensitivity (:mod:`.sensitivity`).
"""

from . import _numba_setup  # noqa: F401  (code-generation settings before any compile)
from .lanes import LANES
from .attractors import *  # noqa: F401,F403
from .attractors import __all__ as _attractors_all
from .basin_metrics import *  # noqa: F401,F403
from .basin_metrics import __all__ as _basin_all
from .integrity import *  # noqa: F401,F403
from .integrity import __all__ as _integrity_all
from .continuation import *  # noqa: F401,F403
from .continuation import __all__ as _continuation_all
from .harmonic_balance import *  # noqa: F401,F403
from .harmonic_balance import __all__ as _hb_all
from .model import *  # noqa: F401,F403
from .model import __all__ as _model_all
from .options import *  # noqa: F401,F403
from .options import __all__ as _options_all
from .paper_polynomial import *  # noqa: F401,F403
from .paper_polynomial import __all__ as _paper_all
from .scan import *  # noqa: F401,F403
from .scan import __all__ as _scan_all
from .sensitivity import *  # noqa: F401,F403
from .sensitivity import __all__ as _sensitivity_all
from .sweep import *  # noqa: F401,F403
from .sweep import __all__ as _sweep_all
from .tracking import *  # noqa: F401,F403
from .tracking import __all__ as _tracking_all
from .trajectory import *  # noqa: F401,F403
from .trajectory import __all__ as _trajectory_all
from .types import *  # noqa: F401,F403
from .types import __all__ as _types_all
from .validation import *  # noqa: F401,F403
from .validation import __all__ as _validation_all

__version__ = "0.1.0"

__all__ = ["LANES", *_validation_all, *_model_all, *_options_all, *_types_all, *_scan_all, *_trajectory_all, *_hb_all, *_paper_all,
           *_sweep_all, *_attractors_all, *_basin_all, *_integrity_all, *_sensitivity_all, *_continuation_all,
           *_tracking_all]
