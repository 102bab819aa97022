"""Defaults of the identification layer that the command line shows in its help: plain values, no imports.

They live here, not beside the code that uses them, so that ``calsim --help`` (typer reads every
option's default) loads no engine: registry.py, idmodels and pose_selection.py import them from here.
"""

DEFAULT_METHOD = "pso-aco"  # the paper's identifier: calsim run's, the studies' and the library's default (their subject)
CALIBRATE_METHOD = "lm"  # calsim calibrate's default: a least-squares model's best held-out result on the user's data
DEFAULT_MODEL = "dh"  # the identification model: the seed's 24 DH errors (optim/idmodels)
POSE_CRITERIA = ("d", "o1", "o3", "o4", "i")  # the pose-selection criteria, in optim/pose_selection.CRITERIA's order
