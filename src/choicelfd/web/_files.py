"""A session file on disk: the one-writer lock taken on the file itself, and reading it unchanged.

A store locks the session file with ``flock`` before SQLite opens it, and holds the lock until
it closes. The lock belongs to the file, not to the name it was opened by: a symbolic link, a
hard link, a relative or an absolute path to the same file all meet the same lock, so two
consoles never write one session. The operating system frees it when the process ends, however
it ends (``kill -9`` included), and no lock file is left behind.

SQLite's own locks are POSIX record locks (``fcntl``), which on Linux and the BSDs are apart
from ``flock``; but a process that closes *any* descriptor of a file drops every POSIX lock it
holds on it. So a second store in the same process is refused from a table of the files this
process holds, before a descriptor is opened. (Windows has no such lock: there a lock file
beside the resolved path stands in for it.)

A file is checked (:func:`read_only`) before it is opened for writing, so a file that is refused,
another program's database say, is left as it was, byte for byte, with no side files.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "SIDE_FILES",
    "FileLock",
    "SessionError",
    "SessionInUseError",
    "is_sqlite",
    "no_new_side_files",
    "read_only",
]


class SessionError(ValueError):
    """A session file that cannot be opened or used; the message names the file and the problem."""


class SessionInUseError(SessionError):
    """The session file is already open in another console (its lock is held)."""


#: The files this process holds, by ``(device, inode)``.
_HELD: set[tuple[int, int]] = set()
_HELD_LOCK = threading.Lock()


def _in_use(session: Path, holder: str) -> SessionInUseError:
    return SessionInUseError(
        f"session file {session} is already open in another choicelfd teach{holder}; stop "
        "that one first, or pass another --session"
    )


class FileLock:
    """An exclusive lock on the session file ``session`` itself, until :meth:`release`.

    :meth:`acquire` creates the file (empty) when it does not exist: the caller removes it again
    if it cannot make a session of it.
    """

    def __init__(self, session: Path) -> None:
        self._session = session
        self._fd: int | None = None
        self._key: tuple[int, int] | None = None

    def acquire(self) -> None:
        """Lock the file, or raise :class:`SessionInUseError` naming the holder."""
        target = self._session.resolve()
        while True:
            with _HELD_LOCK:
                key = _key_of(target)
                if key is not None and key in _HELD:
                    raise _in_use(self._session, f" (process {os.getpid()}, this one)")
                fd = self._open(target)
                try:
                    _lock_fd(fd)
                except BlockingIOError:
                    holder = _holder(fd)
                    os.close(fd)
                    raise _in_use(self._session, holder) from None
                except BaseException:
                    os.close(fd)
                    raise
                key = _key_of_fd(fd)
                if _key_of(target) == key:  # still the file at that path: it is ours
                    _HELD.add(key)
                    self._fd, self._key = fd, key
                    return
            os.close(fd)  # the file was replaced as we locked it: lock the new one

    def _open(self, target: Path) -> int:
        flags = os.O_RDONLY | os.O_CREAT | getattr(os, "O_CLOEXEC", 0)
        try:
            if sys.platform == "win32":  # pragma: no cover - see the module docstring
                return os.open(f"{target}.lock", os.O_RDWR | flags, 0o644)
            return os.open(target, flags, 0o644)
        except OSError as exc:
            raise SessionError(
                f"cannot open session file {self._session} ({exc.strerror}); its directory "
                "must be writable for a new session"
            ) from None

    def release(self) -> None:
        """Free the lock (the file stays)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with _HELD_LOCK:
            if self._key is not None:
                _HELD.discard(self._key)
            os.close(fd)
        if sys.platform == "win32":  # pragma: no cover
            with contextlib.suppress(OSError):
                os.unlink(f"{self._session.resolve()}.lock")


def _key_of(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


def _key_of_fd(fd: int) -> tuple[int, int]:
    st = os.fstat(fd)
    return (st.st_dev, st.st_ino)


if sys.platform == "win32":  # pragma: no cover - exercised on Windows only

    def _lock_fd(fd: int) -> None:
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError as exc:
            raise BlockingIOError(str(exc)) from None

    def _holder(fd: int) -> str:
        return ""

else:
    import fcntl

    def _lock_fd(fd: int) -> None:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def _holder(fd: int) -> str:
        """`` (process N)`` for the process holding ``fd``'s file, where the system says."""
        st = os.fstat(fd)
        where = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
        try:
            with open("/proc/locks", encoding="ascii", errors="replace") as f:
                for line in f:
                    fields = line.split()
                    if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == where:
                        return f" (process {fields[4]})"
        except OSError:
            pass
        return ""


# -- reading a file without changing it ----------------------------------------------------------

#: The files SQLite may make beside a database.
SIDE_FILES = ("-wal", "-shm", "-journal")
_MAGIC = b"SQLite format 3\x00"


def is_sqlite(path: Path) -> bool:
    """Whether ``path`` starts as an SQLite 3 database does (read, nothing written)."""
    with open(path, "rb") as f:
        return f.read(len(_MAGIC)) == _MAGIC


def read_only(path: Path) -> sqlite3.Connection:
    """A connection that reads ``path`` and writes nothing, neither in it nor beside it.

    Without a write-ahead log or a rollback journal beside it, the file is all there is to read,
    and SQLite is told it is immutable, so it makes no ``-shm`` file either; with one, the file
    was left open by a crash, and it is read with its log (which already exists).
    """
    real = path.resolve()  # SQLite keeps its log beside the file a link points to
    logged = any(Path(f"{real}{s}").exists() for s in ("-wal", "-journal"))
    uri = f"{real.as_uri()}?mode=ro{'' if logged else '&immutable=1'}"
    return sqlite3.connect(uri, uri=True, timeout=10.0)


@contextlib.contextmanager
def no_new_side_files(path: Path) -> Iterator[None]:
    """Within, a failure removes the side files (:data:`SIDE_FILES`) that were not there before.

    A session file refused after SQLite opened it for writing (an immutable file, say) keeps
    nothing of the attempt beside it.
    """
    real = path.resolve()
    before = {s for s in SIDE_FILES if Path(f"{real}{s}").exists()}
    try:
        yield
    except BaseException:
        for suffix in SIDE_FILES:
            if suffix not in before:
                with contextlib.suppress(OSError):
                    os.unlink(f"{real}{suffix}")
        raise
