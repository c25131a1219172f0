"""cortex_ik: cortical (DIRECT) inverse kinematics of anthropomorphic fingers and hands, learned by motor babbling.

After Gentili, Oh, Molina & Contreras-Vidal, "Cortical network modeling for inverse kinematic computation
of an anthropomorphic finger", IEEE EMBC 2011.
"""

__version__ = "0.1.0"

from cortex_ik.babbling import Babbler, GradientLearner, LeastSquaresLearner  # noqa: E402
from cortex_ik.direct import DirectNet  # noqa: E402
from cortex_ik.hand import Hand  # noqa: E402
from cortex_ik.ik import DirectIK  # noqa: E402
from cortex_ik.kinematics import Finger, RobotModel  # noqa: E402
from cortex_ik.reach import (  # noqa: E402
    DirectController,
    DLSController,
    PinvController,
    ReachResult,
    ReachSettings,
    reach,
)
from cortex_ik.tracking import track  # noqa: E402
from cortex_ik.training import BabbleConfig, Trainer  # noqa: E402

__all__ = [
    "__version__",
    "Finger",
    "Hand",
    "RobotModel",
    "DirectNet",
    "DirectIK",
    "Babbler",
    "GradientLearner",
    "LeastSquaresLearner",
    "reach",
    "ReachSettings",
    "ReachResult",
    "track",
    "DirectController",
    "PinvController",
    "DLSController",
    "BabbleConfig",
    "Trainer",
]
