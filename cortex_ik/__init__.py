"""cortex_ik: cortical (DIRECT) inverse kinematics of an anthropomorphic finger, learned by motor babbling.

After Gentili, Oh, Molina & Contreras-Vidal, "Cortical network modeling for inverse kinematic computation
of an anthropomorphic finger", IEEE EMBC 2011.
"""

__version__ = "0.1.0"

from cortex_ik.babbling import Babbler, GradientLearner, LeastSquaresLearner  # noqa: E402
from cortex_ik.direct import DirectNet  # noqa: E402
from cortex_ik.ik import DirectIK  # noqa: E402
from cortex_ik.kinematics import Finger  # noqa: E402
from cortex_ik.reach import DirectController, DLSController, PinvController, ReachResult, reach  # noqa: E402
from cortex_ik.training import BabbleConfig, Trainer  # noqa: E402

__all__ = [
    "__version__",
    "Finger",
    "DirectNet",
    "DirectIK",
    "Babbler",
    "GradientLearner",
    "LeastSquaresLearner",
    "reach",
    "ReachResult",
    "DirectController",
    "PinvController",
    "DLSController",
    "BabbleConfig",
    "Trainer",
]
