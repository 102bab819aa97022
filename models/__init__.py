"""Robot descriptions (DH tables, error sets), vectorised kinematics, datasets and MJCF building.

Public names are loaded on first use, so ``import calsim.models`` stays cheap (the command line's
start-up depends on it).
"""

from calsim.models.exports import lazy_exports

__getattr__, __all__ = lazy_exports(
    __name__,
    {
        "Robot": "robot", "Joint": "robot", "load_robot": "robot", "parse_robot": "robot", "preset_names": "robot",
        "Dataset": "dataset", "read_dataset": "dataset", "write_dataset": "dataset",
        "make_error_table": "error_sets", "make_world": "error_sets", "param_names": "error_sets",
        "World": "world",
        "InputError": "calsim.files.exceptions",
    },
)
