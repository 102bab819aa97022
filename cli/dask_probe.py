"""A Dask scheduler's handshake, checked before ``distributed.Client`` connects (``study --dask``).

``distributed`` trusts the first bytes it reads: an address that answers but is not a Dask
scheduler (a web server, an SSH daemon) gives it a garbage frame length, and it tries to allocate
that much (exabytes). A scheduler speaks first: on accepting a connection it writes its handshake
message, an 8-byte little-endian length, then the frames, whose msgpack payload names
``pickle-protocol``. ``probe_scheduler`` reads that message (at most MAX_HANDSHAKE_BYTES) within
the timeout and refuses anything else in one line.
"""

from __future__ import annotations

import socket
import struct
import time
from urllib.parse import urlsplit

from calsim.files.exceptions import InputError

MAX_HANDSHAKE_BYTES = 64 * 1024  # a scheduler's handshake is under 100 bytes
HANDSHAKE_MARK = b"pickle-protocol"


def _endpoint(address: str) -> tuple[str, int] | None:
    """(host, port) of a plain TCP address (``tcp://HOST:PORT`` or ``HOST:PORT``), else None (TLS, inproc, ...)."""
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        port = parts.port
    except ValueError:
        raise InputError(f"--dask {address!r}: the port must be a number from 0 to 65535") from None
    if parts.scheme != "tcp" or parts.hostname is None or port is None:
        return None
    return parts.hostname, port


def _read(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("closed")
        data += chunk
    return data


def probe_scheduler(address: str, timeout_s: float) -> None:
    """InputError unless a Dask scheduler's handshake arrives from ``address`` within ``timeout_s``."""
    endpoint = _endpoint(address)
    if endpoint is None:
        return  # not plain TCP: distributed's own checks apply
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection(endpoint, timeout=timeout_s)
    except OSError as exc:
        raise InputError(f"no Dask scheduler answers at {address} ({exc.strerror or exc})") from None
    with sock:
        try:
            (length,) = struct.unpack("<Q", _read(sock, 8, deadline))
            if not 0 < length <= MAX_HANDSHAKE_BYTES:
                raise ValueError
            body = _read(sock, length, deadline)
        except TimeoutError:
            raise InputError(f"{address} answers but is not a Dask scheduler: no Dask handshake within {timeout_s:g} s (--dask-timeout-s)") from None
        except (ValueError, ConnectionError, OSError):
            raise InputError(f"{address} answers but is not a Dask scheduler: its first bytes are no Dask handshake") from None
    if HANDSHAKE_MARK not in body:
        raise InputError(f"{address} answers but is not a Dask scheduler: its first bytes are no Dask handshake")
