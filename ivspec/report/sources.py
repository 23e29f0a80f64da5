"""Which files a run read, with their hashes, so a report says exactly what it checked."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SourceFile:
    """A model or spec file a run read."""

    path: str
    """The path as the user gave it."""
    sha256: str
    """Hex SHA-256 of the file's bytes."""
    properties: tuple[str, ...] = ()
    """For a spec file: the names of the properties checked from it, in order."""

    @classmethod
    def read(cls, path: str | Path, properties: tuple[str, ...] = ()) -> SourceFile:
        return cls(str(path), file_sha256(path), tuple(properties))


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
