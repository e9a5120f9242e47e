"""Writing output files safely: never over an existing file unless asked, never half-written."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["check_writable", "write_atomically"]


def check_writable(path: str | os.PathLike, overwrite: bool) -> Path:
    """`path` as a Path; ``FileExistsError`` if it exists and `overwrite` is False."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
    return path


def write_atomically(path: str | os.PathLike, write: Callable[[Path], None], *,
                     overwrite: bool = False) -> Path:
    """Write via ``write(temporary_path)`` beside `path`, then rename it to `path`.

    An existing file is replaced only with `overwrite`, and only once the new one is complete;
    the temporary file is removed if `write` fails. The file gets the usual permissions
    (0666 minus the umask).

    Parameters
    ----------
    path : str or path-like
        Output file.
    write : callable
        Writes the whole file to the path it is given.
    overwrite : bool, keyword-only
        Replace an existing file.
    """
    path = check_writable(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".part", prefix=path.name + ".", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
