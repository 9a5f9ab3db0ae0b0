"""Output files: checked writable before any work, written atomically, never half-written.

One home for what every command that writes a file needs (``--out``, ``--plot``, ``--save``,
``--record``, a report directory):

- :func:`check_output_file` / :func:`check_output_dir` *create and remove* a probe file where
  the output will go, so a path that only looks writable (``/proc/x.csv`` passes
  ``os.access`` for root; a read-only mount; a full disk) is refused before the first
  computation or motor command;
- :func:`atomic_output` yields a temporary path in the target's directory and renames it onto
  the target only when the block succeeds: a reader sees the old file or the whole new one,
  and an error (or Ctrl-C) leaves nothing behind.

Standard library only (the relay's environment has nothing else).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from .errors import InputError

__all__ = [
    "OutputError",
    "atomic_output",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
    "free_bytes",
]


class OutputError(InputError):
    """An output path that cannot be written (reported as one line, exit status 2)."""


def _probe(folder: Path, flag: str, shown: str) -> None:
    """Create and remove a file in ``folder``: the only honest test of writability."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".imrac-probe-", dir=folder)
    except OSError as exc:
        raise OutputError(f"{flag} {shown}: cannot write there ({exc.strerror or exc})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def check_output_file(path: str | os.PathLike[str], flag: str,
                      suffixes: Sequence[str] = ()) -> Path:  # fmt: skip
    """``path`` as a :class:`~pathlib.Path` if a file can be written there, else
    :class:`OutputError` naming ``flag``.

    Parameters
    ----------
    path : path-like
        The output file (it may exist: it will be replaced whole).
    flag : str
        The option that named it, for the message (``--out``).
    suffixes : sequence of str
        Allowed suffixes, lower case with the dot (``(".csv", ".parquet")``); empty: any.

    Examples
    --------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp()
    >>> check_output_file(os.path.join(d, "a.png"), "--plot", (".png",)).name
    'a.png'
    >>> check_output_file(d, "--plot")
    Traceback (most recent call last):
    ...
    imrac._outputs.OutputError: --plot ... is a directory
    """
    text = os.fspath(path)
    shown = repr(text) if len(text) <= 120 else repr(text[:117] + "...")
    if not text or "\x00" in text:
        raise OutputError(f"{flag} needs a file name, got {shown}")
    p = Path(text)
    if suffixes and p.suffix.lower() not in suffixes:
        raise OutputError(f"{flag} must name a {' or '.join(suffixes)} file, got {shown}")
    if p.is_dir():
        raise OutputError(f"{flag} {shown} is a directory")
    if p.exists() and not p.is_file():
        raise OutputError(f"{flag} {shown} exists and is not a regular file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{flag} {shown}: folder {str(parent)!r} does not exist")
    if len(p.name.encode("utf-8", "surrogateescape")) > 200:
        raise OutputError(f"{flag}: file name longer than 200 bytes")
    _probe(parent, flag, shown)
    return p


def check_output_dir(path: str | os.PathLike[str], flag: str) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it is (or can be made) a writable folder.

    Nothing is created: a missing folder is accepted when its nearest existing ancestor is
    writable (the command makes it once its work succeeded).
    """
    text = os.fspath(path)
    shown = repr(text) if len(text) <= 120 else repr(text[:117] + "...")
    if not text or "\x00" in text:
        raise OutputError(f"{flag} needs a folder name, got {shown}")
    p = Path(text)
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe == p and not p.is_dir():
        raise OutputError(f"{flag} {shown} exists and is not a directory")
    if not probe.is_dir():
        raise OutputError(f"{flag} {shown}: {str(probe)[:120]!r} is not a directory")
    _probe(probe, flag, shown)
    return p


def free_bytes(path: str | os.PathLike[str]) -> int:
    """Bytes an unprivileged writer can still use on the file system holding ``path`` (or its
    nearest existing ancestor)."""
    p = Path(os.fspath(path) or ".").absolute()
    while not p.exists() and p.parent != p:
        p = p.parent
    st = os.statvfs(p)
    return int(st.f_bavail) * int(st.f_frsize)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], mode: int = 0o666) -> Iterator[Path]:
    """A temporary path beside ``path``; renamed onto it when the block ends without error.

    Any exception (or KeyboardInterrupt) removes the temporary file and leaves ``path`` as it
    was. The file gets ``mode`` masked by the umask, like a file ``open()`` creates.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name[:60]}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, mode & ~umask)  # mkstemp makes 0600; an output is an ordinary file
        yield Path(tmp)
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    target = Path(path)
    with atomic_output(target) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
    return target
