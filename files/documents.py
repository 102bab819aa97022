"""Reading the JSON and TOML documents calsim takes: bounded in memory, every problem one InputError.

Sidecars, result.json (``--from``), study.json, robot files and study TOML files all come in
through ``read_json_file`` / ``read_toml_file`` (or ``parse_json`` / ``parse_toml`` for text
already read). The rules (README, "Guarantees"):

* The file's size is checked before it is read (``limits.MAX_DOCUMENT_BYTES``), and at most that
  many bytes are ever read, so a huge or growing file costs no more memory than a large one.
* Any decode or parse problem is an InputError naming the file: invalid UTF-8, invalid syntax,
  nesting deep enough to exhaust the parser's recursion, integers beyond Python's 4,300-digit
  conversion limit.
* The parsed document is checked for what the code that reads it cannot take: nesting deeper
  than ``MAX_DEPTH`` levels and integers beyond 64 bits (no calsim field holds one; a float
  conversion of a 400-digit integer would raise OverflowError far from the file).
"""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path

from .exceptions import InputError
from .limits import MAX_DOCUMENT_BYTES, MAX_LINE_CHARS, check_file_size

MAX_DEPTH = 32  # calsim's own documents nest at most 5 levels (result.json's uncertainty)
MAX_INT = 2**64  # seeds are below 2**63; counts far below


def read_bounded_text(path, what: str = "file", max_bytes: int = MAX_DOCUMENT_BYTES, missing: str | None = None) -> str:
    """The UTF-8 text of ``path``, refused (InputError) beyond ``max_bytes`` before it is read."""
    path = Path(path)
    if not path.is_file():
        raise InputError(missing or f"no such {what}: {path}")
    try:
        with open(path, "rb") as fh:
            check_file_size(os.fstat(fh.fileno()).st_size, path, what, max_bytes)
            data = fh.read(max_bytes + 1)  # a file that grows while it is read is bounded too
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    check_file_size(len(data), path, what, max_bytes)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{path}: cannot read the {what} (not UTF-8 text)") from None


def parse_json(text: str, where):
    """The JSON document of ``text``; any syntax or structure problem is an InputError naming ``where``."""
    try:
        doc = json.loads(text, parse_int=_bounded_int)
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not valid JSON ({exc})") from None
    except RecursionError:
        raise InputError(f"{where}: not valid JSON (nested too deeply)") from None
    except ValueError as exc:  # an integer beyond the conversion limit (our parse_int)
        raise InputError(f"{where}: not valid JSON ({exc})") from None
    check_structure(doc, where)
    return doc


def parse_toml(text: str, where) -> dict:
    """The TOML document of ``text``; any syntax or structure problem is an InputError naming ``where``."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not valid TOML ({' '.join(str(exc).split())})") from None
    except RecursionError:
        raise InputError(f"{where}: not valid TOML (nested too deeply)") from None
    except ValueError as exc:  # int() of more than 4,300 digits
        raise InputError(f"{where}: not valid TOML ({' '.join(str(exc).split())})") from None
    check_structure(doc, where)
    return doc


def read_json_file(path, missing: str, what: str = "file"):
    """The JSON document of ``path``; a missing file is InputError(missing), a bad one says why."""
    return parse_json(read_bounded_text(path, what, missing=missing), Path(path))


def read_toml_file(path, missing: str, what: str = "file") -> dict:
    """The TOML document of ``path``; a missing file is InputError(missing), a bad one says why."""
    return parse_toml(read_bounded_text(path, what, missing=missing), Path(path))


def _bounded_int(digits: str) -> int:
    if len(digits.lstrip("-")) > 20:  # never a calsim value; int() of 4,301+ digits raises too
        raise ValueError(f"integer of {len(digits.lstrip('-'))} digits is out of range")
    return int(digits)


def check_structure(doc, where) -> None:
    """InputError if ``doc`` nests deeper than MAX_DEPTH or holds an integer beyond 64 bits (iterative walk)."""
    stack = [(doc, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (dict, list)):
            if depth > MAX_DEPTH:
                raise InputError(f"{where}: nested more than {MAX_DEPTH} levels deep; not a calsim document")
            items = value.values() if isinstance(value, dict) else value
            stack.extend((v, depth + 1) for v in items)
        elif isinstance(value, int) and not isinstance(value, bool) and abs(value) >= MAX_INT:
            raise InputError(f"{where}: an integer of {value.bit_length()} bits is out of range (calsim documents hold at most 64-bit integers)")


def bounded_lines(fh, path, max_chars: int = MAX_LINE_CHARS):
    """The lines of a text file, each refused (InputError) beyond ``max_chars`` before it is held whole."""
    for number, line in enumerate(iter(lambda: fh.readline(max_chars + 1), ""), start=1):
        if len(line) > max_chars:
            raise InputError(f"{path}: line {number} is longer than {max_chars} characters; not a calsim CSV")
        yield line
