"""Files the project writes and reads: every write goes to a temporary file created exclusively
beside its target and renamed over it, and reads of stored data are bounded.

Why: a run killed midway must leave the old file or the new one, never half of one; and a file
planted in an output folder (a symlink at a predictable temporary name such as ``arrays.npz.tmp``
pointing elsewhere) must not redirect a write outside that folder. ``tempfile.mkstemp`` creates a
fresh name with ``O_EXCL`` (a planted name is never opened), and ``os.replace`` replaces a symlink
at the target itself instead of writing through it. Reads refuse what is not a regular file (a
shard symlinked to ``/dev/zero``) and what is larger than the caller's limit, before reading.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import IO


@contextmanager
def replacing(path: str | Path, text: bool = False) -> Iterator[tuple[IO, Path]]:
    """Write the new content of ``path``: yields ``(file, temporary path)``.

    The temporary file is created exclusively in ``path``'s folder; on a clean exit it is flushed,
    fsynced and renamed over ``path``; on an error it is removed and ``path`` is left as it was.
    """
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    tmp = Path(name)
    try:
        with os.fdopen(fd, "w" if text else "wb") as f:
            yield f, tmp
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_atomically(path: str | Path, data: str | bytes) -> None:
    """``data`` as the whole new content of ``path`` (see :func:`replacing`)."""
    with replacing(path, text=isinstance(data, str)) as (f, _):
        f.write(data)


def check_readable(path: str | Path, max_bytes: int, what: str) -> int:
    """The size of ``path`` in bytes, after checking it is a regular file of at most ``max_bytes``.

    Raises:
        FileNotFoundError: it does not exist.
        ValueError: it is not a regular file (a device, a pipe, a folder) or is larger than the limit;
            the message names ``what`` it should have been.
    """
    info = os.stat(path)  # follows a symlink: what counts is what would be read
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"{path} is not a regular file, so not {what}")
    if info.st_size > max_bytes:
        raise ValueError(
            f"{path} holds {info.st_size / 2**20:.1f} MiB, more than the {max_bytes / 2**20:.0f} MiB "
            f"{what} may hold: not one this code wrote"
        )
    return info.st_size


def check_output_folder(path: str | Path, what: str) -> None:
    """Check that ``path`` is a folder or can be made one, before any work starts.

    Raises:
        ValueError: ``path`` is a file or a device, a part of it is a file, or the nearest existing
            folder is not writable; the message names ``what`` (e.g. ``"--out"``).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} is a file, not a folder: give a folder to write into, or a new path")
    existing = next((p for p in (path, *path.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise ValueError(f"{what} {path}: {existing} is a file, so no folder can be made under it")
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path}: {existing} is not writable")
