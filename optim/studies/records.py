"""Typed records of a study: one finished run as the row ``results.csv`` stores.

The field names are the column names of ``results.csv`` (results.py writes them in this order,
then a checksum), so a row reads the same in code, in the file and in a spreadsheet. Missing
numbers are None (an empty cell); ``status`` is the identifier's ``StopReason``, or
``StopReason.FAILED`` for a run that raised (its message is in ``error``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from calsim.optim.result import StopReason

TIMINGS = ("identify_wall_s", "wall_s")  # the only fields allowed to differ between executions


@dataclass(frozen=True)
class RunRow:
    run_id: str  # hash of the run's axis values and repeat (spec.run_id)
    # axis values (spec.AXES), canonical
    robot: str = ""
    tool_offset_mm: str = ""  # "robot" or "x,y,z"
    errors: str = ""
    noise: float | str | None = None  # isotropic sigma mm, or "tracker"
    poses: int | None = None
    method: str = ""
    model: str = "dh"  # identification model (optim/idmodels); the column exists only in studies that vary it
    compliance: str = ""
    payload_kg: float | None = None
    encoder_step_deg: float | None = None
    backlash_deg: float | None = None
    repeat: int | None = None
    data_seed: int | None = None  # poses, noise, held-out poses
    method_seed: int | None = None  # the identifier's rng
    status: StopReason = StopReason.FAILED
    # metrics, mm unless named otherwise
    fitness_mm: float | None = None  # seed eq. (1) on the identification poses
    rms_mm: float | None = None  # RMS position error on the identification poses
    val_mean_mm: float | None = None  # held-out poses, against the noise-free true positions
    val_rms_mm: float | None = None
    val_max_mm: float | None = None
    mismatch_mm: float | None = None  # held-out mean error of the true geometry itself: the non-geometric part
    noise_sigma_mm: float | None = None  # per-axis equivalent sigma of the noise model at the identification points
    param_rms_position_mm: float | None = None  # identifiable parameter error, first-order effect at the targets
    param_rms_length_mm: float | None = None
    param_rms_angle_rad: float | None = None
    misfit_sigma_ratio: float | None = None  # misfit test (optim/misfit.py): sigma-hat / the noise model's sigma; empty if noise-free
    misfit_p_value: float | None = None  # its chi-square p-value (small: the model does not explain the data)
    nfev: int | None = None
    nit: int | None = None
    identify_wall_s: float | None = None
    wall_s: float | None = None
    error: str = ""  # exception text of a failed run

    @property
    def failed(self) -> bool:
        return self.status is StopReason.FAILED

    def timeless(self) -> RunRow:
        """The row without its wall times: equal for two executions of the same run."""
        return replace(self, **{k: None for k in TIMINGS})

    def to_dict(self) -> dict:
        return {**asdict(self), "status": self.status.name}


FIELDS = tuple(f.name for f in fields(RunRow))
INT_FIELDS = frozenset({"poses", "repeat", "data_seed", "method_seed", "nfev", "nit"})
FLOAT_FIELDS = frozenset(
    {"payload_kg", "encoder_step_deg", "backlash_deg", "misfit_sigma_ratio", "misfit_p_value", *TIMINGS}
    | {f for f in FIELDS if f.endswith(("_mm", "_rad")) and f != "tool_offset_mm"}
)


def cell(value) -> str:
    """The text of one field in results.csv: floats with repr (read back exactly), None empty."""
    if value is None:
        return ""
    if isinstance(value, StopReason):
        return value.name
    if isinstance(value, float):
        return repr(value)
    return str(value)


def from_cells(cells: dict[str, str]) -> RunRow | None:
    """The row of decoded text cells, or None when a cell cannot be what its field holds."""
    values: dict = {}
    try:
        for name, text in cells.items():
            if name in INT_FIELDS:
                values[name] = int(text) if text != "" else None
            elif name in FLOAT_FIELDS:
                values[name] = float(text) if text != "" else None
            elif name == "noise":
                values[name] = None if text == "" else text if text == "tracker" else float(text)
            elif name == "status":
                values[name] = StopReason[text]
            else:
                values[name] = text
    except (ValueError, KeyError):
        return None
    return RunRow(**values)
