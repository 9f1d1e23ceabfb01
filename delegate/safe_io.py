"""Assets are read as regular files only.

Every file hdfx reads on behalf of a stage (the stage and its layers, textures, IES
profiles, OCIO configs, effect files) goes through :func:`check_regular_file` first: the
path is ``stat``'ed (following links; a link loop is ``ELOOP``) and must be a regular
file.  A FIFO, a device, a socket or a folder is refused before anything opens it, so a
named pipe can never block a render.  :func:`read_regular_file` then opens with
``O_NONBLOCK`` and checks the opened file again with ``fstat`` (a path swapped for a FIFO
between the two calls still cannot block).

Callers turn :class:`~hdfx.errors.AssetFileError` into an error or a warning with a
fallback, as their asset's rules say (README "Failure behaviour").
"""
from __future__ import annotations

import os
import stat

from .errors import AssetFileError

__all__ = ["check_regular_file", "read_regular_file", "file_kind"]


def file_kind(mode: int) -> str:
    """A word for what a ``st_mode`` is: 'a named pipe (FIFO)', 'a folder', ..."""
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO)"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def check_regular_file(path: str, what: str = "file") -> os.stat_result:
    """``os.stat(path)`` when ``path`` is an existing regular file, else AssetFileError
    naming ``what`` and ``path`` (missing, a link loop, a FIFO, a device, a folder)."""
    path = os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise AssetFileError(f"{what} {path} not found") from None
    except OSError as exc:
        raise AssetFileError(f"{what} {path} cannot be read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise AssetFileError(f"{what} {path} is {file_kind(st.st_mode)}, not a regular file")
    return st


def read_regular_file(path: str, what: str = "file") -> bytes:
    """The bytes of the regular file ``path`` (see :func:`check_regular_file`)."""
    path = os.fspath(path)
    check_regular_file(path, what)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise AssetFileError(f"{what} {path} cannot be read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise AssetFileError(f"{what} {path} is {file_kind(st.st_mode)}, not a regular file")
        chunks = []
        while True:
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                break
            chunks.append(chunk)
        return b"".join(chunks)
    except OSError as exc:
        raise AssetFileError(f"{what} {path} cannot be read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
