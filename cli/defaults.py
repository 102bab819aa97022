"""Default values shown in option signatures, kept here so that ``calsim --help`` imports nothing heavy.

typer reads every command's signature to build the help, so a default taken from
``calsim.optim.registry`` or ``calsim.sim.campaign`` would import numba, scipy and MuJoCo before
anything runs. These constants equal the library's own (tests/test_cli_startup.py checks it);
change them there and here together.
"""

DEFAULT_METHOD = "pso-aco"  # calsim.optim.registry.DEFAULT_METHOD
DEFAULT_MODEL = "dh"  # calsim.optim.idmodels.DEFAULT_MODEL
DEFAULT_BUDGET = 40_000  # calsim.optim.budget.DEFAULT_BUDGET: fitness evaluations, the seed's 200 x 200
DEFAULT_MARGIN_DEG = 5.0  # calsim.sim.poses.DEFAULT_MARGIN_DEG
DEFAULT_POOL = 2000  # calsim.sim.campaign.DEFAULT_POOL
DEFAULT_ERROR_SEED = 0  # calsim.models.error_sets.DEFAULT_ERROR_SEED: the arm, independent of --seed
ERROR_SEED_HELP = "Seed of a random / realistic error set: which arm is measured (default 0; --seed picks poses and noise only)."
POSE_CRITERIA = ("d", "o1", "o3", "o4", "i")  # calsim.optim.pose_selection.CRITERIA
STUDY_FILE = "study.json"  # calsim.optim.studies.results.STUDY_FILE
QUIET_HELP = "No progress bar or tables; the closing line still names the files written."  # every long command
