"""The gateways a Client sends to, as client/gateway_set.h in the C++ client: rays in flight and a
rest after UNAVAILABLE for each, the pick (the up gateway with the fewest rays in flight, ties in
turn), and the failover of a call of one request. Every gateway gives the same answers; gRPC's
round_robin balances calls, not rays, and cannot move a stream's unanswered messages."""

import itertools
import threading
import time

import grpc

from mortar_client.errors import MortarError

FIRST_REST = 1.0  # seconds a gateway rests after UNAVAILABLE, doubling to LAST_REST in a row
LAST_REST = 8.0


def parse_targets(target):
    """A list of "host:port" from one target, a comma-separated string of them, or a list;
    ValueError naming an empty or repeated entry."""
    if isinstance(target, str):
        entries = [t.strip() for t in target.split(",")]
    elif isinstance(target, (list, tuple)) and all(isinstance(t, str) for t in target):
        entries = [t.strip() for t in target]
    else:
        raise ValueError(f"target must be 'host:port', 'host:port,host:port,...' or a list of "
                         f"them, not {target!r}")
    if not entries:
        raise ValueError("no server target given")
    for i, entry in enumerate(entries):
        if not entry:
            raise ValueError(f"target {target!r}: entry {i + 1} is empty")
        if entry in entries[:i]:
            raise ValueError(f"target {target!r}: {entry} is given twice")
    return entries


class Gateway:
    """One gateway: its channel's callables (set by the Client) and what is known of it. The
    fields below `target` are the GatewaySet's, under its lock."""

    def __init__(self, target, channel):
        self.target = target
        self.channel = channel
        self.rays_in_flight = 0
        self.down_until = 0.0
        self.rest = 0.0
        self.last_error = ""


class GatewaySet:
    """The gateways of one Client, thread-safe."""

    def __init__(self, gateways):
        self.gateways = gateways
        self._lock = threading.Lock()
        self._turn = itertools.count()

    def __len__(self):
        return len(self.gateways)

    def pick(self, usable=lambda i, up: up):
        """The index of the usable gateway with the fewest rays in flight, ties in turn; None
        when none is. usable(i, up): whether gateway i may take the call, `up` saying whether it
        is out of its rest (a caller may count a gateway up whose stream it has open)."""
        n = len(self.gateways)
        start = next(self._turn) % n
        now = time.monotonic()
        best = None
        with self._lock:
            loads = [(g.down_until <= now, g.rays_in_flight) for g in self.gateways]
        for k in range(n):
            i = (start + k) % n
            up, rays = loads[i]
            if usable(i, up) and (best is None or rays < loads[best][1]):
                best = i
        return best

    def pick_or_probe(self, usable=lambda i, up: up):
        """pick, else the one whose rest ends first among those that would be usable were they
        up: a call that starts with every gateway resting asks one rather than fail without
        asking any."""
        best = self.pick(usable)
        if best is not None:
            return best
        with self._lock:
            until = [g.down_until for g in self.gateways]
        candidates = [i for i in range(len(until)) if usable(i, True)]
        return min(candidates, key=lambda i: until[i]) if candidates else None

    def add_rays(self, i, rays):
        with self._lock:
            self.gateways[i].rays_in_flight += rays

    def is_up(self, i):
        with self._lock:
            return self.gateways[i].down_until <= time.monotonic()

    def mark_down(self, i, code, details):
        with self._lock:
            g = self.gateways[i]
            g.rest = FIRST_REST if g.rest == 0 else min(2 * g.rest, LAST_REST)
            g.down_until = time.monotonic() + g.rest
            g.last_error = f"{code.name}: {details}"

    def mark_up(self, i):
        with self._lock:
            self.gateways[i].down_until = 0.0
            self.gateways[i].rest = 0.0

    def none_up(self, what):
        """MortarError(UNAVAILABLE) naming every gateway and its last error."""
        now = time.monotonic()
        parts = []
        with self._lock:
            for g in self.gateways:
                part = f"{g.target} ({g.last_error or 'no error seen'}"
                if g.down_until > now:
                    part += f", resting {g.down_until - now:.1f} s more"
                parts.append(part + ")")
        return MortarError(grpc.StatusCode.UNAVAILABLE,
                           f"{what}: no gateway of {len(self.gateways)} is up: "
                           + "; ".join(parts))


class Failover:
    """The gateways one call of one request tries in turn: the first may be resting (when all
    are), the next ones only those up and not tried yet by this call."""

    def __init__(self, gateways, what):
        self._set = gateways
        self._what = what
        self._tried = set()
        self._last = None

    def __iter__(self):
        """Yields gateway indices until the call stops asking (retry returned False) or none is
        left; then exhausted() says what to raise."""
        def untried(k, up):
            return up and k not in self._tried

        i = self._set.pick_or_probe(untried)
        while i is not None:
            self._tried.add(i)
            yield i
            i = self._set.pick(untried)

    def retry(self, i, error):
        """Whether the attempt on gateway i that raised grpc.RpcError `error` should go to another
        gateway: only UNAVAILABLE does (the gateway then rests)."""
        if error.code() != grpc.StatusCode.UNAVAILABLE:
            return False
        self._set.mark_down(i, error.code(), error.details())
        self._last = error
        return True

    def succeeded(self, i):
        self._set.mark_up(i)

    def exhausted(self):
        """What the call raises when no gateway is left: with one gateway its own error, else
        UNAVAILABLE naming every gateway."""
        if len(self._set) == 1 and self._last is not None:
            return MortarError(self._last.code(), self._last.details())
        return self._set.none_up(self._what)
