"""Text that calsim writes into files other tools parse: TOML strings and comments, XML attributes.

A robot's name (and a file's path) is free text from the user's robot file: an emoji, a newline,
``<``, ``&`` or ``"`` must still give a robot TOML that ``--robot`` loads and a URDF that is
well-formed XML (issue 17, class 7).
"""

from __future__ import annotations

import json
import re
from xml.sax.saxutils import quoteattr

# TOML basic strings take any character but '"', '\\' and the control characters U+0000-U+001F and
# U+007F, which must be escaped; JSON's escapes (\n, \t, \uXXXX) are valid TOML escapes.
_TOML_UNSAFE = re.compile("[\x7f\ud800-\udfff]")
# XML 1.0 cannot hold these even as character references
_XML_FORBIDDEN = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string, quotes included (non-ASCII kept as it is)."""
    body = json.dumps(text, ensure_ascii=False)
    return _TOML_UNSAFE.sub(lambda m: f"\\u{ord(m.group()):04x}" if m.group() == "\x7f" else "\ufffd", body)


def toml_comment(text: str) -> str:
    """``text`` fit for a TOML comment line: control characters (a newline ends the comment) escaped."""
    return "".join(c if c.isprintable() else json.dumps(c)[1:-1] if c < "\x80" else "\ufffd" for c in text)


def xml_chars(text: str) -> str:
    """``text`` with the characters XML 1.0 cannot hold (control characters) replaced by U+FFFD."""
    return _XML_FORBIDDEN.sub("\ufffd", text)


def xml_attr(text: str) -> str:
    """``text`` as a quoted XML attribute value; characters XML cannot hold become U+FFFD."""
    return quoteattr(xml_chars(text), {"\n": "&#10;", "\r": "&#13;", "\t": "&#9;"})
