"""The MuJoCo virtual laser tracker: pose sampling, measurement, noise, non-geometric joint effects.

Public names are loaded on first use, so ``import calsim.sim`` stays cheap.
"""

from calsim.models.exports import lazy_exports

__getattr__, __all__ = lazy_exports(
    __name__,
    {
        "simulate": "campaign", "candidate_pool": "campaign", "DEFAULT_POOL": "defaults", "DEFAULT_MARGIN_DEG": "defaults",
        "VirtualTracker": "tracker", "TrackerPlacement": "tracker",
        "IsotropicNoise": "noise", "TrackerNoise": "noise",
        "JointEffects": "joint_effects", "Compliance": "compliance",
    },
)
