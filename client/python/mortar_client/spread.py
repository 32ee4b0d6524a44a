"""One streaming call spread over several gateways, as client/spread_stream.h in the C++ client: a
stream to each, opened on its first message; each message goes to the up gateway with the
fewest rays in flight that has room (max_in_flight unanswered a stream); answers are decoded in
message order whichever stream brought them. A stream that ends UNAVAILABLE rests its gateway
and puts its unanswered messages back at the head of the queue for the others (ray queries are
pure: sending one twice is safe); any other error ends the call.

The calling thread hands messages out and decodes; a thread per stream reads its answers.
"""

import collections
import queue
import threading
import time

import grpc

from mortar_client.errors import MortarError


class _Leg:
    """The stream to one gateway."""

    def __init__(self, gateway):
        self.gateway = gateway
        self.requests = queue.SimpleQueue()  # encoded messages; None ends the stream
        self.unanswered = collections.deque()  # message indices given to it, in order
        self.closed = False  # its requests ended (None queued)
        self.done = False
        self.call = None
        self.thread = None

    def request_iterator(self):
        while True:
            item = self.requests.get()
            if item is None:
                return
            yield item


class SpreadCall:
    """Run() sends `messages` (each with .rays; encode(m) gives its bytes) on the streams of
    `gateways` (a GatewaySet whose Gateway objects carry stream[kind]) and calls decode(answer,
    m) for each in order. annotate(details, m) names a failed message's ray in the input."""

    def __init__(self, gateways, kind, messages, encode, decode, annotate, timeout, metadata,
                 max_in_flight):
        self._set = gateways
        self._kind = kind
        self._messages = messages
        self._encode = encode
        self._decode = decode
        self._annotate = annotate
        self._end = None if timeout is None else time.monotonic() + timeout
        self._metadata = metadata
        self._max_in_flight = max_in_flight
        self._window = max_in_flight * len(gateways)
        self._cv = threading.Condition()
        # Under _cv:
        self._legs = [None] * len(gateways)
        self._failed = [False] * len(gateways)
        self._queue = collections.deque(range(len(messages)))  # to send, in index order
        self._data = {}  # encoded messages, until answered
        self._answers = {}
        self._next_new = 0  # the first message never sent
        self._delivered = 0
        self._error = None
        self._cancelled = False

    def run(self):
        ok = False
        try:
            self._deliver_all()
            ok = self._error is None
        finally:
            self._close(cancel=not ok)
        if self._error is not None:
            raise self._error

    # --- The calling thread -----------------------------------------------------------------
    def _deliver_all(self):
        while self._delivered < len(self._messages):
            with self._cv:
                while self._error is None and self._delivered not in self._answers:
                    if not self._dispatch() and not self._any_pending():
                        # Nothing to wait for: no stream holds a message, none can take one.
                        self._error = self._set.none_up(self._kind + "Stream")
                        break
                    self._cv.wait()
                if self._error is not None:
                    return
                answer = self._answers.pop(self._delivered)
            m = self._messages[self._delivered]
            self._delivered += 1
            self._decode(answer, m)

    def _dispatch(self):
        """Under _cv: hands out what can go now; False when the head of the queue cannot go
        anywhere (no gateway has room)."""
        while self._queue:
            i = self._queue[0]
            if i >= self._next_new and i >= self._delivered + self._window:
                return True  # a new message waits for the window; answers will open it
            g = self._pick()
            if g is None:
                return False
            self._queue.popleft()
            self._send(i, g)
        return True

    def _usable(self, g, up):
        """Whether gateway g may take a message now: not failed in this call, and with room on
        its stream, or (no stream yet) out of its rest. An open stream counts whatever the rest:
        it is the one a probe opened, or another call's failure this stream has not seen."""
        if self._failed[g]:
            return False
        leg = self._legs[g]
        if leg is None:
            return up
        return not leg.done and not leg.closed and len(leg.unanswered) < self._max_in_flight

    def _pick(self):
        g = self._set.pick(self._usable)
        if g is None and not any(self._legs):
            # Every gateway resting before any stream opened: ask the first to come back.
            g = self._set.pick_or_probe(self._usable)
        return g

    def _any_pending(self):
        return any(leg is not None and not leg.done and leg.unanswered for leg in self._legs)

    def _send(self, i, g):
        if self._legs[g] is None:
            self._open(g)
        leg = self._legs[g]
        if i not in self._data:
            self._data[i] = self._encode(self._messages[i])
        self._next_new = max(self._next_new, i + 1)
        leg.unanswered.append(i)
        self._set.add_rays(g, self._messages[i].rays)
        leg.requests.put(self._data[i])

    def _open(self, g):
        leg = _Leg(g)
        timeout = None if self._end is None else max(self._end - time.monotonic(), 0.001)
        stream = self._set.gateways[g].stream[self._kind]
        leg.call = stream(leg.request_iterator(), timeout=timeout, metadata=self._metadata)
        leg.thread = threading.Thread(target=self._read, args=(leg,), daemon=True)
        self._legs[g] = leg
        leg.thread.start()

    def _close(self, cancel):
        """Ends every stream (cleanly after success, else cancelled) and waits for them."""
        with self._cv:
            self._cancelled = cancel
            legs = [leg for leg in self._legs if leg is not None]
            for leg in legs:
                if cancel:
                    leg.call.cancel()
                leg.closed = True
                leg.requests.put(None)
        for leg in legs:
            leg.thread.join()

    # --- A stream's thread ------------------------------------------------------------------
    def _read(self, leg):
        error = None
        try:
            for answer in leg.call:
                with self._cv:
                    if not leg.unanswered:
                        self._fail(MortarError(grpc.StatusCode.INTERNAL,
                                               f"the server at {self._target(leg)} sent an "
                                               "answer before its message"))
                        leg.call.cancel()
                        break
                    i = leg.unanswered.popleft()
                    self._answers[i] = answer
                    self._data.pop(i, None)
                    self._set.add_rays(leg.gateway, -self._messages[i].rays)
                    self._set.mark_up(leg.gateway)
                    self._cv.notify_all()
        except grpc.RpcError as e:
            error = e
        with self._cv:
            self._ended(leg, error)
            leg.done = True
            self._cv.notify_all()

    def _target(self, leg):
        return self._set.gateways[leg.gateway].target

    def _fail(self, error):
        if self._error is None:
            self._error = error
        self._cv.notify_all()

    def _ended(self, leg, error):
        """Under _cv: a stream's end. UNAVAILABLE requeues its unanswered messages."""
        for i in leg.unanswered:
            self._set.add_rays(leg.gateway, -self._messages[i].rays)
        code = None if error is None else error.code()
        if code == grpc.StatusCode.UNAVAILABLE:
            self._set.mark_down(leg.gateway, code, error.details())
        if self._error is not None or self._cancelled:
            pass  # the call failed already, or this is its cancellation
        elif code == grpc.StatusCode.UNAVAILABLE:
            self._failed[leg.gateway] = True
            self._queue = collections.deque(sorted([*self._queue, *leg.unanswered]))
        elif error is not None:
            m = self._messages[leg.unanswered[0]] if leg.unanswered else None
            details = error.details() or ""
            self._fail(MortarError(code, self._annotate(details, m) if m else details))
        elif leg.unanswered or not leg.closed:
            self._fail(MortarError(grpc.StatusCode.INTERNAL,
                                   f"the server at {self._target(leg)} ended its stream with "
                                   f"{len(leg.unanswered)} messages unanswered"))
        leg.unanswered.clear()
