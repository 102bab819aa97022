"""The study folder: DIR/study.json, the definition, and DIR/results.csv, one row per finished run.

study.json is written once; a later invocation into the same folder must define the same study
(the settings and every axis compare equal) or it is refused, so rows of two different studies
never mix. results.csv rows are appended, flushed and fsync'd one at a time.

Durability rules. A row is one physical line ending in a newline, written with one ``write``
call, then flushed and fsync'd before the next run is counted as done. Its last column is a
CRC-32 of the rest of the line. On resume every line is checked: a last line without its newline
(the process died mid-write), a line whose checksum or field count is wrong (a torn or
zero-filled block after a crash), a row holding values no run can have (``plausible``: a negative
count, say, behind a valid checksum) or a second copy of a run is dropped, the file is rewritten
atomically without it, and those runs are simply run again. Floats are written with ``repr``
so that reading a row back gives exactly the numbers that were written.

An exclusive lock on DIR/.lock keeps two study processes from appending to one file.
"""

from __future__ import annotations

import csv
import fcntl
import io
import math
import os
import zlib
from pathlib import Path

from calsim.files import documents, outputs
from calsim.files.exceptions import InputError
from calsim.files.limits import MAX_FILE_NUMBER, MAX_LINE_CHARS, MAX_POSES, MAX_RESULTS_BYTES, MAX_SEED, check_file_size

from calsim.optim.studies.records import FIELDS, RunRow, cell, from_cells
from calsim.optim.studies.definition import Study
from calsim.optim.studies.folder import LOCK, RESULTS, STUDY_FILE
from calsim.optim.studies.spec import AXIS_COLUMNS, AXIS_KEYS, LATER_AXES, check_definition

COLUMNS = (*FIELDS, "check")  # the RunRow fields, then the line's CRC-32
assert FIELDS[1 : 1 + len(AXIS_COLUMNS)] == AXIS_COLUMNS, "RunRow must list the study axes in spec.AXES order"
# A study that leaves the later axes at their defaults (spec.LATER_AXES) keeps the layout results.csv
# had before those axes existed, so its files stay byte for byte what older versions wrote.
COLUMNS_BEFORE_LATER_AXES = tuple(c for c in COLUMNS if c not in {column for column, _ in LATER_AXES.values()})
# Columns added after the layouts above were first written: folders written before them keep (and
# resume in) their own layout, whose rows simply lack these cells (read back as None).
LATER_COLUMNS = ("misfit_sigma_ratio", "misfit_p_value")
LAYOUTS = (COLUMNS, COLUMNS_BEFORE_LATER_AXES, *(tuple(c for c in cols if c not in LATER_COLUMNS) for cols in (COLUMNS, COLUMNS_BEFORE_LATER_AXES)))


def columns_for(study: Study) -> tuple[str, ...]:
    """The results.csv layout of a study definition."""
    return COLUMNS if any(key in study.written_axes for key in LATER_AXES) else COLUMNS_BEFORE_LATER_AXES


def _csv_line(values) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(values)
    return buf.getvalue()


def _checksum(body: str) -> str:
    return f"{zlib.crc32(body.encode()):08x}"


def _layout(header_line: str) -> tuple[str, ...] | None:
    """The columns a results.csv header line names, if it is one of the known layouts."""
    for columns in LAYOUTS:
        if header_line == _csv_line(columns):
            return columns
    return None


def encode_row(row: RunRow, columns: tuple[str, ...] = COLUMNS_BEFORE_LATER_AXES) -> str:
    """One CSV line, newline included: the fields of ``row`` in ``columns``, then the checksum."""
    body = _csv_line([cell(getattr(row, c)) for c in columns[:-1]])[:-1]
    return f"{body},{_checksum(body)}\n"


def decode_line(line: str, columns: tuple[str, ...] = COLUMNS_BEFORE_LATER_AXES) -> RunRow | None:
    """The row of a complete, intact line, or None if it is torn or corrupt."""
    if not line.endswith("\n"):
        return None
    body, sep, check = line[:-1].rpartition(",")
    if not sep or _checksum(body) != check:
        return None
    fields = next(csv.reader([body]), [])
    if len(fields) != len(columns) - 1:
        return None
    row = from_cells(dict(zip(columns[:-1], fields)))
    return row if row is not None and plausible(row) else None


COUNTS = ("nfev", "nit", "repeat")  # integers from 0 (a run's evaluations, iterations, repeat index)
SEEDS = ("data_seed", "method_seed")
NON_NEGATIVE = ("fitness_mm", "rms_mm", "val_mean_mm", "val_rms_mm", "val_max_mm", "mismatch_mm", "noise_sigma_mm",
                "param_rms_position_mm", "param_rms_length_mm", "param_rms_angle_rad", "misfit_sigma_ratio", "identify_wall_s", "wall_s")


def plausible(row: RunRow) -> bool:
    """Whether a decoded row holds values a run can have: counts and seeds from 0 (seeds to 2**63 - 1),
    poses from 1 to MAX_POSES, errors, sigmas and times not negative, a p-value in [0, 1].

    A row that fails is treated as a corrupt line (dropped and its run redone): its checksum may be
    valid, but no run wrote it (a hand-edited or forged line, ``nfev = -5``)."""
    if any(getattr(row, name) is not None and getattr(row, name) < 0 for name in COUNTS):
        return False
    if any(getattr(row, name) is not None and not 0 <= getattr(row, name) <= MAX_SEED for name in SEEDS):
        return False
    if row.poses is not None and not 1 <= row.poses <= MAX_POSES:
        return False
    if isinstance(row.noise, float) and not 0 <= row.noise <= MAX_FILE_NUMBER:
        return False
    if any(getattr(row, name) is not None and getattr(row, name) < 0 for name in NON_NEGATIVE):  # NaN compares False: kept
        return False
    p = row.misfit_p_value
    return p is None or math.isnan(p) or 0.0 <= p <= 1.0


def _read_lines(path: Path) -> list[str | None]:
    """The file's lines as text; a line that is not valid UTF-8 (a flipped bit) or longer than any row is None: corrupt.

    The size is checked before reading and no line is held beyond MAX_LINE_CHARS, so memory stays
    bounded (files/limits.py); a file that is not a regular file is an InputError.
    """
    if not path.is_file():
        raise InputError(f"{path} is not a regular file; a study folder's {path.name} is one")
    out: list[str | None] = []
    try:
        with open(path, "rb") as fh:
            check_file_size(os.fstat(fh.fileno()).st_size, path, "results file", MAX_RESULTS_BYTES)
            while line := fh.readline(MAX_LINE_CHARS + 1):
                if len(line) > MAX_LINE_CHARS:
                    while line and not line.endswith(b"\n"):  # skip the rest of an over-long line
                        line = fh.readline(MAX_LINE_CHARS + 1)
                    out.append(None)
                    continue
                try:
                    out.append(line.decode("utf-8"))
                except UnicodeDecodeError:
                    out.append(None)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return out


def header_problem(line: str | None, columns: tuple[str, ...] = COLUMNS_BEFORE_LATER_AXES) -> str | None:
    """None for the header of ``columns``; else 'corrupt' (damaged bytes) or 'other version' (other columns)."""
    header = _csv_line(columns)
    if line == header:
        return None
    if line is None or not all(c.isascii() and (c.isalnum() or c in "_,\n") for c in line):
        return "corrupt"
    names = line.rstrip("\n").split(",")
    if len(names) == len(columns) and sum(a != b for a, b in zip(names, columns)) <= 1:
        return "corrupt"  # one damaged column name: the file is ours
    return "other version"


def _columns_of(line: str | None, expected: tuple[str, ...] = COLUMNS_BEFORE_LATER_AXES) -> tuple[str, ...]:
    """The layout a header line names; a damaged one is read by its column count, else ``expected``."""
    exact = _layout(line) if line is not None else None
    if exact is not None:
        return exact
    count = None if line is None else len(line.rstrip("\n").split(","))
    return next((c for c in LAYOUTS if len(c) == count), expected)


def _other_version(path: Path) -> InputError:
    return InputError(f"{path}: not a results file of this calsim version (its columns differ)")


class ResultsFile:
    """The results file of one study folder, opened for resuming and appending."""

    def __init__(self, folder: Path, columns: tuple[str, ...] = COLUMNS_BEFORE_LATER_AXES):
        """``columns``: the layout of the study (``columns_for``); an existing file keeps its own."""
        self.folder = Path(folder)
        self.path = self.folder / RESULTS
        self.columns = columns
        self._lock = None
        self._fh = None
        self.header_repaired = False  # recover() found a corrupt header and rewrote it

    def __enter__(self) -> ResultsFile:
        try:
            self._lock = open(self.folder / LOCK, "a")
        except OSError as exc:  # a folder named .lock, a read-only folder
            raise InputError(f"cannot open the study lock file {self.folder / LOCK}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._lock.close()
            raise InputError(f"{self.folder} is in use by another calsim study process") from None
        return self

    def __exit__(self, *exc) -> None:
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:  # a failed append has already said so (write_raw)
                pass
        if self._lock is not None:
            self._lock.close()

    def recover(self) -> tuple[dict[str, RunRow], int]:
        """Finished rows by run id, and the number of lines dropped; leaves the file clean and open."""
        rows: dict[str, RunRow] = {}
        dropped = 0
        if self.path.exists():
            lines = _read_lines(self.path)
            if lines:
                self.columns = _columns_of(lines[0], self.columns)  # an existing file keeps its layout
            header = _csv_line(self.columns)
            torn_header = len(lines) == 1 and lines[0] is not None and header.startswith(lines[0])
            problem = header_problem(lines[0], self.columns) if lines and not torn_header else None
            if problem == "other version":
                raise _other_version(self.path)
            self.header_repaired = problem == "corrupt"  # study.json matched: the columns can only be ours
            for line in lines[1:]:
                row = None if line is None else decode_line(line, self.columns)
                if row is None or row.run_id in rows:
                    dropped += 1
                else:
                    rows[row.run_id] = row
            if dropped or not lines or lines[0] != header:
                self._rewrite(header, [self.encode(r) for r in rows.values()])
        else:
            self._rewrite(_csv_line(self.columns), [])
        self._fh = open(self.path, "a", newline="")
        return rows, dropped

    def _rewrite(self, header: str, lines: list[str]) -> None:
        # derived: this process appends to results.csv under the folder lock, so "modified meanwhile" is its own doing
        outputs.write_files({self.path: header + "".join(lines)}, derived=True, durable=True)

    def append(self, row: RunRow) -> None:
        self.write_raw(self.encode(row))

    def encode(self, row: RunRow) -> str:
        """One line of this file's layout."""
        return encode_row(row, self.columns)

    def redirect_appends(self, path: str) -> None:
        """Send further appends to ``path`` (the fault harness's full disk: /dev/full)."""
        self._fh.close()
        self._fh = open(path, "a", newline="")

    def write_raw(self, text: str) -> None:
        """Append text as one write, then flush and fsync (``append`` is the normal way in).

        A failed write (full disk) is an InputError; a partial line it leaves is dropped and its
        run redone on the next resume, like any torn line.
        """
        try:
            self._fh.write(text)
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise InputError(
                f"cannot append to {self.path}: {exc.strerror or exc}; the finished runs are kept: "
                "free space and re-run the same command to finish"
            ) from None


def read_results(folder: Path, run_ids: set[str] | None = None) -> list[RunRow]:
    """The intact rows of DIR/results.csv, without locking or repairing the file.

    Lines that are torn, undecodable or fail their checksum are skipped; so are rows whose run id
    is not in ``run_ids`` (when given: rows of no run of the study). A corrupt header is
    tolerated (every row carries its own checksum); another version's header is an InputError.
    """
    path = Path(folder) / RESULTS
    if not os.path.lexists(path):
        raise InputError(f"{folder}: no {RESULTS}; is this a study folder?")
    lines = _read_lines(path)
    if not lines:
        raise InputError(f"{path}: empty; re-run the study command to start it")
    columns = _columns_of(lines[0])
    if header_problem(lines[0], columns) == "other version":
        raise _other_version(path)
    seen, out = set(), []
    for line in lines[1:]:
        row = None if line is None else decode_line(line, columns)
        if row is not None and row.run_id not in seen and (run_ids is None or row.run_id in run_ids):
            seen.add(row.run_id)
            out.append(row)
    return out


def _settings(study: Study) -> dict:
    """The settings of a study by their study.json names (a study.json without "budget" runs with None: the same)."""
    return {
        "budget": study.budget, "compliance_models": {m.name: m for m in study.compliance_models}, "margin_deg": study.margin_deg,
        "repeats": study.repeats, "seed": study.seed, "validation_poses": study.validation_poses,
    }


def study_differences(stored: Study, wanted: Study) -> list[str]:
    """Names of the settings (alphabetical) and axes (spec.AXES order) in which two study definitions differ."""
    a, b = _settings(stored), _settings(wanted)
    return [k for k in a if a[k] != b[k]] + [k for k in AXIS_KEYS if stored.values(k) != wanted.values(k)]


def read_study_json(folder: Path) -> Study:
    """DIR/study.json, read bounded and checked as the command line checks a study (spec.check_definition)."""
    path = Path(folder) / STUDY_FILE
    doc = documents.read_json_file(path, f"{folder}: no {STUDY_FILE}; is this a study folder?")
    return check_definition(doc, path)


def check_folder(folder: Path, study: Study) -> bool:
    """True if ``folder`` already holds this study (a resume), False if it is new or empty.

    Raises InputError if it holds a different study, or anything that is not a study.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"--out {folder} is a file, not a folder")
    if not folder.exists() or not any(folder.iterdir()):
        parent = folder.parent if str(folder.parent) else Path(".")
        if not folder.exists() and not parent.is_dir():
            raise InputError(f"cannot create {folder}: folder {parent} does not exist")
        if not os.access(folder if folder.exists() else parent, os.W_OK):
            raise InputError(f"cannot write the study folder {folder}: permission denied")
        return False
    if not (folder / STUDY_FILE).is_file():
        raise InputError(f"{folder} exists and is not a study folder (no {STUDY_FILE})")
    stored = read_study_json(folder)
    differences = study_differences(stored, study)
    if differences:
        raise InputError(
            f"{folder} holds a different study (it differs in {', '.join(differences)}); "
            "re-run with the same definition to resume, or choose another --out"
        )
    return True
