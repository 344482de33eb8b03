"""UART endpoints: where transmitted bytes go and where received bytes come from.

Pass them to a :class:`~cosim.sync.simulation.Simulation` as
``uart={"UART0": [ScriptedRx([(1e-3, b"hi")]), ConsoleTx()]}``, or to
:meth:`Uart.connect <cosim.iss.peripherals.uart.Uart.connect>` directly.

TX sinks (``transmit(cycle, byte)``) get every byte at the cycle its stop bit ends:
:class:`CaptureTx` records them, :class:`ConsoleTx` prints decoded lines, :class:`FileTx`
appends them to a file. RX sources (``start(uart, now_cycles)``) put bytes on the wire
from scheduled events: :class:`ScriptedRx` at fixed instants, :class:`TcpUart` from a
TCP client (it is a TX sink as well).

Every injection happens at a simulated cycle chosen by the simulation, never by the wall
clock, so the UART's timing model is exact and deterministic. A scripted source makes
the whole run reproducible. A socket does not make the *input* reproducible - which
bytes a poll finds depends on when the client sent them in wall time - but once
injected, each byte is stamped with the cycle of the poll that took it and follows the
same frame timing as any other byte.
"""

from __future__ import annotations

import codecs
import socket
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

from cosim.iss.peripherals.uart import Uart
from cosim.iss.scheduler import ScheduledEvent

LOOPBACK = "127.0.0.1"


class CaptureTx:
    """Records each transmitted byte with the cycle its frame completed."""

    foldable = True  # may hear of a frame after its cycle (the native wake's)

    def __init__(self) -> None:
        self.frames: list[tuple[int, int]] = []

    def transmit(self, cycle: int, byte: int) -> None:
        """Record ``byte`` at ``cycle``."""
        self.frames.append((cycle, byte))

    @property
    def data(self) -> bytes:
        """Everything transmitted so far."""
        return bytes(byte for _cycle, byte in self.frames)

    @property
    def cycles(self) -> list[int]:
        """The completion cycle of each byte."""
        return [cycle for cycle, _byte in self.frames]


class ConsoleTx:
    """Prints the byte stream as text (UTF-8, invalid bytes replaced), a line at a time.

    ``write`` defaults to standard output. Text after the last newline waits for
    :meth:`flush`.
    """

    foldable = True

    def __init__(self, write: Callable[[str], None] | None = None) -> None:
        self._write = write if write is not None else self._stdout
        self._decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        self._line: list[str] = []

    @staticmethod
    def _stdout(text: str) -> None:
        sys.stdout.write(text)
        sys.stdout.flush()

    def transmit(self, cycle: int, byte: int) -> None:
        """Add ``byte``; a newline prints the line."""
        text = self._decoder.decode(bytes((byte,)))
        if not text:
            return
        self._line.append(text)
        if "\n" in text:
            self._write("".join(self._line))
            self._line.clear()

    def flush(self) -> None:
        """Print what is left of the current line."""
        text = "".join(self._line) + self._decoder.decode(b"", final=True)
        self._line.clear()
        if text:
            self._write(text)


class FileTx:
    """Appends each transmitted byte to a file (unbuffered, so the file is always current)."""

    foldable = True

    def __init__(self, path: str | Path, *, truncate: bool = False) -> None:
        self.path = Path(path)
        self._file = open(self.path, "wb" if truncate else "ab", buffering=0)  # noqa: SIM115

    def transmit(self, cycle: int, byte: int) -> None:
        """Append ``byte``."""
        self._file.write(bytes((byte,)))

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> FileTx:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


class ScriptedRx:
    """Bytes a testbench sends: ``[(when, data), ...]``.

    ``when`` is in seconds from reset (rounded to the nearest cycle), or in cycles with
    ``in_cycles=True``; it is the start of the first start bit. The bytes of an entry
    follow back to back, one frame (10 bit times) each, and an entry due while earlier
    bytes are still on the wire follows them. ``data`` may be ``str`` (sent as UTF-8).
    """

    def __init__(self, script: Iterable[tuple[float, bytes | str]], *,
                 in_cycles: bool = False) -> None:
        self.script = [(when, data.encode() if isinstance(data, str) else bytes(data))
                       for when, data in script]
        self.in_cycles = in_cycles
        self._events: list[ScheduledEvent] = []

    def cycle_of(self, when: float, clock_hz: int) -> int:
        """The cycle of a script time."""
        return int(when) if self.in_cycles else round(when * clock_hz)

    def start(self, uart: Uart, now_cycles: int) -> None:
        """Schedule one injection per entry (entries before ``now_cycles`` are skipped)."""
        for event in self._events:
            event.cancel()
        self._events = [
            uart.scheduler.schedule(cycle, self._injector(uart, data),
                                    name=f"{uart.name} scripted RX")
            for cycle, data in ((self.cycle_of(w, uart.clock_hz), d) for w, d in self.script)
            if cycle >= now_cycles]

    @staticmethod
    def _injector(uart: Uart, data: bytes) -> Callable[[int], None]:
        return lambda cycle: uart.inject(cycle, data)


class TcpUart:
    """A TCP server on 127.0.0.1 bridging a UART to one client at a time.

    Transmitted bytes are sent to the client (kept until one connects, so a greeting
    printed before the client attached is not lost). The socket is polled, without
    blocking, only at scheduled events every ``poll_frames`` frame times of simulated
    time: a poll accepts a waiting client, sends what is pending and reads at most
    ``poll_frames`` bytes (what the wire can carry until the next poll; the rest waits
    in the socket), which go on the RX wire at the poll's cycle. ``port=0`` picks a free
    port; read it from :attr:`port`. When the client closes, the next one may connect.
    The polls are events, so a firmware asleep forever still advances time with them.
    See the module docstring for what this does to reproducibility.
    """

    def __init__(self, port: int = 0, *, poll_frames: int = 8) -> None:
        if poll_frames < 1:
            raise ValueError(f"poll_frames must be at least 1, got {poll_frames}")
        self.poll_frames = poll_frames
        self._server = socket.create_server((LOOPBACK, port), backlog=1)
        self._server.setblocking(False)
        self.port: int = self._server.getsockname()[1]
        self._client: socket.socket | None = None
        self._outgoing = bytearray()
        self.injected: list[tuple[int, bytes]] = []  # (poll cycle, bytes put on the wire)
        self.polls = 0
        self._uart: Uart | None = None
        self._next_poll: ScheduledEvent | None = None

    @property
    def connected(self) -> bool:
        """Whether a client is attached."""
        return self._client is not None

    def start(self, uart: Uart, now_cycles: int) -> None:
        """Schedule the first poll at ``now_cycles``."""
        self._uart = uart
        if self._next_poll is not None:
            self._next_poll.cancel()
        self._next_poll = uart.scheduler.schedule(now_cycles, self._poll,
                                                  name=f"{uart.name} TCP poll")

    def transmit(self, cycle: int, byte: int) -> None:
        """Send ``byte`` to the client (or keep it until one connects)."""
        self._outgoing.append(byte)
        self._send_pending()

    def _poll(self, cycle: int) -> None:
        uart = self._uart
        assert uart is not None
        self.polls += 1
        if self._client is None:
            self._accept()
        self._send_pending()
        if self._client is not None:
            data = self._receive(self.poll_frames)
            if data:
                self.injected.append((cycle, data))
                uart.inject(cycle, data)
        self._next_poll = uart.scheduler.schedule(
            cycle + self.poll_frames * uart.frame_cycles, self._poll,
            name=f"{uart.name} TCP poll")

    def _accept(self) -> None:
        try:
            client, _address = self._server.accept()
        except (BlockingIOError, InterruptedError):
            return
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client = client

    def _receive(self, limit: int) -> bytes:
        assert self._client is not None
        try:
            data = self._client.recv(limit)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            self._drop_client()
            return b""
        if not data:  # orderly close by the client
            self._drop_client()
        return data

    def _send_pending(self) -> None:
        if self._client is None or not self._outgoing:
            return
        try:
            sent = self._client.send(self._outgoing)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop_client()
            return
        del self._outgoing[:sent]

    def _drop_client(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def close(self, timeout_s: float = 1.0) -> None:
        """Send what is pending (waiting at most ``timeout_s``), then close everything."""
        if self._client is not None and self._outgoing:
            try:
                self._client.settimeout(timeout_s)
                self._client.sendall(self._outgoing)
                self._outgoing.clear()
            except OSError:
                pass
        self._drop_client()
        self._server.close()

    def __enter__(self) -> TcpUart:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
