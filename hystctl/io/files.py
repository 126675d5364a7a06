"""Atomic file writes shared by every writer (results, data files, figures).

A writer puts its bytes into a temporary file beside the target; only a complete
file is renamed into place, with mode 0644 less the umask (``mkstemp`` alone would
leave 0600).  A failure removes the temporary and leaves any old file untouched.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it becomes ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644 & ~_umask())
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def with_figure(result_path: str | Path, draw: Callable[[Path], object],
                write: Callable[[], Path]) -> tuple[Path, Path]:
    """Draw the PNG beside ``result_path`` (temporary name), then ``write`` the result,
    then rename the figure into place: a failure in either leaves neither new file.

    Returns (result path, figure path).
    """
    png = Path(result_path).with_suffix(".png")
    with atomic_path(png) as tmp:
        draw(tmp)
        written = write()
    return written, png
