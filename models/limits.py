"""Numeric limits shared by the library and the command line (README, "Guarantees").

Seeds: one rule everywhere, non-negative integers below 2**63 (numpy's SeedSequence takes any
non-negative integer; 2**63 keeps them in a signed 64-bit column). Pose counts: at most
MAX_POSES per campaign or file, which bounds memory (a few MB of data, a 3N x 4J Jacobian of
about 60 MB, analysed through its R factor) and keeps run times in minutes (POSES_WHY). Studies: at most MAX_RUNS runs.
"""

from __future__ import annotations

from .exceptions import InputError

MAX_SEED = 2**63 - 1
MAX_POSES = 100_000
MAX_RUNS = 100_000
POSES_WHY = (  # measured: `calsim bench --only scaling` (library calibrate, LM, one fresh process per size), 2 shared cores
    f"identifying {MAX_POSES} poses with lm takes about 12 s and 540 MB (20000 poses: 2.7 s, 280 MB), and swarm methods "
    f"evaluate every pose per particle, so {MAX_POSES} poses at 40000 evaluations take minutes; larger requests are refused before any work"
)


def check_seed(value, what: str = "seed") -> int:
    """``value`` if it is an integer from 0 to 2**63 - 1, else an InputError."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise InputError(f"{what} must be an integer from 0 to 2**63 - 1, got {value!r}")
    return value
