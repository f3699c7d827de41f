"""An output folder owned by one run: a lock, no stale outputs mixed in, and files that are either
complete or named as partial.

:class:`RunDirectory` is entered before any work starts. It checks that the folder can be
created and written, takes an exclusive lock (a second run on the same folder fails at once
with a one-line error), and refuses a folder that holds an earlier run's outputs unless
``overwrite`` is set, in which case they are removed first.

Every output is written under its partial name (:meth:`RunDirectory.partial`: ``poses.csv`` ->
``poses.partial.csv``, ``tum`` -> ``tum.partial``) and renamed to its final name when complete
(:meth:`RunDirectory.commit`), so a killed run leaves complete files and files whose names say
they are partial, never a half-written file under a final name.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
from pathlib import Path
from types import TracebackType

from raptor.errors import InputError

#: The lock file inside an output folder while a run writes to it.
LOCK_NAME = ".raptor.lock"


def partial_name(name: str) -> str:
    """``poses.csv`` -> ``poses.partial.csv``; ``tum`` -> ``tum.partial``."""
    p = Path(name)
    return f"{p.stem}.partial{p.suffix}" if p.suffix else f"{name}.partial"


def check_output_file(path: Path, option: str, *, overwrite: bool) -> None:
    """Check before the run that ``path`` (a single output file outside the run folder, e.g.
    ``--bag-out``) can be written: not a folder, not an existing file unless ``overwrite``, and
    its folder exists (or can be created) and is writable.

    Raises:
        InputError: a one-line reason naming ``option``.
    """
    if path.is_dir():
        raise InputError(f"{option} names a folder, not a file", path)
    if path.exists() and not overwrite:
        raise InputError(f"{option} exists (pass --overwrite to replace it)", path)
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{option}: cannot create its folder ({e.strerror})", parent) from None
    if not os.access(parent, os.W_OK):
        raise InputError(f"{option}: its folder is not writable", parent)


class RunDirectory:
    """The output folder of one run (a context manager; see the module docstring).

    Args:
        root: the folder (created when missing).
        overwrite: remove an earlier run's outputs instead of refusing the folder.
        option: the command-line option that named it, for error messages.
    """

    def __init__(self, root: str | Path, *, overwrite: bool = False,
                 option: str = "--out") -> None:
        self.root = Path(root)
        self.overwrite = overwrite
        self.option = option
        self._fd: int | None = None

    # ---------------------------------------------------------------- ownership
    def open(self) -> RunDirectory:
        """Create, lock and clear the folder (see the class docstring).

        Raises:
            InputError: the path is a file, cannot be created or written, another run holds
                the lock, or it holds earlier outputs and ``overwrite`` is off.
        """
        if self.root.exists() and not self.root.is_dir():
            raise InputError(f"{self.option} names a file, not a folder", self.root)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.root / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise InputError(f"{self.option}: cannot write to the output folder "
                             f"({e.strerror})", self.root) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.EAGAIN, errno.EACCES):
                raise InputError(f"{self.option}: another raptor run is writing to this "
                                 "folder", self.root) from None
            raise
        self._fd = fd
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        try:
            self._clear_earlier_outputs()
        except BaseException:
            self.close()
            raise
        return self

    def _clear_earlier_outputs(self) -> None:
        earlier = sorted(p.name for p in self.root.iterdir() if p.name != LOCK_NAME)
        if not earlier:
            return
        if not self.overwrite:
            shown = ", ".join(earlier[:4]) + (", ..." if len(earlier) > 4 else "")
            raise InputError(f"{self.option} holds an earlier run's outputs ({shown}): pass "
                             "--overwrite to replace them, or choose another folder", self.root)
        for name in earlier:
            path = self.root / name
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()

    def close(self) -> None:
        """Release the lock (the lock file is removed)."""
        if self._fd is None:
            return
        try:
            (self.root / LOCK_NAME).unlink(missing_ok=True)
        finally:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> RunDirectory:
        return self.open()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # ---------------------------------------------------------------- outputs
    def final(self, name: str) -> Path:
        """The final path of output ``name``."""
        return self.root / name

    def partial(self, name: str) -> Path:
        """Where output ``name`` is written until it is complete (:func:`partial_name`)."""
        return self.root / partial_name(name)

    def commit(self, name: str) -> Path:
        """Rename the complete output ``name`` from its partial name to its final one."""
        src, dst = self.partial(name), self.final(name)
        if dst.is_dir() and not dst.is_symlink():
            shutil.rmtree(dst)
        os.replace(src, dst)
        return dst

    def commit_contents(self, name: str) -> list[Path]:
        """Move every file of the partial folder ``name`` into the run folder (outputs that a
        writer puts into one folder, such as the evaluation's report), then remove it."""
        staging = self.partial(name)
        moved = []
        for p in sorted(staging.iterdir()):
            dst = self.root / p.name
            os.replace(p, dst)
            moved.append(dst)
        staging.rmdir()
        return moved
