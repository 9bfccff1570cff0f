"""MAVLink 2 signing keys in a file: 32 raw bytes or 64 hex characters (whitespace ignored); written as 32 raw bytes
(mode 0600) when the simulated vehicle persists a key it received in a SETUP_SIGNING.

The key is never put on a command line, in a log line or in an error message: errors name the file only.
"""

from __future__ import annotations

import binascii
import contextlib
import os
from pathlib import Path

KEY_BYTES = 32


def load_signing_key(path: str | Path) -> bytes:
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ValueError(f"signing key file {str(p)!r}: cannot read it ({exc.strerror or exc})") from None
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return binascii.unhexlify(text)
        except (binascii.Error, ValueError):
            pass
    raise ValueError(f"signing key file {str(p)!r} must hold 32 raw bytes or 64 hex characters "
                     f"(it holds {len(data)} bytes)")


def save_signing_key(path: str | Path, key: bytes) -> None:
    """Write ``key`` (32 bytes) to ``path`` as 32 raw bytes, readable by the owner only (mode 0600), atomically
    (a temporary file in the same directory, then a rename): a crash leaves the old key or the new one.

    ``OSError`` and ``ValueError`` name the file, never the key.
    """
    if not isinstance(key, bytes | bytearray) or len(key) != KEY_BYTES:
        raise ValueError(f"signing key for {str(path)!r} must be 32 bytes")
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(bytes(key))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
