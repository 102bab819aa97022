"""Default values shown in option signatures: the library's own, from modules that import nothing heavy.

typer reads every command's signature to build the help, so each default comes from a light module
(the packages' lazy exports name them: calsim.optim.defaults, calsim.optim.budget, calsim.sim.defaults,
calsim.models.error_sets, calsim.optim.studies.folder), never from calsim.optim.registry or
calsim.sim.campaign, which would import numba, scipy and MuJoCo before anything runs
(tests/test_cli_startup.py checks both).
"""

from calsim.models.error_sets import DEFAULT_ERROR_SEED  # noqa: F401  (the commands import them from here)
from calsim.optim import DEFAULT_BUDGET, DEFAULT_METHOD, DEFAULT_MODEL  # noqa: F401
from calsim.optim.defaults import CALIBRATE_METHOD, POSE_CRITERIA  # noqa: F401
from calsim.optim.studies.folder import STUDY_FILE  # noqa: F401
from calsim.sim import DEFAULT_MARGIN_DEG, DEFAULT_POOL  # noqa: F401

ERROR_SEED_HELP = "Seed of a random / realistic error set: which arm is measured (default 0, whatever seed picks the poses and the noise)."
QUIET_HELP = "No progress bar or tables; the closing line still names the files written."  # every long command
