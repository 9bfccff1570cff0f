"""STATUSTEXT as each autopilot puts a text on the wire: PX4 chunks long texts, ArduPilot cuts them at 50 chars.

- PX4 (``src/modules/mavlink/mavlink_main.cpp`` ``Mavlink::send_statustext`` / the STATUSTEXT stream): a text
  longer than the 50-char field goes out in chunks with one non-zero ``id`` and ``chunk_seq`` 0, 1, ...; the last
  chunk is shorter than 50 (NUL-terminated), so a text whose length is a multiple of 50 ends with an empty chunk
  (MAVLink common.xml STATUSTEXT: "the last chunk ... must be less than 50 characters or empty"). A text that fits
  goes out whole with ``id`` 0.
- ArduPilot (``libraries/GCS_MAVLink/GCS_Common.cpp`` ``GCS::send_textv``): ``hal.util->vsnprintf`` into a
  ``char[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN + 1]``: the text is cut at 50 characters, ``id`` 0.
"""

from __future__ import annotations

__all__ = ["TEXT_LEN", "StatustextChunker"]

TEXT_LEN = 50
"""STATUSTEXT.text is char[50]."""


class StatustextChunker:
    """Encodes one text as the flavour's STATUSTEXT message(s); ``id`` counts up from 1 (wrapping, never 0)."""

    def __init__(self, flavour: str) -> None:
        self.chunked = flavour == "px4"
        self._next_id = 1

    def messages(self, encoder, severity: int, text: str) -> list:
        raw = text.encode("ascii", "replace")
        if len(raw) <= TEXT_LEN or not self.chunked:
            return [encoder.statustext_encode(severity, raw[:TEXT_LEN], 0, 0)]
        ident = self._next_id
        self._next_id = ident % 0xFFFF + 1
        parts = [raw[i : i + TEXT_LEN] for i in range(0, len(raw), TEXT_LEN)]
        if len(parts[-1]) == TEXT_LEN:
            parts.append(b"")
        return [encoder.statustext_encode(severity, p, ident, seq & 0xFF) for seq, p in enumerate(parts)]
