"""MAVLink 2 signing key files: the one loader, shared by the ground station and the SITL.

A key file holds 32 raw bytes, or 64 hexadecimal characters, or any other text whose SHA-256 is
the key (MAVProxy's ``signing setup PASSPHRASE`` convention). A file readable by group or
others is refused. Used by :mod:`groundtune.link.connection` and by
``sitl_bridge.server.cli``; it depends on nothing but :mod:`groundtune.errors`, so the SITL can
use it without the ground station's link.
"""

from __future__ import annotations

import hashlib
import stat
from pathlib import Path

from groundtune.errors import ScenarioError

__all__ = ["load_signing_key"]


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte key in ``path``; refuses a file readable by group or others.

    Raises
    ------
    ScenarioError
        Missing or empty file, or permissions wider than 0600.
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
        raw = p.read_bytes()
    except OSError as err:
        raise ScenarioError(f"cannot read signing key file {str(p)!r}: {err}") from err
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ScenarioError(
            f"signing key file {str(p)!r} has mode {stat.filemode(mode)}: it must be private "
            f"(chmod 600 {p})"
        )
    if len(raw) == 32:
        return raw
    text = raw.decode("utf-8", errors="replace").strip()
    if not text:
        raise ScenarioError(f"signing key file {str(p)!r} is empty; expected 32 raw bytes, "
                            "64 hex characters or a passphrase")
    if len(text) == 64:
        try:
            return bytes.fromhex(text)
        except ValueError:
            pass
    return hashlib.sha256(text.encode("utf-8")).digest()
