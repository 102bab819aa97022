"""Defaults of the simulator that the command line shows in its help: plain values, no imports.

They live here, not in poses.py and campaign.py (which import MuJoCo), so that ``calsim --help`` stays cheap.
"""

DEFAULT_MARGIN_DEG = 5.0  # poses are drawn this far inside the joint limits (sim/poses.py)
DEFAULT_POOL = 2000  # candidate poses of a pose selection (sim/campaign.candidate_pool)
