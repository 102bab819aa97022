"""Numbers in a measurement CSV as spreadsheets write them, and user text quoted in messages.

A cell is a plain decimal number: an optional sign, digits with at most one decimal mark, an
optional exponent (``-3,14159``, ``1.5e-3``, ``.5``). Python's ``float`` takes more than that
(``1_5`` as 15, other scripts' digits, ``infinity``), so cells are matched against that form
first and anything else is refused with the line and column.

The decimal mark follows the file's delimiter (the header line's, models/columns.py):

- ``,``-separated: ``.`` decimals only (a quoted ``"1,5"`` is refused: a comma separates columns);
- ``;`` or tab-separated: ``.`` or ``,`` (a German / French spreadsheet export reads as it is),
  but one of them for the whole file: the first number written with a mark fixes it, and a later
  number with the other one is refused naming both lines (a file pasted together from two
  locales, where ``1,234`` could be a thousand or one).

Only the cells a reader asks for are parsed: an ignored column (a time stamp, Excel's
``2,02011E+13``) may hold anything.
"""

from __future__ import annotations

import math

from calsim.files.exceptions import InputError

MAX_QUOTED = 80  # characters of user text (a column name, a cell) echoed in one message
MARK_NAMES = {".": "a decimal point", ",": "a decimal comma"}


def shorten(text, limit: int = MAX_QUOTED) -> str:
    """``text`` as echoed in a message: at most ``limit`` characters, cut ones ending in '...'."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class CellReader:
    """Parses the picked cells of a CSV's rows, holding the decimal mark the file has used so far.

    ``delimiter``: the file's (',', ';' or tab); ``path``: named in messages.
    """

    def __init__(self, delimiter: str, path) -> None:
        self.delimiter = delimiter
        self.path = path
        self.mark: str | None = None  # the file's decimal mark once a number has shown one
        self.mark_line = 0  # the line that showed it
        self.mark_cell = ""

    def row(self, cells: list[str], line: int, columns: list[str]) -> list[float]:
        """The finite floats of a row's picked ``cells`` (named ``columns``), checked as ``number`` does.

        The usual row (ASCII, no '_', the file's one decimal mark) is converted in one pass, about as
        fast as bare ``float``; any other is parsed cell by cell to name the offending cell."""
        text = "\x00".join(cells)  # csv refuses NUL inside a cell
        comma, point = "," in text, "." in text
        if "_" in text or not text.isascii() or (comma and (point or self.mark != ",")) or (point and self.mark != "."):
            return [self.number(cell, line, column) for cell, column in zip(cells, columns)]
        try:
            values = [float(v) for v in (text.replace(",", ".") if comma else text).split("\x00")]
        except ValueError:
            values = [math.nan]
        if not all(map(math.isfinite, values)):
            return [self.number(cell, line, column) for cell, column in zip(cells, columns)]
        return values

    def number(self, cell: str, line: int, column: str) -> float:
        """The finite float a cell holds (InputError naming the line and column otherwise)."""
        text = cell.strip()
        comma, point = "," in text, "." in text
        value = _plain_float(text.replace(",", ".") if comma and not point else text)
        if value is None:
            raise InputError(self._not_a_number(text, line, column))
        mark = "," if comma else "." if point else None
        if mark is not None and mark != self.mark:
            self._check_mark(mark, text, line, column)
        if not math.isfinite(value):
            raise InputError(f"{self.path}: line {line}, column {shorten(column)}: {shorten(text)} is not a finite number")
        return value

    def _check_mark(self, mark: str, text: str, line: int, column: str) -> None:
        if mark == "," and self.delimiter == ",":
            raise InputError(
                f"{self.path}: line {line}, column {shorten(column)}: {shorten(text)} has a decimal comma in a ','-separated file; "
                "write '.' decimals, or separate the columns with ';' to keep decimal commas"
            )
        if self.mark is None:
            self.mark, self.mark_line, self.mark_cell = mark, line, text
            return
        raise InputError(
            f"{self.path}: line {line} writes {shorten(text)} with {MARK_NAMES[mark]} where line {self.mark_line} wrote "
            f"{shorten(self.mark_cell)} with {MARK_NAMES[self.mark]}; a file's numbers must use one decimal mark"
        )

    def _not_a_number(self, text: str, line: int, column: str) -> str:
        where = f"{self.path}: line {line}, column {shorten(column)}"
        if "_" in text and _plain_float(text.replace("_", "").replace(",", ".")) is not None:
            return f"{where}: not a number ({shorten(text)!r}; digits are not grouped with '_' in a CSV)"
        return f"{where}: not a number ({shorten(text)!r})"


def _plain_float(text: str) -> float | None:
    """``float(text)`` for a plain decimal number (sign, digits, one '.', exponent; inf / nan
    words too, refused later as not finite); None for anything else, among it what ``float`` alone
    would take: '_' between digits, other scripts' digits."""
    if "_" in text or not text.isascii():
        return None
    try:
        return float(text)
    except ValueError:
        return None
