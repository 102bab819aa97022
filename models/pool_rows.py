"""The rows of a pose pool file that a selection kept, with every column as the file wrote it.

A pool taken from a measurement file (``calsim poses --pool``, ``calsim plan --pool``) is more
than its joint angles: its measured points, sigmas and any other columns belong to the same rows.
``selected_rows_text`` copies the header and the chosen data lines byte for byte (comments and
blank lines dropped), so the subset is calibrated exactly as measured.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from calsim.files import documents
from calsim.files.exceptions import InputError

from .columns import table_rows


def selected_rows_text(path: Path, rows: Sequence[int]) -> str:
    """The header line of ``path`` and its data lines ``rows`` (0-based data-row indices, in the order given)."""
    path = Path(path)
    with path.open(newline="", encoding="utf-8-sig") as fh:
        lines = list(documents.bounded_lines(fh, path))
    numbered = [number for number, *_ in table_rows(lines)]  # (line number, fields, delimiter)
    if not numbered:
        raise InputError(f"{path}: empty file")
    header, data = numbered[0], numbered[1:]
    if any(not 0 <= r < len(data) for r in rows):
        raise InputError(f"{path}: has {len(data)} data rows, fewer than the selection refers to")
    text = [lines[header - 1].rstrip("\r\n")] + [lines[data[r] - 1].rstrip("\r\n") for r in rows]
    return "\n".join(text) + "\n"


def rows_path(out: Path) -> Path:
    """Where a selection's rows of its pool file go: ``<stem>_rows.csv`` beside ``out``."""
    out = Path(out)
    return out.with_name(out.stem + "_rows.csv")
