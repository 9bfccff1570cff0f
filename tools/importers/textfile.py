"""Text input for the CSV importers: lines decoded one by one, so a bad byte is reported on its own line.

``csv.reader`` over a text-mode file decodes in 8 KB blocks: a decoding error surfaces before the reader has counted
the lines of its block (it said "line 0"). Decoding each line here gives the exact line and column.
"""

from __future__ import annotations

import codecs
from collections.abc import Iterator
from pathlib import Path

DEFAULT_ENCODING = "utf-8"


def check_encoding(encoding: str) -> str:
    try:
        return codecs.lookup(encoding).name
    except LookupError:
        raise ValueError(f"--encoding {encoding!r} is not a text encoding Python knows (e.g. utf-8, cp1252, "
                         "latin-1)") from None


def text_lines(path: Path, encoding: str = DEFAULT_ENCODING) -> Iterator[str]:
    """Decoded lines (with their line ends) of ``path``; a leading UTF-8 BOM is dropped.

    Raises ``ValueError`` naming the file, line and column of the first byte that does not decode.
    """
    encoding = check_encoding(encoding)
    with open(path, "rb") as f:
        for n, raw in enumerate(f, start=1):
            if n == 1 and raw.startswith(codecs.BOM_UTF8) and encoding.startswith("utf"):
                raw = raw[len(codecs.BOM_UTF8):]
            try:
                yield raw.decode(encoding)
            except UnicodeDecodeError as exc:
                col = len(raw[:exc.start].decode(encoding, errors="replace")) + 1
                hint = " (a file saved by a Windows program may be cp1252: give --encoding cp1252)" \
                    if encoding.startswith("utf") else ""
                raise ValueError(f"{path.name}: line {n}, column {col}: byte 0x{raw[exc.start]:02x} is not "
                                 f"{encoding} text{hint}") from None


class LineTracker:
    """Wraps ``text_lines`` for ``csv.reader`` and remembers whether the last line had a line end (a torn file
    ends in the middle of a line)."""

    def __init__(self, path: Path, encoding: str = DEFAULT_ENCODING) -> None:
        self._it = text_lines(path, encoding)
        self.last_line_complete = True

    def __iter__(self) -> LineTracker:
        return self

    def __next__(self) -> str:
        line = next(self._it)
        self.last_line_complete = line.endswith(("\n", "\r"))
        return line
