"""Byte transports for MAVLink endpoints, named by URL, with no MAVLink in them.

    udp:HOST:PORT      bind HOST:PORT and answer whoever the link accepts (alias udpin:)
    udpout:HOST:PORT   send to HOST:PORT from an ephemeral port; receive on that port
    tcp:HOST:PORT      connect to a TCP server
    tcpin:HOST:PORT    listen on HOST:PORT and serve one client at a time

PORT 0 on udp:/tcpin: lets the kernel choose a free port (`local_address` tells which);
that is how the launcher picks ports without a race. Datagram transports hand up one
datagram at a time (the MAVLink parser is reset per datagram); stream transports hand up
chunks of a byte stream. Sends never block: a full socket buffer drops the packet and
counts it (`send_dropped`), and socket errors are counted, never swallowed silently. A send
with no peer to send to yet (a listening endpoint before its peer's first packet, a tcpin:
with no client) goes nowhere and is counted apart (`send_no_peer`): on a clean run those are
the heartbeats the listening side sends while it waits, one a second, not losses.
"""

from __future__ import annotations

import dataclasses
import select
import socket

from ..errors import ConfigError

RECV_BUFFER = 65536
_SCHEMES = ("udp", "udpin", "udpout", "tcp", "tcpin")


@dataclasses.dataclass(frozen=True)
class Endpoint:
    scheme: str
    host: str
    port: int

    @property
    def url(self) -> str:
        return f"{self.scheme}:{self.host}:{self.port}"


def parse_endpoint(url: str) -> Endpoint:
    """'udp:127.0.0.1:14560' -> Endpoint; a ConfigError naming the URL otherwise."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in _SCHEMES or not parts[1]:
        raise ConfigError(f"bad MAVLink endpoint {url!r}: expected SCHEME:HOST:PORT with SCHEME one of "
                          f"{', '.join(_SCHEMES)} (e.g. udp:127.0.0.1:14560)")
    try:
        port = int(parts[2])
    except ValueError:
        raise ConfigError(f"bad MAVLink endpoint {url!r}: port {parts[2]!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"bad MAVLink endpoint {url!r}: port {port} out of range")
    scheme = "udp" if parts[0] == "udpin" else parts[0]
    if port == 0 and scheme in ("udpout", "tcp"):
        raise ConfigError(f"bad MAVLink endpoint {url!r}: a destination needs a port")
    return Endpoint(scheme, parts[1], port)


class Transport:
    """What the link needs from a transport."""

    is_stream = False
    send_dropped = 0
    send_no_peer = 0
    send_errors = 0

    def send(self, data: bytes) -> bool: ...

    def receive(self, timeout_s: float) -> list[tuple[bytes, object]]:
        """Wait up to timeout_s for data, then return everything pending: [(bytes, source)]."""

    def fileno(self) -> int: ...

    def close(self) -> None: ...


def _timeout_ms(timeout_s: float) -> int:
    return 0 if timeout_s <= 0 else max(1, int(timeout_s * 1000 + 0.999))


class UdpTransport(Transport):
    """UDP, listening (udp:) or sending to a fixed destination (udpout:).

    A listening endpoint answers `peer`, which the link sets from packets it accepted.
    """

    def __init__(self, endpoint: Endpoint):
        self.endpoint = endpoint
        family = socket.AF_INET6 if ":" in endpoint.host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            if endpoint.scheme == "udp":
                self.sock.bind((endpoint.host, endpoint.port))
                self.peer = None
            else:
                self.peer = socket.getaddrinfo(endpoint.host, endpoint.port, family, socket.SOCK_DGRAM)[0][4]
                # A loopback destination gets a loopback source: nothing listens beyond this host.
                loopback = self.peer[0] in ("127.0.0.1", "::1")
                self.sock.bind((self.peer[0] if loopback else ("::" if family == socket.AF_INET6 else "0.0.0.0"), 0))
        except OSError as exc:
            self.sock.close()
            raise ConfigError(f"cannot open MAVLink endpoint {endpoint.url}: {exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self.fixed_peer = endpoint.scheme == "udpout"
        self._poll = select.poll()
        self._poll.register(self.sock.fileno(), select.POLLIN)
        self._buffer = bytearray(RECV_BUFFER)
        self.send_dropped = 0
        self.send_no_peer = 0
        self.send_errors = 0

    @property
    def local_address(self) -> tuple:
        return self.sock.getsockname()

    def send(self, data: bytes) -> bool:
        peer = self.peer
        if peer is None:
            self.send_no_peer += 1
            return False
        try:
            self.sock.sendto(data, peer)
            return True
        except BlockingIOError:
            self.send_dropped += 1
        except OSError:  # e.g. ECONNREFUSED reported by a previous ICMP: count, keep going
            self.send_errors += 1
        return False

    def receive(self, timeout_s: float) -> list[tuple[bytes, object]]:
        # Poll first, and poll again after each datagram: a poll that finds nothing costs
        # less than a receive that fails (a syscall and a raised BlockingIOError).
        out = []
        ready = self._poll.poll
        if not ready(_timeout_ms(timeout_s)):
            return out
        recv, buffer = self.sock.recvfrom_into, self._buffer
        while True:
            try:
                n, source = recv(buffer)
                out.append((bytes(buffer[:n]), source))
            except BlockingIOError:
                return out
            except OSError:  # ICMP errors surface on receive too
                self.send_errors += 1
            if not ready(0):
                return out

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


class TcpTransport(Transport):
    """TCP client (tcp:) or single-client server (tcpin:); a byte stream."""

    is_stream = True

    def __init__(self, endpoint: Endpoint, connect_timeout_s: float = 10.0):
        self.endpoint = endpoint
        self.listener: socket.socket | None = None
        self.sock: socket.socket | None = None
        self.send_dropped = 0
        self.send_no_peer = 0
        self.send_errors = 0
        self.peer = None
        try:
            if endpoint.scheme == "tcpin":
                self.listener = socket.create_server((endpoint.host, endpoint.port))
                self.listener.setblocking(False)
            else:
                self.sock = socket.create_connection((endpoint.host, endpoint.port), timeout=connect_timeout_s)
                self._configure(self.sock)
                self.peer = self.sock.getpeername()
        except OSError as exc:
            if self.listener is not None:
                self.listener.close()
            raise ConfigError(f"cannot open MAVLink endpoint {endpoint.url}: {exc.strerror or exc}") from None

    @staticmethod
    def _configure(sock: socket.socket) -> None:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)

    @property
    def local_address(self) -> tuple:
        return (self.listener or self.sock).getsockname()

    def _drop_client(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock = None
        self.peer = None

    def send(self, data: bytes) -> bool:
        if self.sock is None:
            self.send_no_peer += 1
            return False
        try:
            sent = self.sock.send(data)
            if sent == len(data):
                return True
            self.send_dropped += 1  # a partial write desynchronizes nothing: the parser resyncs
        except BlockingIOError:
            self.send_dropped += 1
        except OSError:
            self.send_errors += 1
            if self.listener is not None:
                self._drop_client()
        return False

    def receive(self, timeout_s: float) -> list[tuple[bytes, object]]:
        watched = [s for s in (self.listener, self.sock) if s is not None]
        readable, _, _ = select.select(watched, [], [], max(0.0, timeout_s))
        out: list[tuple[bytes, object]] = []
        if self.listener is not None and self.listener in readable:
            try:
                client, address = self.listener.accept()
            except BlockingIOError:
                client = None
            if client is not None:
                self._drop_client()
                self._configure(client)
                self.sock, self.peer = client, address
        if self.sock is not None and self.sock in readable:
            while True:
                try:
                    data = self.sock.recv(RECV_BUFFER)
                except BlockingIOError:
                    break
                except OSError:
                    data = b""
                if not data:  # peer closed
                    if self.listener is None:
                        raise ConnectionError(f"{self.endpoint.url}: the peer closed the connection")
                    self._drop_client()
                    break
                out.append((data, self.peer))
        return out

    def fileno(self) -> int:
        return (self.sock or self.listener).fileno()

    def close(self) -> None:
        self._drop_client()
        if self.listener is not None:
            self.listener.close()


def open_transport(url: str) -> Transport:
    endpoint = parse_endpoint(url)
    if endpoint.scheme in ("udp", "udpout"):
        return UdpTransport(endpoint)
    return TcpTransport(endpoint)
