"""The Python client given several gateways (mortar_client.Client(list or "a,b")), against
fake_ray_server processes (tests/client/fake_ray_server_main.cc; its answers are functions of the
rays, so every gateway gives the same): the targets' checks, answers equal to one gateway's,
messages spread, and failover: a gateway down from the start, a stream cut by UNAVAILABLE, a
server killed mid-stream, a frame and a facet query cut short, every gateway down.

Run with client/python on PYTHONPATH and MORTAR_FAKE_RAY_SERVER naming the fake's binary.
"""

import os
import signal
import socket
import subprocess
import threading
import time
import unittest

import grpc
import numpy as np

import mortar_client
from mortar_client import gateways as gw

FAKE = os.environ.get("MORTAR_FAKE_RAY_SERVER", "")
RAYS_PER_MESSAGE = 100  # the fakes' max_batch_rays: many messages for a few thousand rays


class Fake:
    """A fake_ray_server process on a free port."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([FAKE, str(RAYS_PER_MESSAGE), *args],
                                     stdout=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        if not line.startswith("port "):
            self.proc.kill()
            raise RuntimeError(f"fake_ray_server printed {line!r}")
        self.target = f"127.0.0.1:{int(line.split()[1])}"

    def kill(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait()
        self.proc.stdout.close()

    def rays_answered(self):
        with mortar_client.Client(self.target, deadline=10) as c:
            return c.get_stats().ranks[0].rays_accepted


def dead_target():
    """An address nothing listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"127.0.0.1:{s.getsockname()[1]}"


def index_rays(n):
    """Rays the fakes answer with a hit at t = index (every fifth a miss)."""
    origins = np.zeros((n, 3))
    origins[:, 0] = np.arange(n)
    origins[:, 1] = 0.5
    origins[::5, 1] = -1
    origins[:, 2] = -3
    directions = np.zeros((n, 3), np.float32)
    directions[:, 2] = 1
    return origins, directions


def assert_same_hits(test, got, want):
    for name in ("t", "facet", "u", "v", "normal", "hit", "material"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


class FakesTest(unittest.TestCase):
    def setUp(self):
        self.fakes = []

    def tearDown(self):
        for f in self.fakes:
            f.kill()

    def fake(self, *args):
        f = Fake(*args)
        self.fakes.append(f)
        return f

    def client(self, target, deadline=30):
        c = mortar_client.Client(target, deadline=deadline)
        self.addCleanup(c.close)
        return c


class TargetsTest(unittest.TestCase):
    def test_one_a_list_or_a_comma_separated_string(self):
        self.assertEqual(gw.parse_targets("a:1"), ["a:1"])
        self.assertEqual(gw.parse_targets(" a:1, b:2\n"), ["a:1", "b:2"])
        self.assertEqual(gw.parse_targets(["a:1", "b:2"]), ["a:1", "b:2"])
        with self.assertRaisesRegex(ValueError, "entry 2 is empty"):
            mortar_client.Client("a:1,,b:2")
        with self.assertRaisesRegex(ValueError, "a:1 is given twice"):
            mortar_client.Client(["a:1", "b:2", "a:1"])
        with self.assertRaisesRegex(ValueError, "target must be"):
            mortar_client.Client(["a:1", 7])


class SpreadTest(FakesTest):
    def test_answers_through_three_gateways_are_those_of_one(self):
        a, b, c = self.fake(), self.fake(), self.fake()
        one = self.client(a.target)
        three = self.client([a.target, b.target, c.target])
        for n in (10, 100, 5003):
            o, d = index_rays(n)
            assert_same_hits(self, three.intersect(o, d), one.intersect(o, d))
            np.testing.assert_array_equal(three.occluded(o, d), one.occluded(o, d))
            want, got = one.intersect_all(o, d, 2), three.intersect_all(o, d, 2)
            np.testing.assert_array_equal(got.count, want.count)
            np.testing.assert_array_equal(got.more, want.more)
            assert_same_hits(self, got.hits, want.hits)
            self.assertEqual(three.last_stats.rays, n)
        assert_same_hits(self, three.trace_camera((0, 0, 10), (0, 0, 0), 16, 9, up=(0, 1, 0),
                                                  rows_per_message=2),
                         one.trace_camera((0, 0, 10), (0, 0, 0), 16, 9, up=(0, 1, 0),
                                          rows_per_message=2))
        want = one.facet_query(ids=np.arange(40) * 3, rays_per_facet=64, sun=(0, 0, 1))
        got = three.facet_query(ids=np.arange(40) * 3, rays_per_facet=64, sun=(0, 0, 1))
        for name in ("ids", "skyview", "skyview_stderr", "sky_rays", "lit"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)

    def test_streamed_messages_are_spread_over_every_gateway(self):
        fakes = [self.fake(), self.fake(), self.fake()]
        client = self.client(",".join(f.target for f in fakes))
        o, d = index_rays(30000)
        hits = client.intersect(o, d)
        np.testing.assert_array_equal(hits.t[hits.hit], o[hits.hit, 0])
        answered = [f.rays_answered() for f in fakes]
        self.assertEqual(sum(answered), 30000, answered)  # each message once: nothing failed
        for rays in answered:
            self.assertGreater(rays, 2000, answered)

    def test_get_stats_comes_from_a_gateway_that_is_up(self):
        b = self.fake("--rank", "1")
        client = self.client([dead_target(), b.target])
        stats = client.get_stats()
        self.assertEqual(stats.answered_by, 1)
        self.assertEqual(stats.ranks[0].host, "fake")


class FailoverTest(FakesTest):
    def test_a_gateway_down_from_the_start_is_skipped(self):
        up = self.fake()
        client = self.client([dead_target(), up.target])
        for n in (10, 5000):
            o, d = index_rays(n)
            hits = client.intersect(o, d)
            np.testing.assert_array_equal(hits.hit, o[:, 1] > 0)
        # A fresh client whose first stream goes to the dead one moves its messages over.
        o, d = index_rays(5000)
        hits = self.client([dead_target(), up.target]).intersect(o, d)
        np.testing.assert_array_equal(hits.t[hits.hit], o[hits.hit, 0])

    def test_a_stream_ending_unavailable_has_its_messages_resent_on_the_others(self):
        for _ in range(5):
            a, b = self.fake("--unavailable-after", "7"), self.fake()
            client = self.client([a.target, b.target])
            o, d = index_rays(20000)
            hits = client.intersect(o, d)
            np.testing.assert_array_equal(hits.hit, o[:, 1] > 0)
            np.testing.assert_array_equal(hits.t[hits.hit], o[hits.hit, 0])
            self.assertEqual(b.rays_answered(), 20000 - 7 * RAYS_PER_MESSAGE)

    def test_a_server_killed_mid_stream_leaves_the_call_to_the_others(self):
        a, b, c = (self.fake("--delay-ms", "5") for _ in range(3))
        client = self.client([a.target, b.target, c.target])
        o, d = index_rays(40000)
        want = self.client(c.target).intersect(o, d)
        killer = threading.Timer(0.3, b.kill)
        killer.start()
        started = time.monotonic()
        got = client.intersect(o, d)
        took = time.monotonic() - started
        killer.join()
        assert_same_hits(self, got, want)
        self.assertGreater(took, 0.3, "the call ended before the kill: make it longer")
        self.assertIsNotNone(b.proc.poll())

    def test_every_gateway_down_is_unavailable_naming_each(self):
        x, y = dead_target(), dead_target()
        client = self.client([x, y])
        for n in (10, 1000):
            o, d = index_rays(n)
            with self.assertRaises(mortar_client.MortarError) as e:
                client.intersect(o, d)
            self.assertEqual(e.exception.code, grpc.StatusCode.UNAVAILABLE)
            self.assertIn("no gateway of 2 is up", e.exception.details)
            self.assertIn(x + " (UNAVAILABLE: ", e.exception.details)
            self.assertIn(y + " (UNAVAILABLE: ", e.exception.details)
        with self.assertRaises(mortar_client.MortarError) as e:
            client.wait_for_serving(0.3)
        self.assertIn(f"servers {x}, {y} not SERVING after 0.3 s", e.exception.details)

    def test_trace_camera_starts_the_frame_again_on_another_gateway(self):
        a, b = self.fake("--unavailable-after", "3"), self.fake()
        want = self.client(b.target).trace_camera((0, 0, 10), (0, 0, 0), 8, 10, up=(0, 1, 0))
        got = self.client([a.target, b.target]).trace_camera((0, 0, 10), (0, 0, 0), 8, 10,
                                                             up=(0, 1, 0))
        assert_same_hits(self, got, want)

    def test_facet_query_goes_on_after_the_last_facet_received(self):
        a, b = self.fake("--unavailable-after", "2"), self.fake()
        ids = 100 + 2 * np.arange(23)
        want = self.client(b.target).facet_query(ids=ids, rays_per_facet=32,
                                                 sun=[(0, 0, 1), (1, 0, 0)])
        got = self.client([a.target, b.target]).facet_query(ids=ids, rays_per_facet=32,
                                                            sun=[(0, 0, 1), (1, 0, 0)])
        for name in ("ids", "skyview", "skyview_stderr", "sky_rays", "lit"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


class GatewaySetTest(unittest.TestCase):
    """The pick and the rests, without a server."""

    def test_least_loaded_up_gateway_ties_in_turn_and_rests_double_to_eight_seconds(self):
        s = gw.GatewaySet([gw.Gateway(t, None) for t in ("a", "b", "c")])
        picked = [s.pick() for _ in range(30)]
        self.assertEqual(sorted(picked.count(i) for i in range(3)), [10, 10, 10])
        s.add_rays(0, 500)
        s.add_rays(1, 100)
        s.add_rays(2, 300)
        self.assertEqual(s.pick(), 1)
        s.mark_down(1, grpc.StatusCode.UNAVAILABLE, "gone")
        self.assertEqual(s.pick(), 2)
        self.assertEqual(s.pick(lambda i, up: True), 1)  # counted up anyway
        rests = []
        for _ in range(5):
            s.mark_down(0, grpc.StatusCode.UNAVAILABLE, "refused")
            rests.append(s.gateways[0].rest)
        self.assertEqual(rests, [1.0, 2.0, 4.0, 8.0, 8.0])
        s.mark_up(0)
        s.mark_down(0, grpc.StatusCode.UNAVAILABLE, "again")
        self.assertEqual(s.gateways[0].rest, 1.0)


if __name__ == "__main__":
    if not FAKE:
        raise SystemExit("set MORTAR_FAKE_RAY_SERVER to the fake_ray_server binary")
    unittest.main()
