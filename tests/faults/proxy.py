"""A fault-injecting TCP proxy on loopback, between an executive and its backend.

``FaultProxy(target_port)`` listens on a free loopback port and forwards each accepted
connection to ``127.0.0.1:target_port``, byte for byte, in both directions. Faults:

* ``stall()``: stop forwarding (connections stay open, bytes wait) until ``resume()``;
* ``delay(seconds)``: hold every chunk this long before forwarding it;
* ``drop(fraction)``: drop this fraction of chunks at random (a lossy, corrupting link);
* ``cut()``: close every connection and refuse new ones until ``restore()``.

Threads only; every blocking call has a timeout, and ``close()`` ends them all.
"""

from __future__ import annotations

import random
import select
import socket
import threading
import time


class FaultProxy:
    def __init__(self, target_port: int, seed: int = 0) -> None:
        self.target = ("127.0.0.1", target_port)
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind(("127.0.0.1", 0))
        self._server.listen(16)
        self._server.settimeout(0.1)
        self.port = self._server.getsockname()[1]
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self._lock = threading.Lock()
        self._pairs: list[tuple[socket.socket, socket.socket]] = []
        self._flowing = threading.Event()
        self._flowing.set()
        self._open = True  # accepting connections
        self._closed = threading.Event()
        self._delay = 0.0
        self._drop = 0.0
        self._rng = random.Random(seed)
        self._threads = [threading.Thread(target=self._accept, daemon=True, name="proxy-accept")]
        self._threads[0].start()

    # -- faults ----------------------------------------------------------------------------
    def stall(self) -> None:
        self._flowing.clear()

    def resume(self) -> None:
        self._flowing.set()

    def delay(self, seconds: float) -> None:
        self._delay = max(0.0, seconds)

    def drop(self, fraction: float) -> None:
        self._drop = min(max(fraction, 0.0), 1.0)

    def cut(self) -> None:
        with self._lock:
            self._open = False
            pairs, self._pairs = self._pairs, []
        for a, b in pairs:
            _close(a)
            _close(b)

    def restore(self) -> None:
        with self._lock:
            self._open = True
        self._flowing.set()

    def close(self) -> None:
        self._closed.set()
        self._flowing.set()
        self.cut()
        _close(self._server)
        for thread in self._threads:
            thread.join(2.0)

    # -- forwarding ------------------------------------------------------------------------
    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            with self._lock:
                accepting = self._open
            if not accepting:
                _close(client)
                continue
            try:
                upstream = socket.create_connection(self.target, timeout=1.0)
            except OSError:
                _close(client)
                continue
            with self._lock:
                self._pairs.append((client, upstream))
            for src, dst in ((client, upstream), (upstream, client)):
                thread = threading.Thread(target=self._pump, args=(src, dst), daemon=True)
                self._threads.append(thread)
                thread.start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while not self._closed.is_set():
                readable, _, _ = select.select([src], [], [], 0.1)
                if not readable:
                    continue
                # a stalled link keeps the bytes: read them only once it flows again
                while not self._flowing.wait(0.1):
                    if self._closed.is_set():
                        return
                chunk = src.recv(65536)
                if not chunk:
                    break
                if self._delay:
                    time.sleep(self._delay)
                if self._drop and self._rng.random() < self._drop:
                    continue
                dst.sendall(chunk)
        except (OSError, ValueError):  # ValueError: the other direction closed src (fd -1)
            pass
        finally:
            _close(src)
            _close(dst)


def _close(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    try:
        sock.close()
    except OSError:
        pass
