"""Files every command reads and writes: one policy for output paths, atomic writes,
stale temporaries and the input files a user names.

Output paths.  :func:`check_output` runs at the start of every command, before any
computation: the target must not be a folder, every existing ancestor must be a
folder, and the nearest existing one must take a new file (probed by creating and
removing one).  It also removes stale temporaries beside the outputs.

Atomic writes.  :func:`atomic_path` yields a temporary name beside the target; only a
complete file is renamed into place.  The temporary is ``.<name>.hystctl-tmp-<pid>-
<random><suffix>`` (hidden, matched by ``.gitignore``'s ``.*.hystctl-tmp-*``), so a
run killed with SIGKILL leaves at most such names, never a partial file under a final
name.  Files get mode :data:`FILE_MODE` and created folders :data:`DIR_MODE`, both less
the umask, set explicitly (``mkstemp`` alone gives 0600, ``savefig`` and ``mkdir``
0666 / 0777 less the umask).  :func:`staged` renames several files together after a
block succeeds (figures only after their result is written).

Stale temporaries.  A temporary whose process is gone (or whose pid now belongs to a
process started after the file was written) is removed by
:func:`clean_stale_temporaries`; a live run's temporaries are left alone, so runs
sharing a folder (``make simulate``) do not disturb each other.

Input files.  :func:`read_text_file` reads a file a user named: it must be a regular
file (not a FIFO or device, which could block or never end), under a size limit,
UTF-8 text without NUL bytes; symlink loops are named as such.
"""

from __future__ import annotations

import errno
import os
import re
import secrets
import stat
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

from hystctl.errors import HystctlError, OutputPathError

FILE_MODE = 0o644
"""Mode of every file a command writes, less the umask [-]."""

DIR_MODE = 0o755
"""Mode of every folder a command creates, less the umask [-]."""

TMP_MARK = ".hystctl-tmp-"
_TMP_NAME = re.compile(r"^\..+\.hystctl-tmp-(?P<pid>\d+)-[0-9a-f]+")


def _umask() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_dirs(folder: str | Path) -> list[Path]:
    """Create ``folder`` and missing parents, each with mode :data:`DIR_MODE` less the
    umask; return the folders created (outermost first)."""
    folder = Path(folder)
    missing = []
    p = folder
    while not p.is_dir():
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    created = []
    for p in reversed(missing):
        try:
            p.mkdir()
        except FileExistsError:
            if not p.is_dir():
                raise
            continue
        os.chmod(p, DIR_MODE & ~_umask())
        created.append(p)
    return created


def temporary_name(path: Path) -> Path:
    """The temporary beside ``path`` (see the module docstring for the pattern)."""
    token = secrets.token_hex(4)
    return path.parent / f".{path.name}{TMP_MARK}{os.getpid()}-{token}{path.suffix}"


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it becomes ``path``.

    The file is created empty (mode 0600 while written); on success it gets
    :data:`FILE_MODE` less the umask and is renamed over ``path``.  A failure removes
    the temporary (and the folders this call created, if still empty) and leaves any
    old ``path`` untouched.
    """
    path = Path(path)
    created = make_dirs(path.parent)
    tmp = temporary_name(path)
    os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    done = False
    try:
        yield tmp
        os.chmod(tmp, FILE_MODE & ~_umask())
        os.replace(tmp, path)
        done = True
    finally:
        tmp.unlink(missing_ok=True)
        for folder in reversed(created if not done else []):
            try:
                folder.rmdir()  # only if empty: a folder this write created, nothing else
            except OSError:
                break


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


@contextmanager
def staged(*paths: str | Path) -> Iterator[list[Path]]:
    """Temporaries for several files; all are renamed into place when the block ends
    without error, none otherwise."""
    with ExitStack() as stack:
        yield [stack.enter_context(atomic_path(p)) for p in paths]


def with_figure(result_path: str | Path, draw: Callable[[Path], object],
                write: Callable[[], Path]) -> tuple[Path, Path]:
    """Draw the PNG beside ``result_path`` (temporary name), then ``write`` the result,
    then rename the figure into place: a failure in either leaves neither new file.

    Returns (result path, figure path).
    """
    png = Path(result_path).with_suffix(".png")
    with staged(png) as (tmp,):
        draw(tmp)
        written = write()
    return written, png


# ----------------------------------------------------------------------------------
def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # exists, owned by someone else
    return True


def _started_after(pid: int, when: float) -> bool:
    """Whether process ``pid`` started after ``when`` (epoch seconds): its pid was reused."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        ticks = int(fields[19])
        boot = next(float(line.split()[1]) for line in
                    Path("/proc/stat").read_text().splitlines() if line.startswith("btime"))
        return boot + ticks / os.sysconf("SC_CLK_TCK") > when + 1.0
    except (OSError, ValueError, IndexError, StopIteration):
        return False


def clean_stale_temporaries(folder: str | Path) -> list[Path]:
    """Remove the temporaries in ``folder`` left by runs that are gone; return them."""
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        m = _TMP_NAME.match(entry.name)
        if not m:
            continue
        pid = int(m.group("pid"))
        try:
            mtime = entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if _pid_alive(pid) and not (pid != os.getpid() and _started_after(pid, mtime)):
            continue
        try:
            os.unlink(entry.path)
            removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


# ----------------------------------------------------------------------------------
def _lstat_kind(path: Path) -> str | None:
    """'dir', 'file', 'loop', 'other' or None (absent) for ``path`` (links followed)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        return "notdir"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "loop"
        raise
    return "dir" if stat.S_ISDIR(st.st_mode) else "file"


def _probe(folder: Path, option: str, target: Path) -> None:
    probe = folder / f".hystctl-probe-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.close(os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    except OSError as exc:
        raise OutputPathError(
            f"{option} {target}: cannot write in folder {folder} ({exc.strerror}); "
            "choose another path or fix the folder's permissions") from None
    probe.unlink(missing_ok=True)


def _check_parents(target: Path, option: str) -> Path:
    """The nearest existing ancestor of ``target`` after checking it takes new files."""
    p = target.parent
    while True:
        kind = _lstat_kind(p)
        if kind == "dir":
            break
        if kind in ("file", "notdir"):
            raise OutputPathError(
                f"{option} {target}: {p} is a file, not a folder; choose another path")
        if kind == "loop":
            raise OutputPathError(f"{option} {target}: {p} is a symlink loop; fix the link")
        if p.parent == p:
            break
        p = p.parent
    _probe(p, option, target)
    return p


def check_output(*paths: str | Path, option: str = "--out") -> None:
    """Check, before any computation, that each file in ``paths`` can be written.

    Each must not be a folder; its parents must be folders (or creatable); the nearest
    existing one must accept a new file.  Stale temporaries beside each are removed.

    Raises
    ------
    OutputPathError
        One line naming the option, the path and the fix.
    """
    for path in map(Path, paths):
        kind = _lstat_kind(path)
        if kind == "dir":
            raise OutputPathError(
                f"{option} {path}: is a folder; give a file name such as {path / 'result.h5'}")
        if kind == "loop":
            raise OutputPathError(f"{option} {path}: is a symlink loop; fix or remove the link")
        _check_parents(path, option)
        clean_stale_temporaries(path.parent)


def check_output_folder(folder: str | Path, names: tuple[str, ...] = (),
                        option: str = "--out") -> None:
    """Check that ``folder`` is (or can become) a writable folder for files ``names``."""
    folder = Path(folder)
    kind = _lstat_kind(folder)
    if kind in ("file", "notdir"):
        raise OutputPathError(f"{option} {folder}: is a file, not a folder; give a folder")
    if kind == "loop":
        raise OutputPathError(f"{option} {folder}: is a symlink loop; fix or remove the link")
    if kind == "dir":
        _probe(folder, option, folder)
    else:
        _check_parents(folder, option)
    check_output(*(folder / n for n in names), option=option)


# ----------------------------------------------------------------------------------
def check_input_file(path: str | Path, what: str, error: type[HystctlError],
                     max_bytes: int, hint: str = "check the path") -> None:
    """Refuse (``error``, one line) a user-named input that is missing, a symlink loop, a
    folder, a FIFO, socket or device (which could block or never end), or over
    ``max_bytes``."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: {what} not found; {hint}") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise error(f"{path}: is a symlink loop; fix the link or give the file") from None
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{path}: is a folder; give a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{path}: not a regular file (a FIFO, socket or device); give a {what}")
    if st.st_size > max_bytes:
        raise error(f"{path}: {st.st_size} bytes, over the {max_bytes}-byte limit for a "
                    f"{what}; give a smaller file (or raise HYSTCTL_MAX_MEMORY)")


def read_text_file(path: str | Path, what: str, error: type[HystctlError],
                   max_bytes: int) -> str:
    """The UTF-8 text of the user-named file ``path`` (a ``what``, e.g. "config file").

    Raises ``error`` (one line naming the file) for what :func:`check_input_file`
    refuses, bytes that are not UTF-8 and NUL bytes (a binary file).
    """
    path = Path(path)
    check_input_file(path, what, error, max_bytes)
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a UTF-8 text file (byte {exc.start} is not UTF-8); save "
                    f"the {what} as UTF-8 text") from None
    nul = text.find("\x00")
    if nul >= 0:
        line = text.count("\n", 0, nul) + 1
        raise error(f"{path}:{line}: NUL byte: a binary file, not a {what}; give the text file")
    return text
