"""Comparing results with files recorded in another environment (issue 17).

Bit-identity is promised within one environment (same inputs and seed, same installed
libraries). Files shipped in the repository were made with other builds of numpy, scipy, MuJoCo
and numba, whose last-digit rounding differs; LM's stopping test then fires an iteration earlier
or later (nfev 14 vs 15 on tests/data/study-before-0.2 with numpy 2.4.6 / scipy 1.17.1). Measured
between those environments: metrics agree to 6.5e-7 relative, the mismatch of worlds a DH table
holds (zero by construction) is 1e-13 mm either way. The tolerances below hold that with room.
"""

from __future__ import annotations

import dataclasses
import math

from calsim.optim.studies.records import FLOAT_FIELDS

METRIC_RTOL = 1e-5  # relative, every float metric of a study row
METRIC_ATOL_MM = 1e-9  # absolute floor: values that are zero up to rounding (mismatch of a DH world)
STOPPING_FIELDS = frozenset({"nfev", "nit"})  # where an iterative method stops depends on rounding


def assert_rows_close(got: dict, want: dict) -> None:
    """Study rows (run id -> RunRow without wall times) equal up to the stated tolerances."""
    assert got.keys() == want.keys()
    for run_id, row in want.items():
        a, b = dataclasses.asdict(got[run_id]), dataclasses.asdict(row)
        for name, expected in b.items():
            value = a[name]
            if name in STOPPING_FIELDS:
                continue
            if name in FLOAT_FIELDS and isinstance(expected, float) and isinstance(value, float):
                assert math.isclose(value, expected, rel_tol=METRIC_RTOL, abs_tol=METRIC_ATOL_MM), (run_id, name, value, expected)
            else:
                assert value == expected, (run_id, name, value, expected)
