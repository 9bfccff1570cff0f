"""In-memory stand-ins for the two wires of a flight, for campaign flights in one process (tools.memory_flight).

- :class:`DatagramPipe`: the UDP link between the vehicle and the offboard loop. Each end sends whole datagrams
  (bytes that pymavlink packed, several frames in one as the vehicle batches them); the other end receives them in
  order, none merged or split, each either queued for ``recv`` or handed at once to a sink (``deliver_to``: the
  offboard link parses on the sender's thread instead of a reader thread's). An optional relay (``relay``, e.g.
  ``sim_bridge.memory_relay.MemoryRelay``) decides each datagram's fate on the way, as ``sim_bridge.udp_relay`` does
  between sockets.
- Lockstep without a second thread: :meth:`DatagramPipe.drive` runs the vehicle's loop as a coroutine (a greenlet)
  of the calling thread. It runs until its end of the pipe would wait for a datagram, and resumes as soon as the
  calling thread sends it one. The two sides of the lockstep handshake then take turns exactly as they do over UDP
  (the vehicle runs only while the loop waits for its next sync), with a switch of a few microseconds where two
  processes wake each other through the kernel.
- :class:`MemoryBus`: the Zenoh session the mocap pose travels through, with the calls the two ends use
  (``declare_publisher(key).put(payload)``, ``declare_subscriber(key, callback)``, ``matching_status``). ``put``
  runs the subscribers' callbacks at once with the payload bytes of the native codec: the pose has reached the
  subscriber's slot before the vehicle announces its seq, which the lockstep contract has the loop wait for over
  real Zenoh.

Nothing is decoded or changed here: what goes in is what comes out (unless a relay drops or copies it).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

import greenlet

__all__ = ["DatagramPipe", "PipeEnd", "MemoryBus"]


class PipeEnd:
    """One end of a :class:`DatagramPipe`: ``send`` to the other end; ``recv``/``wait`` for what it sent (or a
    sink set with ``deliver_to`` gets it)."""

    __slots__ = ("name", "address", "_pipe", "_cond", "_inbox", "_sink", "_peer", "_closed", "_bound", "sent",
                 "received", "dropped_unbound")

    def __init__(self, name: str, pipe: DatagramPipe, *, bound: bool = True) -> None:
        self.name = name
        self.address = ("memory", name)
        """What a receiver sees as the source address of this end's datagrams (``udpin`` learns it)."""
        self._pipe = pipe
        self._cond = threading.Condition(threading.Lock())  # a receiver waiting outside the coroutine
        self._inbox: deque[bytes] = deque()
        self._sink: Callable[[bytes, object], None] | None = None
        self._peer: PipeEnd | None = None
        self._closed = False
        self._bound = bound
        self.sent = 0
        self.received = 0
        self.dropped_unbound = 0
        """Datagrams that came before this end was bound (``bind`` / ``deliver_to``): lost, as on an unbound port."""

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def peer_address(self):
        """The source address of what this end receives (the other end's ``address``)."""
        return self._peer.address

    def bind(self) -> None:
        """Receive from now on (an end made with ``bound=False`` drops what comes before, as an unbound port)."""
        self._bound = True

    def deliver_to(self, sink: Callable[[bytes, object], None]) -> None:
        """Bind, and from now on hand each datagram for this end to ``sink(data, source_address)`` on the sender's
        thread (what is queued already goes first, in order)."""
        while (data := self.recv()) is not None:
            sink(data, self.peer_address)
        self._sink = sink
        self._bound = True

    def wait_first(self, timeout_s: float) -> bool:
        """Until this end has received a datagram (True) or ``timeout_s`` of wall time passed. A driven coroutine
        on the other side is resumed meanwhile: its own wall-clock re-sends are what is waited for."""
        deadline = time.monotonic() + timeout_s
        while self.received == 0 and not self._inbox:
            if time.monotonic() >= deadline or self._closed:
                return False
            if not self._pipe.resume():
                self.wait(0.001)
            elif self.received == 0 and not self._inbox:
                time.sleep(0.0002)
        return True

    def send(self, data: bytes) -> None:
        """Send one datagram to the other end (gone without a trace if either end is closed, as over UDP)."""
        pipe = self._pipe
        peer = self._peer
        if self._closed or peer._closed:
            return
        self.sent += 1
        relay = pipe.relay
        for copy in (bytes(data),) if relay is None else relay.forward(self.name, bytes(data)):
            peer._arrive(copy)
        pipe._resume(peer)

    def _arrive(self, data: bytes) -> None:
        if not self._bound:
            self.dropped_unbound += 1
            return
        sink = self._sink
        if sink is not None:
            self.received += 1
            sink(data, self.peer_address)
            return
        with self._cond:
            self._inbox.append(data)
            self._cond.notify_all()

    def recv(self) -> bytes | None:
        """The oldest waiting datagram, or None."""
        if not self._inbox:  # nothing waits (the lockstep vehicle asks before every wait): no lock needed to say so
            return None
        with self._cond:
            if not self._inbox:
                return None
            self.received += 1
            return self._inbox.popleft()

    def wait(self, timeout_s: float) -> bool:
        """Until a datagram waits: True; False after ``timeout_s`` or once closed. Inside the driven coroutine
        (:meth:`DatagramPipe.drive`) this hands the thread back to whoever resumed it, whatever the timeout: the
        coroutine goes on when that side sends again."""
        pipe = self._pipe
        if not self._inbox and not self._closed and pipe._in_coroutine():
            pipe._yield()
            return bool(self._inbox)
        cond = self._cond
        with cond:
            if not self._inbox and timeout_s > 0.0 and not self._closed:
                cond.wait_for(lambda: self._inbox or self._closed, timeout_s)
            return bool(self._inbox)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._sink = None
            self._cond.notify_all()


class DatagramPipe:
    """Two connected ends, ``vehicle`` and ``offboard``; ``relay`` (or None) sees every datagram: ``forward(sender
    end name, data) -> the datagrams to deliver`` (none, one, copies, or held ones released)."""

    def __init__(self, relay=None) -> None:
        self.relay = relay
        self.vehicle = PipeEnd("vehicle", self)
        self.offboard = PipeEnd("offboard", self, bound=False)
        """Unbound until the offboard link takes it: what the vehicle sends before is lost, as over UDP, where a
        lockstep vehicle starts first and re-sends its sync until it is answered."""
        self.vehicle._peer = self.offboard
        self.offboard._peer = self.vehicle
        self._co: greenlet.greenlet | None = None
        self._co_end: PipeEnd | None = None
        self._co_thread: int | None = None
        self.error: BaseException | None = None
        """What the driven coroutine raised, if it did (it then ended)."""

    # -- the driven coroutine ----------------------------------------------------------------------------------------
    def drive(self, end: PipeEnd, target: Callable[[], object]) -> None:
        """Run ``target()`` as a coroutine of this thread, reading ``end``: it starts now and runs until it first
        waits on ``end``, then resumes whenever this thread sends a datagram to ``end``. Its return value (or
        exception) comes out of :meth:`finish`."""
        if self._co is not None:
            raise RuntimeError("this pipe already drives a coroutine")

        def body():
            try:
                return target()
            except BaseException as exc:  # noqa: BLE001 - kept for the caller: an error must not look like a send's
                self.error = exc
                return None

        self._co = greenlet.greenlet(body)
        self._co_end = end
        self._co_thread = threading.get_ident()
        self._co.switch()

    def finish(self, max_switches: int = 100):
        """Resume the coroutine until it returns (its ``target`` must see that it should stop: set its stop flag
        first); its return value, or None if it did not end."""
        co = self._co
        for _ in range(max_switches):
            if co is None or co.dead:
                break
            result = co.switch()
            if co.dead:
                return result
        return None

    def _in_coroutine(self) -> bool:
        co = self._co
        return co is not None and greenlet.getcurrent() is co

    def _yield(self) -> None:
        relay = self.relay
        if relay is not None:  # what the relay held back goes before anyone waits (sim_bridge.memory_relay)
            for receiver, data in relay.release_held():
                (self.vehicle if receiver == "vehicle" else self.offboard)._arrive(data)
            if self._co_end._inbox:
                return
        self._co.parent.switch()

    def _resume(self, end: PipeEnd) -> None:
        if end is self._co_end:
            self.resume()

    def resume(self) -> bool:
        """Let the coroutine run until it waits again; False if there is none this thread can resume."""
        co = self._co
        if co is None or co.dead or threading.get_ident() != self._co_thread or greenlet.getcurrent() is co:
            return False
        co.switch()
        return True

    def close(self) -> None:
        self.vehicle.close()
        self.offboard.close()


class _Payload:
    __slots__ = ("_data",)

    def __init__(self, data: bytes) -> None:
        self._data = data

    def to_bytes(self) -> bytes:
        return self._data


class _Sample:
    """What a subscriber callback gets: ``key_expr`` and ``payload.to_bytes()``, as a ``zenoh.Sample``."""

    __slots__ = ("key_expr", "payload")

    def __init__(self, key: str, data: bytes) -> None:
        self.key_expr = key
        self.payload = _Payload(data)


class _Matching:
    __slots__ = ("_bus", "_key")

    def __init__(self, bus: MemoryBus, key: str) -> None:
        self._bus, self._key = bus, key

    @property
    def matching(self) -> bool:
        return bool(self._bus._subscribers.get(self._key))


class _Publisher:
    __slots__ = ("_bus", "key", "put_count")

    def __init__(self, bus: MemoryBus, key: str) -> None:
        self._bus, self.key = bus, key
        self.put_count = 0

    @property
    def matching_status(self) -> _Matching:
        return _Matching(self._bus or MemoryBus(), self.key)

    def put(self, payload) -> None:
        bus = self._bus
        if bus is None:
            raise RuntimeError(f"publisher on {self.key!r} was undeclared")
        data = bytes(payload)
        self.put_count += 1
        for callback in tuple(bus._subscribers.get(self.key, ())):
            callback(_Sample(self.key, data))

    def undeclare(self) -> None:
        self._bus = None


class _Subscriber:
    __slots__ = ("_bus", "_key", "_callback")

    def __init__(self, bus: MemoryBus, key: str, callback) -> None:
        self._bus, self._key, self._callback = bus, key, callback

    def undeclare(self) -> None:
        subs = self._bus._subscribers.get(self._key)
        if subs is not None and self._callback in subs:
            subs.remove(self._callback)


class MemoryBus:
    """A Zenoh session's publish/subscribe on exact keys, in memory (see the module docstring). Context manager;
    ``close`` is a no-op for the sessions' owner to call as it would ``zenoh.Session.close``."""

    def __init__(self) -> None:
        self._subscribers: dict[str, list] = {}

    def declare_publisher(self, key: str, **_qos) -> _Publisher:
        """``express``/``congestion_control`` do not apply: a put is delivered before it returns."""
        return _Publisher(self, str(key))

    def declare_subscriber(self, key: str, callback) -> _Subscriber:
        if not callable(callback):
            raise TypeError("MemoryBus subscribers take a callback")
        self._subscribers.setdefault(str(key), []).append(callback)
        return _Subscriber(self, str(key), callback)

    def close(self) -> None:
        pass

    def __enter__(self) -> MemoryBus:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

