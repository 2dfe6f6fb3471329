"""The team key: the shared secret that authenticates the team link (HMAC-SHA256).

There is no default key and a mission file holds none (a key in a file that is committed
and shared is a key in clear). ``fp-flight fly`` with peers takes it from a file given
with ``--team-key-file PATH`` or, failing that, from the environment variable
:data:`ENV_TEAM_KEY`; never from the command line, where every user of the machine can
read it (``ps``). The key is the file's bytes (or the variable's UTF-8), less one trailing
newline; at least :data:`MIN_KEY_BYTES` bytes. Make one with e.g.
``(umask 077; openssl rand -hex 32 > team.key)`` and copy it to every drone.

On POSIX a key file must be a regular file that neither its group nor others may read,
write or run (mode 600 or 400, as ssh asks of a private key): a wider mode is refused,
naming the ``chmod`` that fixes it.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Mapping

from fp_flight.errors import BadInput

ENV_TEAM_KEY = "FP_FLIGHT_TEAM_KEY"
"""Environment variable read for the team key when no key file is given."""
MIN_KEY_BYTES = 16
"""Shortest team key accepted (16 random bytes are 128 bits, the tag length)."""
MAX_KEY_FILE_BYTES = 4096
"""Largest key file read (a bigger one is a wrong file, not a key)."""
KEY_FILE_FLAG = "--team-key-file"


def check_team_key(key: bytes | None) -> bytes:
    """``key`` as bytes if it can key the team link; raises ``ValueError`` if it is
    missing or shorter than :data:`MIN_KEY_BYTES`, ``TypeError`` if it is not bytes."""
    if key is None:
        raise ValueError("a team link needs a team key (none given)")
    if not isinstance(key, bytes | bytearray):
        raise TypeError(f"team key must be bytes, not {type(key).__name__}")
    if len(key) < MIN_KEY_BYTES:
        raise ValueError(f"team key is {len(key)} bytes; at least {MIN_KEY_BYTES} needed")
    return bytes(key)


def team_key_from(key_file: str | None, environ: Mapping[str, str]) -> bytes:
    """The team key from ``key_file`` if given, else from ``environ[ENV_TEAM_KEY]`` (see
    the module docstring). Raises :class:`~fp_flight.errors.BadInput` with a one-line
    message naming the file or the variable if neither is given or the key is unfit."""
    if key_file is not None:
        return _checked(_read_key_file(key_file), f"{KEY_FILE_FLAG} {key_file}")
    text = environ.get(ENV_TEAM_KEY)
    if text is None:
        raise BadInput(f"peers given but no team key: pass {KEY_FILE_FLAG} PATH (a file "
                       f"only you can read, chmod 600) or set {ENV_TEAM_KEY}")
    return _checked(_strip_newline(text.encode("utf-8", "surrogateescape")), ENV_TEAM_KEY)


def _checked(key: bytes, where: str) -> bytes:
    if len(key) < MIN_KEY_BYTES:
        raise BadInput(f"{where}: the team key is {len(key)} bytes; at least {MIN_KEY_BYTES}"
                       " are needed (make one with: openssl rand -hex 32)")
    return key


def _strip_newline(data: bytes) -> bytes:
    for end in (b"\r\n", b"\n"):
        if data.endswith(end):
            return data[: -len(end)]
    return data


def _read_key_file(path: str) -> bytes:
    where = f"{KEY_FILE_FLAG} {path}"
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as err:
        raise BadInput(f"{where}: {err.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise BadInput(f"{where}: not a regular file")
        mode = stat.S_IMODE(st.st_mode)
        if os.name == "posix" and mode & 0o077:
            raise BadInput(f"{where}: mode {mode:03o} lets others read or change the key; "
                           f"chmod 600 {path}")
        if st.st_size > MAX_KEY_FILE_BYTES:
            raise BadInput(f"{where}: {st.st_size} bytes is no key (at most "
                           f"{MAX_KEY_FILE_BYTES})")
        data = os.read(fd, MAX_KEY_FILE_BYTES + 1)
    except OSError as err:
        raise BadInput(f"{where}: {err.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > MAX_KEY_FILE_BYTES:
        raise BadInput(f"{where}: more than {MAX_KEY_FILE_BYTES} bytes is no key")
    return _strip_newline(data)
