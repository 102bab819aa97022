"""Numeric limits shared by the library and the command line (README, "Guarantees").

Seeds: one rule everywhere, non-negative integers below 2**63 (numpy's SeedSequence takes any
non-negative integer; 2**63 keeps them in a signed 64-bit column). Pose counts: at most
MAX_POSES per campaign or file, which bounds memory (a few MB of data, a 3N x 4J Jacobian of
about 60 MB, analysed through its R factor) and keeps run times in minutes (POSES_WHY). Studies: at most MAX_RUNS runs.

Input files: every reader checks the file's size before it reads (``check_file_size``), and CSV
readers bound the length of a line, so memory stays bounded whatever a file holds.
MAX_DOCUMENT_BYTES covers JSON and TOML documents (sidecars, result.json, study.json, robot and
study files; calsim's own are kilobytes), MAX_CSV_BYTES a measurement or pose CSV (100 000 poses
of 6 joints and 8 targets, written with ``repr``, are about 63 MB) and MAX_CELLS the numbers it
holds (a CSV is read into Python floats, about 32 bytes each: wide rows are limited to fewer of
them), MAX_RESULTS_BYTES a study's results.csv (MAX_RUNS rows of a few hundred bytes; lines
longer than MAX_LINE_CHARS are corrupt).
"""

from __future__ import annotations

from .exceptions import InputError

MAX_SEED = 2**63 - 1
MAX_POSES = 100_000
MAX_RUNS = 100_000
POSES_WHY = (  # measured: `calsim bench --only scaling` (library calibrate, LM, one fresh process per size), 2 shared cores
    f"identifying {MAX_POSES} poses with lm takes about 6 s and 530 MB (20000 poses: 0.9 s, 274 MB), and swarm methods "
    f"evaluate every pose per particle, so {MAX_POSES} poses at 40000 evaluations take minutes; larger requests are refused before any work"
)


MAX_LENGTH_MM = 100_000.0  # lengths and offsets beyond 100 m describe no robot (and overflow the kinematics)
MAX_FILE_NUMBER = MAX_LENGTH_MM  # any length (mm), angle (rad) or mass (kg) a sidecar or result.json may give
MAX_DOCUMENT_BYTES = 16 * 2**20
MAX_CSV_BYTES = 64 * 2**20
MAX_LINE_CHARS = 64 * 2**10  # one CSV line; a 6-joint pose line is about 170 characters
MAX_CELLS = 4_000_000  # numbers in one CSV (rows x columns): 100 000 poses of 6 joints and 11 targets
MAX_RESULTS_BYTES = 512 * 2**20


def check_file_size(size: int, path, what: str, limit: int) -> None:
    """InputError if a file of ``size`` bytes is beyond ``limit``: checked before it is read."""
    if size > limit:
        raise InputError(
            f"{path}: the {what} is larger than {limit // 2**20} MB; calsim reads at most {limit // 2**20} MB "
            "from one such file so that memory stays bounded"
        )


def check_seed(value, what: str = "seed") -> int:
    """``value`` if it is an integer from 0 to 2**63 - 1, else an InputError."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise InputError(f"{what} must be an integer from 0 to 2**63 - 1, got {value!r}")
    return value
