"""Dask scheduler addresses: refuse a bad one fast, before any run starts.

``hystctl sweep``, ``study`` and ``diagnose-sweep`` take a scheduler address from
``--scheduler`` or the environment variable ``HYSTCTL_SCHEDULER`` and hand it to
``distributed.Client``.  Left to itself the client turns a malformed address into an
internal error, waits out its 30 s timeout on a closed port, waits forever on a peer
that accepts and stays silent (its comm handshake is deliberately not subject to a
timeout), and reads the first 8 bytes a non-Dask server sends as a frame length: an
HTTP server's ``b'HTTP/1.1'`` is 3.07 EiB, which ends in a ``MemoryError``.

The policy here:

* :func:`parse_scheduler` accepts only ``tcp://HOST:PORT``, bare ``HOST:PORT``
  (normalised to ``tcp://``) and IPv6 in brackets (``tcp://[::1]:8786``).  ``HOST`` is
  an IPv4 address, a bracketed IPv6 address or a DNS name; ``PORT`` is 1..65535.
  Anything else -- empty, spaces or control characters, over-long, a missing or bad
  port, unbalanced brackets, an unknown protocol, ``inproc://`` (an in-process address
  cannot be reached from a new process), ``tls://`` (hystctl connects without a
  security configuration) -- is a :class:`~hystctl.errors.ConfigError` of one line
  that names the source, the address (quoted short with
  :func:`~hystctl.errors.value_repr`) and the expected form.
* :func:`check_scheduler` then contacts the peer within one deadline (``timeout``
  seconds for the name lookup, the TCP connect and the handshake together) and checks
  that it speaks the Dask protocol: a Dask server writes its handshake as soon as it
  accepts a connection, framed as in ``distributed.comm.tcp`` -- an 8-byte native
  unsigned length, then ``pack_frames_prelude`` (frame count and frame lengths, 8 bytes
  each) and the msgpack-encoded handshake map (``compression``, ``python``,
  ``pickle-protocol``).  At most :data:`HANDSHAKE_LIMIT` bytes are ever read, and a
  length field beyond it is refused, never allocated.  Nothing is written to the peer.
  A refusal, an unreachable host, a failed name lookup, silence, an early close or
  non-Dask bytes are a one-line :class:`~hystctl.errors.ConfigError`.  Every socket is
  closed on every path.

This module uses the standard library only; it never imports ``distributed``.
"""

from __future__ import annotations

import ipaddress
import math
import re
import socket
import struct
import threading
import time
from typing import Any

from hystctl.errors import ConfigError, one_line, value_repr

#: Longest address accepted [characters]; no valid ``tcp://HOST:PORT`` is longer
#: (a DNS name is at most 253 characters).
MAX_ADDRESS_LENGTH = 300

#: Most bytes read from a peer while checking its handshake [bytes].  A Dask handshake
#: is under a hundred bytes; a length field announcing more than this is refused.
HANDSHAKE_LIMIT = 64 * 1024

#: Default deadline of :func:`check_scheduler` for lookup, connect and handshake [s].
DEFAULT_TIMEOUT = 3.0

#: Fewest bytes of a message after its length: frame count, one length, one byte.
_MIN_MESSAGE = 17

#: Most frames a handshake message may announce (it has one).
_MAX_FRAMES = 16

#: The expected form, quoted by every refusal of a malformed address.
EXPECTED_FORM = "give tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786)"

#: What a refusal after contact suggests.
_HINT = "give the address `dask scheduler` prints at start-up (tcp://HOST:8786 by default)"

#: msgpack (fixstr) encodings of the handshake keys ``distributed`` needs from its
#: peer (``Comm.handshake_configuration`` reads these two).
_HANDSHAKE_KEYS = (b"\xabcompression", b"\xafpickle-protocol")

#: msgpack markers of a map (fixmap 0x80..0x8f, map 16, map 32), each as one byte.
_MAP_MARKERS = frozenset(bytes([b]) for b in (*range(0x80, 0x90), 0xDE, 0xDF))

_FRAME_LENGTH = struct.Struct("=Q")  # distributed packs lengths with struct "Q" (native)

_LABEL = r"[A-Za-z0-9_](?:[A-Za-z0-9_-]{0,61}[A-Za-z0-9_])?"
_HOSTNAME = re.compile(rf"{_LABEL}(?:\.{_LABEL})*\.?")
_PRINTABLE = re.compile(r"[\x21-\x7e]*")
_TEXT = re.compile(r"[\x20-\x7e\t\r\n]*")


class _Bad(Exception):
    """Internal: why an address, a connection or a peer is refused (one short phrase)."""


# -- the form -------------------------------------------------------------------------


def parse_scheduler(address: str, source: str = "--scheduler") -> tuple[str, str, int]:
    """Parse and validate a Dask scheduler address, without contacting it.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT``, ``HOST:PORT`` or ``tcp://[IPv6]:PORT``.
    source : str
        Where the address came from (``--scheduler``, ``HYSTCTL_SCHEDULER``); the
        message of a refusal starts with it.

    Returns
    -------
    tuple of (str, str, int)
        The normalised address (``tcp://HOST:PORT``, the form ``distributed.Client``
        accepts; IPv6 in brackets), the host (IPv6 without brackets) and the port.

    Raises
    ------
    hystctl.errors.ConfigError
        The address is not of that form; the one-line message names ``source``, the
        address and the expected form.
    """
    try:
        rest = _strip_scheme(_check_text(address))
        host, port_text = _split_host_port(rest)
        port = _check_port(port_text)
        _check_host(host)
    except _Bad as bad:
        raise ConfigError(one_line(
            f"{source} {value_repr(address)}: not a Dask scheduler address ({bad}); "
            f"{EXPECTED_FORM}")) from None
    shown = f"[{host}]" if ":" in host else host
    return f"tcp://{shown}:{port}", host, port


def _check_text(address: Any) -> str:
    """``address`` if it is a non-empty, short string of printable ASCII; else ``_Bad``."""
    if not isinstance(address, str):
        raise _Bad(f"a {type(address).__name__}, not a string")
    if not address:
        raise _Bad("empty")
    if len(address) > MAX_ADDRESS_LENGTH:
        raise _Bad(f"{len(address)} characters, more than {MAX_ADDRESS_LENGTH}")
    if not _PRINTABLE.fullmatch(address):
        raise _Bad("contains a space, a control character or a non-ASCII character")
    return address


def _strip_scheme(address: str) -> str:
    """``address`` without its ``tcp://``; ``_Bad`` for any other protocol."""
    if "://" not in address:
        return address
    scheme, _, rest = address.partition("://")
    scheme = scheme.lower()
    if scheme == "inproc":
        raise _Bad("an in-process address cannot be reached from another process")
    if scheme == "tls":
        raise _Bad("TLS is not supported: hystctl connects without a security "
                   "configuration")
    if scheme != "tcp":
        raise _Bad(f"protocol {value_repr(scheme)} is not tcp")
    if "://" in rest:
        raise _Bad("more than one '://'")
    return rest


def _split_host_port(rest: str) -> tuple[str, str]:
    """``(host, port text)`` of ``HOST:PORT`` or ``[IPv6]:PORT``; ``_Bad`` otherwise."""
    if "/" in rest or "?" in rest or "#" in rest or "@" in rest:
        raise _Bad("a path, query or user part beside HOST:PORT")
    if rest.startswith("["):
        return _split_bracketed(rest)
    if "[" in rest or "]" in rest:
        raise _Bad("unbalanced brackets")
    host, sep, port = rest.rpartition(":")
    if not sep:
        raise _Bad("no ':PORT'")
    if ":" in host:
        raise _Bad("too many ':'; an IPv6 address goes in brackets, e.g. tcp://[::1]:8786")
    return host, port


def _split_bracketed(rest: str) -> tuple[str, str]:
    """``(IPv6 host, port text)`` of ``[IPv6]:PORT``; ``_Bad`` otherwise."""
    host, sep, tail = rest[1:].partition("]")
    if not sep or "[" in host or "[" in tail or "]" in tail:
        raise _Bad("unbalanced brackets")
    try:
        ipaddress.IPv6Address(host)
    except ValueError:
        raise _Bad(f"{value_repr(host)} in brackets is not an IPv6 address") from None
    if not tail.startswith(":"):
        raise _Bad("no ':PORT' after the bracketed address")
    return host, tail[1:]


def _check_port(text: str) -> int:
    """The port ``text`` names, 1..65535; ``_Bad`` otherwise."""
    if not text:
        raise _Bad("no port after ':'")
    if not (text.isascii() and text.isdigit()):
        raise _Bad(f"port {value_repr(text)} is not a number")
    port = int(text) if len(text) <= 5 else 0
    if not 1 <= port <= 65535:
        raise _Bad(f"port {value_repr(text)} is outside 1..65535")
    return port


def _check_host(host: str) -> None:
    """``_Bad`` unless ``host`` is an IP address or a well-formed DNS name."""
    if not host:
        raise _Bad("no host before ':PORT'")
    if ":" in host:  # bracketed IPv6, already validated
        return
    if all(c.isdigit() or c == "." for c in host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            raise _Bad(f"{value_repr(host)} is not an IPv4 address") from None
        return
    if len(host) > 253 or not _HOSTNAME.fullmatch(host):
        raise _Bad(f"{value_repr(host)} is not a host name")


# -- the peer -------------------------------------------------------------------------


def check_scheduler(address: str, source: str = "--scheduler",
                    timeout: float = DEFAULT_TIMEOUT) -> str:
    """Parse ``address`` and check, in bounded time, that a Dask scheduler answers there.

    Call this before any run starts.  The name lookup, the TCP connect and the read of
    the peer's handshake share one deadline of ``timeout`` seconds, whatever the peer
    does (refuse, stay silent, trickle bytes, send garbage); at most
    :data:`HANDSHAKE_LIMIT` bytes are read and nothing is written.

    Parameters
    ----------
    address : str
        The scheduler address, as :func:`parse_scheduler` accepts it.
    source : str
        Where the address came from (``--scheduler``, ``HYSTCTL_SCHEDULER``); the
        message of a refusal starts with it.
    timeout : float
        Deadline for the whole check [s], finite and positive.

    Returns
    -------
    str
        The normalised address, ``tcp://HOST:PORT`` (for ``distributed.Client``).

    Raises
    ------
    hystctl.errors.ConfigError
        The address is malformed, cannot be reached (name not found, connection
        refused, unreachable, no answer in time) or the peer is not a Dask scheduler
        (silent, closed early, a length beyond the limit, not a Dask handshake).  The
        message is one line naming ``source`` and the address.
    ValueError
        ``timeout`` is not a finite positive number (a programming error).
    """
    normal, host, port = parse_scheduler(address, source)
    if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
        raise ValueError(f"timeout must be a finite positive number of seconds, "
                         f"not {timeout!r}")
    deadline = time.monotonic() + timeout
    named = f"{source} {value_repr(address)}"
    try:
        sock = _connect(_resolve(host, port, deadline, timeout), deadline, timeout)
    except _Bad as bad:
        raise ConfigError(one_line(
            f"{named}: cannot connect to {normal} ({bad}); start the scheduler or "
            f"{_HINT}")) from None
    try:
        _read_handshake(sock, deadline, timeout)
    except _Bad as bad:
        raise ConfigError(one_line(
            f"{named}: {normal} is not a Dask scheduler ({bad}); {_HINT}")) from None
    finally:
        sock.close()
    return normal


def _resolve(host: str, port: int, deadline: float, timeout: float) -> list[tuple]:
    """``getaddrinfo`` of ``host``, bounded by ``deadline`` (a DNS name is looked up in a
    daemon thread, since ``getaddrinfo`` itself has no timeout); ``_Bad`` on failure."""
    numeric = ":" in host or all(c.isdigit() or c == "." for c in host)
    if numeric:
        return _lookup(host, port, socket.AI_NUMERICHOST)
    box: dict[str, Any] = {}

    def look_up() -> None:
        try:
            box["infos"] = _lookup(host, port, 0)
        except _Bad as bad:
            box["bad"] = bad

    thread = threading.Thread(target=look_up, name="hystctl-scheduler-lookup", daemon=True)
    thread.start()
    thread.join(max(0.0, deadline - time.monotonic()))
    if "bad" in box:
        raise box["bad"]
    if "infos" not in box:  # the thread is left to finish on its own (a daemon)
        raise _Bad(f"name lookup of {value_repr(host)} took more than {timeout:g} s")
    return box["infos"]


def _lookup(host: str, port: int, flags: int) -> list[tuple]:
    """``socket.getaddrinfo`` for a TCP connection; ``_Bad`` on failure."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                   proto=socket.IPPROTO_TCP, flags=flags)
    except (OSError, UnicodeError) as exc:
        raise _Bad(f"host {value_repr(host)} not found: {_reason(exc)}") from None
    if not infos:
        raise _Bad(f"host {value_repr(host)} has no address")
    return infos


def _connect(infos: list[tuple], deadline: float, timeout: float) -> socket.socket:
    """A socket connected to the first of ``infos`` that accepts before ``deadline``."""
    last: _Bad | None = None
    for family, kind, proto, _, sockaddr in infos:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        try:
            sock = socket.socket(family, kind, proto)
        except OSError as exc:  # e.g. IPv6 disabled on this host
            last = _Bad(_reason(exc))
            continue
        try:
            sock.settimeout(remaining)
            sock.connect(sockaddr)
        except TimeoutError:
            sock.close()
            last = _Bad(f"no answer within {timeout:g} s")
        except OSError as exc:
            sock.close()
            last = _Bad(_reason(exc))
        else:
            return sock
    raise last or _Bad(f"no answer within {timeout:g} s")


def _reason(exc: BaseException) -> str:
    """A short lower-case phrase for an ``OSError`` (e.g. ``connection refused``)."""
    if isinstance(exc, ConnectionRefusedError):
        return "connection refused"
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return one_line(text).lower()[:120]


def _read_handshake(sock: socket.socket, deadline: float, timeout: float) -> None:
    """Read the peer's first message within ``deadline`` and ``_Bad`` unless it is a
    Dask handshake (``distributed.comm.tcp`` framing, msgpack map with its keys)."""
    head = _recv_exactly(sock, _FRAME_LENGTH.size, deadline, timeout, 0)
    (total,) = _FRAME_LENGTH.unpack(head)
    if not _MIN_MESSAGE <= total <= HANDSHAKE_LIMIT - _FRAME_LENGTH.size:
        if _TEXT.fullmatch(head.decode("latin-1")):
            raise _Bad(f"it sent text {value_repr(head)}..., not a Dask handshake")
        raise _Bad(f"its first 8 bytes announce a {total}-byte message; a Dask "
                   f"handshake has {_MIN_MESSAGE} bytes to {HANDSHAKE_LIMIT // 1024} KiB")
    body = _recv_exactly(sock, total, deadline, timeout, len(head))
    frame = _first_frame(body)
    if frame[:1] not in _MAP_MARKERS or not all(k in frame for k in _HANDSHAKE_KEYS):
        raise _Bad("its first message is not a Dask handshake "
                   "(no msgpack map with 'compression' and 'pickle-protocol')")


def _first_frame(body: bytes) -> bytes:
    """Frame 0 of a message body (``pack_frames_prelude`` then the frames); ``_Bad``
    when the frame count or the first length does not fit in ``body``."""
    size = _FRAME_LENGTH.size
    (count,) = _FRAME_LENGTH.unpack_from(body, 0)
    if not 1 <= count <= _MAX_FRAMES or size * (1 + count) >= len(body):
        raise _Bad(f"its first message announces {count} frames; a Dask handshake has 1")
    (length,) = _FRAME_LENGTH.unpack_from(body, size)
    start = size * (1 + count)
    if not 0 < length <= len(body) - start:
        raise _Bad(f"its first frame announces {length} bytes, more than the message holds")
    return body[start:start + length]


def _recv_exactly(sock: socket.socket, n: int, deadline: float, timeout: float,
                  before: int) -> bytes:
    """Exactly ``n`` (at most :data:`HANDSHAKE_LIMIT`) bytes from ``sock`` by
    ``deadline``; ``_Bad`` if the peer is silent, trickles too slowly or closes.
    ``before`` is how many bytes were read earlier (for the message)."""
    if n > HANDSHAKE_LIMIT:  # the callers never ask for more; a guard all the same
        raise _Bad(f"a {n}-byte message is more than {HANDSHAKE_LIMIT} bytes")
    buf = bytearray()
    while len(buf) < n:
        remaining = deadline - time.monotonic()
        got = before + len(buf)
        try:
            if remaining <= 0:
                raise TimeoutError
            sock.settimeout(remaining)
            chunk = sock.recv(n - len(buf))
        except TimeoutError:
            what = "nothing" if not got else f"only {got} bytes"
            raise _Bad(f"it sent {what} within {timeout:g} s; a Dask scheduler sends "
                       f"its handshake at once") from None
        except OSError as exc:
            raise _Bad(f"reading its handshake failed after {got} bytes: "
                       f"{_reason(exc)}") from None
        if not chunk:
            what = "without a handshake" if not got else f"after {got} bytes"
            raise _Bad(f"it closed the connection {what}")
        buf += chunk
    return bytes(buf)
