"""The record store of the run engine: one JSON record per task key, written atomically
and verified (shape, key, digest) on every read."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import stat
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hystctl.errors import OutputPathError
from hystctl.io.files import atomic_path, make_dirs
from hystctl.plaindata import jsonable
from hystctl.runs.task import DONE, Task, _json_default

#: Largest store record read [bytes]: a run's summary is a few kB (a diagnosis row with
#: its candidates some tens of kB), so 16 MiB is far above any real record and bounds
#: the read of a damaged or hostile one.
RECORD_MAX_BYTES = 16 * 2**20


#: The keys every stored record has, with their types (a record of another shape is
#: treated as missing).
RECORD_SHAPE = {"key": str, "status": str, "summary": dict, "error": str, "digest": str}


def record_digest(record: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``record`` without its ``digest`` [-]."""
    body = {k: v for k, v in record.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()


def _note_to_stderr(line: str) -> None:
    sys.stderr.write(f"hystctl: note: {line}\n")


class Store:
    """One JSON record per task key under ``root``, written atomically and verified on
    every read.

    A record holds the SHA-256 of its own canonical JSON (:func:`record_digest`).  A
    record that is not a regular file (a FIFO, a device, a symbolic link anywhere), is
    over :data:`RECORD_MAX_BYTES`, does not parse, has another shape
    (:data:`RECORD_SHAPE`), holds another key or fails its digest is treated as
    missing: the batch recomputes it and ``note`` says so in one line per record.  A
    read never blocks (``O_NONBLOCK``, no FIFO is read) and never grows without bound.
    """

    def __init__(self, root: str | Path, note: Callable[[str], None] | None = None) -> None:
        self.root = Path(root)
        self.note = note or _note_to_stderr
        self.rejected: list[str] = []

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def _read(self, path: Path) -> bytes | None:
        """The bytes of the record at ``path``; None if absent; ValueError if refused."""
        flags = os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
        try:
            if any(p.is_symlink() for p in (path.parent, self.root)):
                raise ValueError("under a symbolic link")
            fd = os.open(path, flags)
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise ValueError("a symbolic link" if exc.errno == errno.ELOOP else
                             f"unreadable ({exc.strerror})") from None
        with os.fdopen(fd, "rb") as fh:
            st = os.fstat(fh.fileno())
            if not stat.S_ISREG(st.st_mode):
                raise ValueError("not a regular file")
            if st.st_size > RECORD_MAX_BYTES:
                raise ValueError(f"{st.st_size} bytes, over the {RECORD_MAX_BYTES}-byte bound")
            data = fh.read(RECORD_MAX_BYTES + 1)
        if len(data) > RECORD_MAX_BYTES:
            raise ValueError(f"over the {RECORD_MAX_BYTES}-byte bound")
        return data

    @staticmethod
    def _check(record: Any, key: str) -> None:
        if not isinstance(record, dict):
            raise ValueError("not a JSON object")
        for name, kind in RECORD_SHAPE.items():
            if not isinstance(record.get(name), kind):
                raise ValueError(f"'{name}' missing or not a {kind.__name__}")
        if record["key"] != key:
            raise ValueError("holds another task's key")
        if record["digest"] != record_digest(record):
            raise ValueError("its content does not match its digest (edited or damaged)")

    def done(self, key: str) -> dict[str, Any] | None:
        """The verified record of ``key`` if it is done; None otherwise (a refused
        record is noted once and left to be recomputed)."""
        path = self.path(key)
        try:
            data = self._read(path)
            if data is None:
                return None
            try:
                record = json.loads(data.decode("utf-8"))
            except (UnicodeDecodeError, ValueError, RecursionError):
                raise ValueError("not valid JSON (truncated or damaged)") from None
            self._check(record, key)
        except ValueError as exc:
            self.rejected.append(key)
            self.note(f"store record {path} is {exc}: recomputing it")
            return None
        return record if record["status"] == DONE else None

    def put(self, task: Task, record: dict[str, Any]) -> None:
        """Write ``record`` of ``task`` with its digest: a temporary beside it, renamed
        (a half-written record never takes the final name)."""
        path = self.path(task.key)
        make_dirs(path.parent)
        full = {**record, "task": {"command": task.command, "choices": task.choices,
                                   "seed": task.seed, "values": task.values}}
        full = json.loads(json.dumps(jsonable(full), default=_json_default))  # as read back
        full["digest"] = record_digest(full)
        if path.is_symlink() or (path.exists() and not path.is_file()):
            if path.is_dir() and not path.is_symlink():
                raise OutputPathError(f"cannot write {path}: a folder stands at the record's "
                                      "name; remove it")
            path.unlink()
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(full, sort_keys=True, default=_json_default))
