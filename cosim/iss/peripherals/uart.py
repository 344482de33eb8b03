"""A UART (8N1) with a one-byte transmit holding register, timed by the baud rate.

A frame is 10 bit times: start bit, 8 data bits, stop bit. A bit time is BRR CPU cycles,
an integer; its reset value is the board's ``baud`` option as ``round(clock_hz / baud)``
(to the nearest cycle, at least 1), so the rate actually simulated is ``clock_hz / BRR``
(115200 baud on a 50 MHz core: BRR = 434, 115207 baud, one frame = 4340 cycles). Like
the timer, nothing is stepped bit by bit: each frame is one scheduled event.

Transmit: a write of DR (timed, so its cycle is exact) with the shifter idle starts a
frame at that cycle; it completes 10 * BRR cycles later, when the byte is handed to the
TX endpoints with the completion cycle. A write while a frame is on the wire goes to the
holding register and clears TXE; when the frame completes the held byte starts at once
(frames back to back) and TXE sets again. A frame completing with nothing held sets TC.
A write while TXE is clear replaces the held byte (the earlier one is lost, as on
hardware; ``tx_overwritten`` counts them). Writes with CR.TE clear are ignored. BRR is
latched at the start of each frame.

Receive: endpoints put bytes on the RX wire with :meth:`Uart.inject`; the bytes follow
each other back to back, each frame taking 10 bit times, and a byte is received at the
end of its stop bit. With CR.RE clear it is dropped; if RXNE is still set (the previous
byte unread) OVR sets and the new byte is lost; otherwise DR takes it and RXNE sets.
Reading DR clears RXNE. Flag state changes only at events and register accesses, so
reads need no exact instant: only writes of DR and CR are timed.

Interrupt: one line, pended by every event that sets an enabled flag - TXE (TXEIE),
including a write to the idle shifter, which leaves the holding register empty again;
TC (TCIE); RXNE and OVR (RXNEIE) - and by a CR write enabling an interrupt whose flag is
already set. That is what the level-sensitive line of a real UART does for handlers that
clear or mask their cause (one left asserted does not re-enter here). A pend caused by a
register write goes through an event at the write's cycle, so the CPU takes it at the
next instruction-block boundary.

Registers (offsets from the base):
  0x00 DR   write: transmit a byte (timed); read: last received byte, clears RXNE
  0x04 SR   TXE(0, RO) TC(1, W1C) RXNE(2, RO) OVR(3, W1C)
  0x08 CR   TE(0) RE(1) TXEIE(2) TCIE(3) RXNEIE(4) (timed write)
  0x0C BRR  bit time in CPU cycles (24 bits, 0 reads as 0 but counts as 1)

SR and CR reads can be served natively (:mod:`cosim.sync.fastregs`), and DR writes
into the empty holding register while a frame is on the wire: with a ``mirror`` record,
SR and the holding register live in it (C changes them too), CR and whether the shifter
is busy are written there at every change, and the DR writes C served wait in its log
until :attr:`tx_writes` or the next DR write in Python folds them in.

The frame's end can be lent to the native wake (:meth:`lend_tx`, through the mirror): C
completes frames as :meth:`_tx_done` does, and :meth:`take_tx_back` hands them to the
sinks (each one that may hear of a frame after its cycle: ``foldable``), in order, at
their cycles, before Python looks at the UART again.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Protocol

from cosim.iss.peripherals.device import IrqLine, RegisterDevice
from cosim.iss.scheduler import CycleScheduler, ScheduledEvent
from cosim.iss.system.registers import Register, RegisterBank

CR_TE, CR_RE, CR_TXEIE, CR_TCIE, CR_RXNEIE = (1 << i for i in range(5))
SR_TXE, SR_TC, SR_RXNE, SR_OVR = 1, 2, 4, 8
BITS_PER_FRAME = 10  # start + 8 data + stop
DR, SR, CR, BRR = 0x00, 0x04, 0x08, 0x0C


def bit_cycles_for(clock_hz: int, baud: int) -> int:
    """CPU cycles per bit for ``baud`` on a ``clock_hz`` core: rounded, at least 1."""
    if baud <= 0:
        raise ValueError(f"baud must be positive, got {baud}")
    return max(1, round(clock_hz / baud))


class UartTxSink(Protocol):
    """Receives each transmitted byte at the cycle its stop bit ends."""

    def transmit(self, cycle: int, byte: int) -> None:
        """``byte`` (0-255) finished transmitting at ``cycle``."""
        ...


class UartRxSource(Protocol):
    """Puts bytes on a UART's RX wire (through :meth:`Uart.inject`) from scheduled events."""

    def start(self, uart: Uart, now_cycles: int) -> None:
        """Schedule the first events; called on connection and after every reset."""
        ...


class Uart(RegisterDevice):
    """The UART; connect TX sinks and RX sources with :meth:`connect`."""

    _held: int | None  # the holding register while no mirror holds it
    _shifter: int | None  # the byte on the wire
    _tx_event: ScheduledEvent | None  # the end of its frame

    def __init__(self, name: str, base: int, *, scheduler: CycleScheduler,
                 irq: IrqLine | None, clock_hz: int, baud: int = 115200) -> None:
        self.scheduler = scheduler
        self._irq = irq
        self.clock_hz = clock_hz
        self.baud = baud
        self._reset_brr = bit_cycles_for(clock_hz, baud)
        self.tx_sinks: list[UartTxSink] = []
        self.rx_sources: list[UartRxSource] = []
        self.mirror: Any = None  # a UartMirror while SR and CR reads are served natively
        self._tx_lent: tuple[ScheduledEvent, bool] | None = None  # (event, left the heap)
        self._init_state()
        super().__init__(name, base)

    @property
    def sr(self) -> int:
        """The status flags (TXE TC RXNE OVR)."""
        mirror = self.mirror
        return self._sr if mirror is None else mirror.sr

    @sr.setter
    def sr(self, flags: int) -> None:
        self._sr = flags
        mirror = self.mirror
        if mirror is not None:
            mirror.sr = flags

    @property
    def _holding(self) -> int | None:
        mirror = self.mirror
        if mirror is None:
            return self._held
        return mirror.holding if mirror.holding_full else None

    @_holding.setter
    def _holding(self, byte: int | None) -> None:
        self._held = byte
        mirror = self.mirror
        if mirror is not None:
            mirror.holding_full, mirror.holding = int(byte is not None), byte or 0

    @property
    def tx_writes(self) -> list[tuple[int, int]]:
        """(cycle, byte) of every accepted DR write."""
        mirror = self.mirror
        if mirror is not None and mirror.log_len:
            self._fold_tx_log(mirror)
        return self._tx_writes

    def _fold_tx_log(self, mirror: Any) -> None:
        count = mirror.log_len
        self._tx_writes += zip(mirror.log_cycles[:count], mirror.log_bytes[:count],
                               strict=True)
        mirror.log_len = 0

    # --- the native wake --------------------------------------------------------------

    @property
    def irq_line(self) -> IrqLine | None:
        """The NVIC line the UART pends (None: none)."""
        return self._irq

    @property
    def tx_event(self) -> ScheduledEvent | None:
        """The scheduled end of the frame on the wire (None: the shifter is idle)."""
        return self._tx_event

    def lend_tx(self) -> int | None:
        """Lend the frame end to the native wake (through the mirror): the event leaves
        the scheduler, and C completes frames as :meth:`_tx_done` would. Returns the
        exception a TXE or TC pends (-1: none), or None when it cannot be lent (no frame
        on the wire, a sink that must hear of each frame at once)."""
        mirror, event = self.mirror, self._tx_event
        if mirror is None or event is None or event.cancelled or self._shifter is None or \
                not all(getattr(sink, "foldable", False) for sink in self.tx_sinks):
            return None
        self._tx_lent = (event, self.scheduler.withdraw(event))
        self._tx_event = None
        mirror.tx_cycle, mirror.tx_sequence = event.cycle, event.sequence
        mirror.shifter, mirror.frame_cycles = self._shifter, self.frame_cycles
        mirror.tx_log_len, mirror.wake_held = 0, 1
        irq = self._irq
        mirror.wake_irq = -1 if irq is None else 16 + irq.number
        return int(mirror.wake_irq)

    def take_tx_back(self) -> None:
        """Hand the frames the wake completed to the sinks, in order, and put the next
        frame end, if one is on the wire, back in the scheduler."""
        mirror, lent = self.mirror, self._tx_lent
        if mirror is None or lent is None:
            return
        self._tx_lent, mirror.wake_held = None, 0
        for k in range(mirror.tx_log_len):
            cycle, byte = int(mirror.tx_log_cycles[k]), int(mirror.tx_log_bytes[k])
            self.transmitted.append((cycle, byte))
            for sink in self.tx_sinks:
                sink.transmit(cycle, byte)
        mirror.tx_log_len = 0
        event, popped = lent
        if not mirror.shifter_busy:
            self._shifter = None
            self._tx_event = None
            return
        self._shifter = int(mirror.shifter)
        if popped:
            self._tx_event = self.scheduler.restore(event, mirror.tx_cycle, mirror.tx_sequence)
        else:
            self._tx_event = self.scheduler.schedule_drawn(
                mirror.tx_cycle, mirror.tx_sequence, self._tx_done, event.name)

    def mirror_registers(self, mirror: Any) -> None:
        """Keep SR, CR, the holding register and the shifter's state in ``mirror`` (a
        ``UartMirror``) from now on."""
        mirror.sr, mirror.cr = self._sr, self.bank.values[CR]
        mirror.holding_full, mirror.holding = int(self._held is not None), self._held or 0
        mirror.shifter_busy, mirror.log_len = int(self._shifter is not None), 0
        self.mirror = mirror

    def _init_state(self) -> None:
        self.sr = SR_TXE | SR_TC
        self.rdr = 0
        self._shifter = None
        self._held = None  # the holding register (in the mirror while there)
        self._holding = None
        self._tx_event = None
        self._rx_queue: deque[int] = deque()
        self._rx_byte: int | None = None  # the frame on the RX wire
        self._rx_event: ScheduledEvent | None = None
        self._tx_writes: list[tuple[int, int]] = []   # (cycle, byte) of accepted DR writes
        self.transmitted: list[tuple[int, int]] = []  # (completion cycle, byte)
        self.received: list[tuple[int, int]] = []     # (cycle, byte) taken into DR
        self.overruns: list[tuple[int, int]] = []     # (cycle, lost byte)
        self.dropped: list[tuple[int, int]] = []      # (cycle, byte) arriving with RE clear
        self.tx_overwritten = 0
        self._cr_shadow = 0

    def _build_bank(self) -> RegisterBank:
        return RegisterBank(self.name, self.base, [
            Register("DR", DR, writable_mask=0xFF, on_read=self._read_dr, timed=True,
                     description="write: transmit (timed); read: received byte"),
            Register("SR", SR, on_read=lambda _now: self.sr, on_write=self._write_sr,
                     description="TXE TC RXNE OVR"),
            Register("CR", CR, writable_mask=0x1F, on_write=self._write_cr, timed=True,
                     description="TE RE TXEIE TCIE RXNEIE"),
            Register("BRR", BRR, writable_mask=0xFFFFFF, reset=self._reset_brr,
                     description="bit time, CPU cycles"),
        ])

    # --- endpoints ------------------------------------------------------------------

    def connect(self, endpoint: Any, now_cycles: int = 0) -> None:
        """Attach a TX sink (has ``transmit``), an RX source (has ``start``) or both."""
        is_sink = callable(getattr(endpoint, "transmit", None))
        is_source = callable(getattr(endpoint, "start", None))
        if not (is_sink or is_source):
            raise TypeError(f"{self.name}: {type(endpoint).__name__} is neither a UART TX "
                            f"sink (transmit) nor an RX source (start)")
        if is_sink:
            self.tx_sinks.append(endpoint)
        if is_source:
            self.rx_sources.append(endpoint)
            endpoint.start(self, now_cycles)

    def reset(self) -> None:
        """Idle, empty, BRR from the baud option; RX sources schedule their bytes again."""
        self.take_tx_back()
        super().reset()
        for event in (self._tx_event, self._rx_event):
            if event is not None:
                event.cancel()
        mirror, self.mirror = self.mirror, None
        self._init_state()
        if mirror is not None:
            self.mirror_registers(mirror)
        for source in self.rx_sources:
            source.start(self, 0)

    # --- timing ---------------------------------------------------------------------

    @property
    def bit_cycles(self) -> int:
        """The current bit time in CPU cycles (BRR, at least 1)."""
        return max(1, self.bank.values[BRR])

    @property
    def frame_cycles(self) -> int:
        """One frame (10 bit times) in CPU cycles."""
        return BITS_PER_FRAME * self.bit_cycles

    def is_timed(self, address: int, is_write: bool) -> bool:
        """DR and CR writes; reads only see state that changes at events and writes."""
        return is_write and super().is_timed(address, is_write)

    # --- interrupt --------------------------------------------------------------------

    @property
    def _cr(self) -> int:
        return self.bank.values[CR]

    def _enabled_flags(self, cr: int) -> int:
        flags = 0
        if cr & CR_TXEIE:
            flags |= SR_TXE
        if cr & CR_TCIE:
            flags |= SR_TC
        if cr & CR_RXNEIE:
            flags |= SR_RXNE | SR_OVR
        return flags

    def _raise(self, flag: int) -> None:
        """From an event: pend at once if ``flag``'s interrupt is enabled."""
        if self._irq is not None and flag & self._enabled_flags(self._cr):
            self._irq.pend()

    def _raise_after_write(self, now_cycles: int) -> None:
        """From a register write: pend through an event, so the CPU stops to take it."""
        if self._irq is not None:
            irq = self._irq
            self.scheduler.schedule(now_cycles, lambda _cycle: irq.pend(),
                                    name=f"{self.name} irq")

    # --- registers ----------------------------------------------------------------------

    def write(self, address: int, size_bytes: int, value: int, now_cycles: int) -> None:
        """A software write; DR takes the low byte of a write to its offset 0."""
        offset = address - self.base
        if self._tx_lent is not None and offset & ~3 != CR:
            self.take_tx_back()  # (the wake sees it and returns)
        if offset & ~3 == DR:
            if offset == DR:  # not through the bank: a sub-word merge would read DR
                self._write_dr(value, now_cycles)
            return
        super().write(address, size_bytes, value, now_cycles)
        if offset & ~3 == CR and self.mirror is not None:
            self.mirror.cr = self.bank.values[CR]

    def _read_dr(self, _now: int) -> int:
        self.sr &= ~SR_RXNE
        return self.rdr

    def _write_sr(self, value: int, _now: int) -> None:
        self.sr &= ~(value & (SR_TC | SR_OVR))

    def _write_cr(self, value: int, now_cycles: int) -> None:
        before = self._enabled_flags(self._cr_shadow)
        self._cr_shadow = value
        newly = self._enabled_flags(value) & ~before
        if newly & self.sr:
            self._raise_after_write(now_cycles)

    def _write_dr(self, value: int, now_cycles: int) -> None:
        if not self._cr & CR_TE:
            return
        byte = value & 0xFF
        mirror = self.mirror
        if mirror is not None and mirror.log_len:
            self._fold_tx_log(mirror)  # (the bytes C took came first)
        self._tx_writes.append((now_cycles, byte))
        self.sr &= ~SR_TC
        if self._shifter is None:
            self._start_tx(byte, now_cycles)
            if self._cr & CR_TXEIE:  # the holding register is empty again at once
                self._raise_after_write(now_cycles)
            return
        if self._holding is not None:
            self.tx_overwritten += 1
        self._holding = byte
        self.sr &= ~SR_TXE

    # --- transmit ----------------------------------------------------------------------

    def _start_tx(self, byte: int, cycle: int) -> None:
        self._shifter = byte
        if self.mirror is not None:
            self.mirror.shifter_busy = 1
        self._tx_event = self.scheduler.schedule(cycle + self.frame_cycles, self._tx_done,
                                                 name=f"{self.name} TX")

    def _tx_done(self, cycle: int) -> None:
        byte = self._shifter
        assert byte is not None
        self.transmitted.append((cycle, byte))
        for sink in self.tx_sinks:
            sink.transmit(cycle, byte)
        if self._holding is not None:
            held, self._holding = self._holding, None
            self._start_tx(held, cycle)
            self.sr |= SR_TXE
            self._raise(SR_TXE)
        else:
            self._shifter = None
            if self.mirror is not None:
                self.mirror.shifter_busy = 0
            self._tx_event = None
            self.sr |= SR_TC
            self._raise(SR_TC)

    # --- receive -------------------------------------------------------------------------

    def inject(self, cycle: int, data: bytes) -> None:
        """Put ``data`` on the RX wire; the first start bit begins at ``cycle`` or, if the
        wire is busy, right after the frames already on it (back to back)."""
        self._rx_queue.extend(data)
        if self._rx_byte is None and self._rx_queue:
            self._start_rx(cycle)

    def _start_rx(self, cycle: int) -> None:
        self._rx_byte = self._rx_queue.popleft()
        self._rx_event = self.scheduler.schedule(cycle + self.frame_cycles, self._rx_done,
                                                 name=f"{self.name} RX")

    def _rx_done(self, cycle: int) -> None:
        byte = self._rx_byte
        assert byte is not None
        self._rx_byte = None
        self._rx_event = None
        if not self._cr & CR_RE:
            self.dropped.append((cycle, byte))
        elif self.sr & SR_RXNE:
            self.overruns.append((cycle, byte))
            self.sr |= SR_OVR
            self._raise(SR_OVR)
        else:
            self.received.append((cycle, byte))
            self.rdr = byte
            self.sr |= SR_RXNE
            self._raise(SR_RXNE)
        if self._rx_queue:
            self._start_rx(cycle)
