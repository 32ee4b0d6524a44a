"""mortar_client.Client and what it returns; the package's __init__ says how to use it.

Like the C++ client (client/client.h), it splits any number of rays into messages under the
server's limits, sends one message with the unary RPC and more through the streaming RPC with a
few messages in flight, and returns the answers in ray order. Given several gateways of a
server, it sends each call, and each streamed message, to the one with the fewest rays in flight
and moves it to another on UNAVAILABLE (gateways.py, spread.py).
"""

import dataclasses
import re
import threading
import time

import grpc
import numpy as np
from google.protobuf import descriptor

try:
    # protoc's modules of proto/, which the build writes into the package (client/python/
    # CMakeLists.txt); their own imports are package-relative, so nothing goes on sys.path.
    from mortar_client._generated import health_pb2, mortar_pb2, mortar_pb2_grpc
except ImportError as e:
    if not (e.name or "").startswith("mortar_client._generated"):
        raise
    raise ImportError(
        "mortar_client's generated modules (mortar_client/_generated/) are missing: build the "
        "project first (cmake --build build writes them into client/python/mortar_client/), "
        "then use the package from client/python or pip install client/python") from e
from mortar_client.errors import MortarError
from mortar_client.gateways import Failover, Gateway, GatewaySet, parse_targets
from mortar_client.spread import SpreadCall

NO_FACET = np.uint64(2**64 - 1)  # the facet of a miss
NO_MATERIAL = np.uint32(2**32 - 1)  # the material of a miss, and of every ray without materials

# As client/client.cc: headroom for the message's own framing, 48 wire bytes per ray at most, and
# a cap that keeps large inputs streaming several messages in flight.
_GRPC_DEFAULT_MESSAGE_BYTES = 4 << 20
_MESSAGE_HEADROOM_BYTES = 4096
_MAX_RAYS_PER_MESSAGE = 1 << 16
_MAX_IN_FLIGHT = 4
_CHANNEL_OPTIONS = [
    # The server enforces its own limits; ours must not be the smaller ones.
    ("grpc.max_receive_message_length", 1 << 30),
    ("grpc.max_send_message_length", 1 << 30),
    # A client started with (or before) its server should not sit out long reconnect backoffs.
    # Not grpc.min_reconnect_backoff_ms: gRPC core also takes it as the connect timeout, and
    # 100 ms fails handshakes on a loaded host (UNAVAILABLE "timed out before receiving
    # SETTINGS frame").
    ("grpc.initial_reconnect_backoff_ms", 100),
    ("grpc.max_reconnect_backoff_ms", 1000),
    # During a call, a server gone silent (its host or its network) is noticed within 7 s: a
    # ping every 4 s, 3 s for its answer, pings going on while nothing else can be sent; mortard
    # answers pings at any rate.
    ("grpc.keepalive_time_ms", 4000),
    ("grpc.keepalive_timeout_ms", 3000),
    ("grpc.http2.max_pings_without_data", 0),
]


@dataclasses.dataclass
class Hits:
    """Closest hits in ray order; a miss has t = inf, facet = NO_FACET, u = v = 0, normal 0,
    material NO_MATERIAL."""

    t: np.ndarray       # float64
    facet: np.ndarray   # uint64: the facet's index in the input mesh
    u: np.ndarray       # float32: barycentric weight of the facet's vertex 1
    v: np.ndarray       # float32: barycentric weight of the facet's vertex 2
    normal: np.ndarray  # float32, N x 3: (v1-v0)x(v2-v0), normalised
    hit: np.ndarray     # bool
    # uint32: the hit facet's material id, an index into Client.materials(); NO_MATERIAL on a
    # miss, and everywhere when the scene has no materials
    material: np.ndarray

    def __len__(self):
        return len(self.t)


@dataclasses.dataclass
class MultiHits:
    """Every surface each ray crosses (intersect_all), nearest first: ray i's hits are
    hits[offset[i]:offset[i + 1]], count[i] of them; more[i] when it crosses more past them."""

    count: np.ndarray   # uint32, one per ray
    more: np.ndarray    # bool, one per ray
    offset: np.ndarray  # uint64, one per ray and one more
    hits: Hits          # every ray's hits, ray after ray (no misses among them)

    def __len__(self):
        return len(self.count)

    def of(self, ray):
        """The hits of one ray, as a Hits."""
        rows = slice(int(self.offset[ray]), int(self.offset[ray + 1]))
        return Hits(*(getattr(self.hits, f.name)[rows] for f in dataclasses.fields(Hits)))


@dataclasses.dataclass
class FacetValues:
    """facet_query's answer, facets in the request's order."""

    ids: np.ndarray      # uint64
    skyview: object      # float64 per facet (NaN: degenerate), or None without rays_per_facet
    lit: object          # bool, facets x sun directions, or None without sun
    skyview_stderr: object = None  # float64 per facet with skyview: its standard error
    sky_rays: object = None        # uint32 per facet with skyview: the sky rays it took

    def __len__(self):
        return len(self.ids)


# --- The wire format of the ray batches -------------------------------------------------------
# Converting between NumPy arrays and protobuf repeated fields goes element by element, many
# times slower than writing and reading the packed fields as raw bytes, which this does. Field
# numbers and types come from the generated descriptors.

_WIRE_VARINT, _WIRE_I64, _WIRE_LEN, _WIRE_I32 = 0, 1, 2, 5
_FD = descriptor.FieldDescriptor
# Per scalar type: its element's wire type and NumPy dtype (None: a varint).
_SCALARS = {
    _FD.TYPE_DOUBLE: (_WIRE_I64, np.dtype("<f8")),
    _FD.TYPE_FLOAT: (_WIRE_I32, np.dtype("<f4")),
    _FD.TYPE_UINT64: (_WIRE_VARINT, None),
    _FD.TYPE_UINT32: (_WIRE_VARINT, None),
}


def _packed_field(message, name):
    """(number, element wire type, dtype) of a repeated scalar field of a generated message."""
    field = message.DESCRIPTOR.fields_by_name[name]
    if field.label != _FD.LABEL_REPEATED or field.type not in _SCALARS:
        raise ImportError(f"the stubs do not match mortar_client: {field.full_name}")
    return (field.number,) + _SCALARS[field.type]


_RAY_ORIGINS = _packed_field(mortar_pb2.RayBatch, "origins")
_RAY_DIRECTIONS = _packed_field(mortar_pb2.RayBatch, "directions")
_RAY_TNEAR = _packed_field(mortar_pb2.RayBatch, "tnear")
_RAY_TFAR = _packed_field(mortar_pb2.RayBatch, "tfar")
# Exact rays (FORMATS.md section 5.1): the same fields in f64.
_RAY_DIRECTIONS_F64 = _packed_field(mortar_pb2.RayBatch, "directions_f64")
_RAY_TNEAR_F64 = _packed_field(mortar_pb2.RayBatch, "tnear_f64")
_RAY_TFAR_F64 = _packed_field(mortar_pb2.RayBatch, "tfar_f64")
# How intersect and occluded send directions, tnear and tfar (their `precision`).
PRECISIONS = ("auto", "f32", "f64")
_HIT_FIELDS = {name: _packed_field(mortar_pb2.HitBatch, name)
               for name in ("t", "facet", "u", "v", "normals", "material")}
_HIT_STATS = mortar_pb2.HitBatch.DESCRIPTOR.fields_by_name["stats"].number
_RAY_HIT_FIELDS = mortar_pb2.RayBatch.DESCRIPTOR.fields_by_name["hit_fields"].number
# RayBatch.hit_fields names, in the order of HitBatch's fields (FORMATS.md section 5.1).
HIT_FIELDS = ("t", "facet", "u", "v", "normals", "material")
_RAY_MAX_HITS = mortar_pb2.RayBatch.DESCRIPTOR.fields_by_name["max_hits"].number
_MULTI_COUNT = _packed_field(mortar_pb2.MultiHitBatch, "count")
_MULTI_MORE = mortar_pb2.MultiHitBatch.DESCRIPTOR.fields_by_name["more"].number
_MULTI_HITS = mortar_pb2.MultiHitBatch.DESCRIPTOR.fields_by_name["hits"].number
_MULTI_STATS = mortar_pb2.MultiHitBatch.DESCRIPTOR.fields_by_name["stats"].number
_OCCLUSION_BYTES = mortar_pb2.OcclusionBatch.DESCRIPTOR.fields_by_name["occluded"].number
_OCCLUSION_STATS = mortar_pb2.OcclusionBatch.DESCRIPTOR.fields_by_name["stats"].number


def _varint(value):
    """The varint encoding of a non-negative int."""
    out = bytearray()
    while value > 0x7F:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _read_varint(data, pos):
    """(value, position after it) of the varint at `pos` of `data`."""
    value = shift = 0
    while True:
        if pos >= len(data) or shift > 63:
            raise ValueError("a varint runs past the end of the message")
        byte = data[pos]
        value |= (byte & 0x7F) << shift
        pos += 1
        if byte < 0x80:
            return value, pos
        shift += 7


def _field_mask(fields):
    """The serialised RayBatch.hit_fields of a list of HitBatch field names, or b"" for all."""
    if fields is None:
        return b""
    paths = b"".join(_varint(1 << 3 | _WIRE_LEN) + _varint(len(f)) + f.encode() for f in fields)
    return _varint(_RAY_HIT_FIELDS << 3 | _WIRE_LEN) + _varint(len(paths)) + paths


def _hit_fields(fields):
    """`fields` checked: None (all), or a list of HIT_FIELDS names that can tell hits from misses."""
    if fields is None:
        return None
    fields = [fields] if isinstance(fields, str) else list(fields)
    for f in fields:
        if f not in HIT_FIELDS:
            raise ValueError(f"fields: '{f}' is not a HitBatch field ({', '.join(HIT_FIELDS)})")
    if not set(fields) & {"t", "facet", "material", "normals"}:
        raise ValueError(f"fields {','.join(fields)} cannot tell a hit from a miss: name t, "
                         "facet, material or normals as well")
    return [f for f in HIT_FIELDS if f in fields]


def _encode_ray_batch(origins, directions, tnear, tfar, mask=b"", f64=False):
    """The serialised RayBatch of contiguous float64 arrays; tnear and tfar may be None (the
    defaults); `mask` a serialised hit_fields (_field_mask). The directions and windows go in the
    f64 fields when `f64`, else rounded to float32 in the float ones."""
    if f64:
        fields = ((_RAY_ORIGINS, origins), (_RAY_DIRECTIONS_F64, directions),
                  (_RAY_TNEAR_F64, tnear), (_RAY_TFAR_F64, tfar))
    else:
        fields = ((_RAY_ORIGINS, origins), (_RAY_DIRECTIONS, directions), (_RAY_TNEAR, tnear),
                  (_RAY_TFAR, tfar))
    parts = []
    masked = False
    for (number, _, dtype), array in fields:
        if number > _RAY_HIT_FIELDS and not masked:
            parts.append(mask)  # protobuf writes fields in number order: hit_fields is 5
            masked = True
        if array is None or array.size == 0:
            continue
        raw = array.astype(dtype, copy=False).tobytes()
        parts += [_varint(number << 3 | _WIRE_LEN), _varint(len(raw)), raw]
    if not masked:
        parts.append(mask)
    return b"".join(parts)


def _split_fields(data):
    """{field number: [(wire type, payload)]} of a serialised message, in order of appearance."""
    fields = {}
    view = memoryview(data)
    pos = 0
    while pos < len(data):
        key, pos = _read_varint(data, pos)
        wire = key & 7
        start = pos
        if wire == _WIRE_VARINT:
            _, pos = _read_varint(data, pos)
        elif wire == _WIRE_I64:
            pos += 8
        elif wire == _WIRE_I32:
            pos += 4
        elif wire == _WIRE_LEN:
            size, start = _read_varint(data, pos)
            pos = start + size
        else:
            raise ValueError(f"wire type {wire} is not used by mortar.v1")
        if pos > len(data):
            raise ValueError("a field runs past the end of the message")
        fields.setdefault(key >> 3, []).append((wire, view[start:pos]))
    return fields


def _decode_varints(raw):
    """The uint64 values of a run of varints (a packed field's payload)."""
    b = np.frombuffer(raw, np.uint8)
    if b.size == 0:
        return np.empty(0, np.uint64)
    last = b < 0x80  # the last byte of each value
    if not last[-1]:
        raise ValueError("a varint runs past the end of its field")
    ends = np.flatnonzero(last)
    starts = np.concatenate(([0], ends[:-1] + 1))
    if (ends - starts).max() >= 10:
        raise ValueError("a varint is longer than 10 bytes")
    # Each byte's 7 bits go to 7 x (its place in its value); OR-ing each value's run of bytes
    # then takes a few passes over the bytes, with no loop in Python. Small types and in-place
    # steps: fresh temporaries cost page faults that outweigh the arithmetic.
    value_of_byte = np.cumsum(last, dtype=np.int32)
    value_of_byte -= last
    place = np.arange(b.size, dtype=np.int32)
    place -= starts.astype(np.int32)[value_of_byte]
    parts = (b & 0x7F).astype(np.uint64)
    parts <<= (place * 7).astype(np.uint8)
    return np.bitwise_or.reduceat(parts, starts)


def _repeated(fields, spec):
    """A repeated scalar field as an array: packed runs and single elements alike, in order."""
    number, element_wire, dtype = spec
    runs = [payload for wire, payload in fields.get(number, ())
            if wire in (_WIRE_LEN, element_wire)]
    raw = runs[0] if len(runs) == 1 else b"".join(runs)  # one run: a view, no copy
    if dtype is None:
        return _decode_varints(raw)
    if len(raw) % dtype.itemsize:
        raise ValueError(f"field {number} holds {len(raw)} bytes, not a whole number of values")
    return np.frombuffer(raw, dtype)


def _stats(fields, number):
    """The TraceStats of field `number` of a split message."""
    stats = mortar_pb2.TraceStats()
    for _, payload in fields.get(number, ()):
        stats.MergeFromString(bytes(payload))  # repeated occurrences of a message field merge
    return stats


@dataclasses.dataclass
class _Message:
    """Where one message sits in the input: its number and its rays [first, first + rays)."""

    index: int
    first: int
    rays: int

    def shape_error(self, what, got, want):
        return MortarError(
            grpc.StatusCode.INTERNAL,
            f"message {self.index} (rays {self.first}..{self.first + self.rays - 1} of the "
            f"input): the answer has {got} {what} values for {self.rays} rays (expected {want})")


def _split_hits(data, index):
    """(fields, {HitBatch field name: array}) of the serialised HitBatch of message `index`."""
    try:
        fields = _split_fields(data)
        return fields, {name: _repeated(fields, spec) for name, spec in _HIT_FIELDS.items()}
    except ValueError as e:
        raise MortarError(grpc.StatusCode.INTERNAL, f"message {index}: bad answer: {e}") from e


def _band_rays(arrays):
    """The rays a split HitBatch answers: the length of its first field with a value a ray."""
    for name in ("facet", "t", "material", "normals", "u", "v"):
        size = arrays[name].size
        if size:
            return size // 3 if name == "normals" else size
    return 0


def _empty_hits(n):
    """Hits for n rays, to be filled."""
    return Hits(t=np.empty(n, np.float64), facet=np.empty(n, np.uint64),
                u=np.empty(n, np.float32), v=np.empty(n, np.float32),
                normal=np.empty((n, 3), np.float32), hit=np.empty(n, bool),
                material=np.empty(n, np.uint32))


def _decode_hits(data, m, out, wanted=None, split=None):
    """Writes the HitBatch `data` answering message `m` into `out`; returns its TraceStats.
    `wanted`: the fields asked for (None: all); the others get the miss values. `split`: the
    message's _split_hits when the caller has it already."""
    fields, arrays = split if split is not None else _split_hits(data, m.index)
    wanted = HIT_FIELDS if wanted is None else wanted
    for name, array in arrays.items():
        want = 3 * m.rays if name == "normals" else m.rays
        if name not in wanted or name == "material":
            if array.size not in (0, want):
                raise m.shape_error(name, array.size, want)
            continue
        if array.size != want:
            raise m.shape_error(name, array.size, want)
    if len(wanted) < len(HIT_FIELDS):
        return _decode_some_hits(fields, arrays, m, out, wanted)
    material = arrays["material"]
    if material.size and material.max() > NO_MATERIAL:
        raise MortarError(grpc.StatusCode.INTERNAL,
                          f"message {m.index}: a material id above 2^32-1")
    # Straight into the caller's arrays: fresh temporaries cost page faults.
    rows = slice(m.first, m.first + m.rays)
    t, u, v, normal = out.t[rows], out.u[rows], out.v[rows], out.normal[rows]
    out.facet[rows] = arrays["facet"]
    t[:], u[:], v[:] = arrays["t"], arrays["u"], arrays["v"]
    normal[:] = arrays["normals"].reshape(-1, 3)
    hit = out.hit[rows]
    np.not_equal(arrays["facet"], NO_FACET, out=hit)
    # The miss encoding, whatever the other fields say (as the C++ client).
    miss = ~hit
    t[miss], u[miss], v[miss], normal[miss] = np.inf, 0, 0, 0
    out_material = out.material[rows]
    if material.size:
        out_material[:] = material
        out_material[miss] = NO_MATERIAL
    else:  # a scene without materials
        out_material[:] = NO_MATERIAL
    return _stats(fields, _HIT_STATS)


def _decode_some_hits(fields, arrays, m, out, wanted):
    """_decode_hits for a subset of the fields: a hit is told by its facet, else t, else material,
    else normal; what was not asked for gets the miss values (as the C++ client)."""
    rows = slice(m.first, m.first + m.rays)
    material = arrays["material"] if "material" in wanted else np.empty(0, np.uint64)
    if "facet" in wanted:
        hit = arrays["facet"] != NO_FACET
    elif "t" in wanted:
        hit = arrays["t"] != np.inf
    elif material.size:
        hit = material != NO_MATERIAL
    else:
        hit = arrays["normals"].reshape(-1, 3).any(axis=1)
    out.hit[rows] = hit
    miss = ~hit
    out.t[rows] = arrays["t"] if "t" in wanted else np.inf
    out.facet[rows] = arrays["facet"] if "facet" in wanted else NO_FACET
    out.u[rows] = arrays["u"] if "u" in wanted else 0
    out.v[rows] = arrays["v"] if "v" in wanted else 0
    out.normal[rows] = arrays["normals"].reshape(-1, 3) if "normals" in wanted else 0
    out.material[rows] = material if material.size else NO_MATERIAL
    t, u, v, normal, mat = (out.t[rows], out.u[rows], out.v[rows], out.normal[rows],
                            out.material[rows])
    t[miss], u[miss], v[miss], normal[miss], mat[miss] = np.inf, 0, 0, 0, NO_MATERIAL
    if "facet" in wanted:
        out.facet[rows][miss] = NO_FACET
    return _stats(fields, _HIT_STATS)


def _decode_occlusion(data, m, out):
    """Writes the OcclusionBatch `data` answering message `m` into `out`; returns its stats."""
    try:
        fields = _split_fields(data)
    except ValueError as e:
        raise MortarError(grpc.StatusCode.INTERNAL, f"message {m.index}: bad answer: {e}") from e
    occurrences = fields.get(_OCCLUSION_BYTES, ())
    flags = np.frombuffer(occurrences[-1][1] if occurrences else b"", np.uint8)
    if flags.size != m.rays:
        raise m.shape_error("occluded", flags.size, m.rays)
    bad = np.flatnonzero(flags > 1)
    if bad.size:
        raise MortarError(grpc.StatusCode.INTERNAL,
                          f"message {m.index}: occluded byte of ray {bad[0]} is "
                          f"{flags[bad[0]]}, expected 0 or 1")
    out[m.first:m.first + m.rays] = flags != 0
    return _stats(fields, _OCCLUSION_STATS)


def _decode_multi_hits(data, m, max_hits, wanted, parts):
    """Checks the MultiHitBatch `data` answering message `m` and appends its (count, more, hits)
    to `parts`; returns its TraceStats."""
    try:
        fields = _split_fields(data)
        count = _repeated(fields, _MULTI_COUNT)
        more_runs = fields.get(_MULTI_MORE, ())
        more = np.frombuffer(more_runs[-1][1] if more_runs else b"", np.uint8)
        hit_runs = fields.get(_MULTI_HITS, ())
        hit_bytes = b"".join(bytes(payload) for _, payload in hit_runs)
    except ValueError as e:
        raise MortarError(grpc.StatusCode.INTERNAL, f"message {m.index}: bad answer: {e}") from e
    if count.size != m.rays:
        raise m.shape_error("count", count.size, m.rays)
    if more.size != m.rays:
        raise m.shape_error("more", more.size, m.rays)
    if count.size and count.max() > max_hits:
        raise MortarError(grpc.StatusCode.INTERNAL,
                          f"message {m.index}: a ray has {count.max()} hits, over max_hits "
                          f"{max_hits}")
    total = int(count.sum())
    hits = _empty_hits(total)
    _decode_hits(hit_bytes, _Message(m.index, 0, total), hits, wanted)
    if not hits.hit.all():
        raise MortarError(grpc.StatusCode.INTERNAL, f"message {m.index}: a miss among its hits")
    parts.append((count.astype(np.uint32), more != 0, hits))
    return _stats(fields, _MULTI_STATS)


_RAY_REFERENCE = re.compile(r"(?<![A-Za-z0-9_])ray (\d+)")


def _annotate_ray_index(details, m):
    """The server's text with its first "ray N" of message `m` given its index in the input."""
    for match in _RAY_REFERENCE.finditer(details):
        local = int(match.group(1))
        if local < m.rays:
            return (f"{details[:match.end()]} of message {m.index} (ray {m.first + local} of "
                    f"the input){details[match.end():]}")
    return details


def _add_stats(total, stats):
    """Adds one message's statistics to `total`; ranks_used is the maximum."""
    total.rays += stats.rays
    total.chunk_candidates += stats.chunk_candidates
    total.chunk_visits += stats.chunk_visits
    total.rounds += stats.rounds
    total.ranks_used = max(total.ranks_used, stats.ranks_used)
    total.server_seconds += stats.server_seconds


def _rays(origins, directions, tnear, tfar):
    """The arguments as contiguous float64 arrays; ValueError naming a bad one."""
    o = np.ascontiguousarray(origins, dtype=np.float64)
    d = np.ascontiguousarray(directions, dtype=np.float64)
    if o.ndim != 2 or o.shape[1] != 3:
        raise ValueError(f"origins must be an N x 3 array, not of shape {o.shape}")
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must be an N x 3 array, not of shape {d.shape}")
    if len(d) != len(o):
        raise ValueError(f"directions holds {len(d)} rays but origins {len(o)}")
    return o, d, _window("tnear", tnear, len(o)), _window("tfar", tfar, len(o))


def _window(name, value, n):
    """tnear or tfar as n float64 values, or None when not given."""
    if value is None:
        return None
    w = np.asarray(value, dtype=np.float64)
    if w.ndim == 0:
        return np.full(n, w, np.float64)
    if w.shape != (n,):
        raise ValueError(f"{name} must be a scalar or hold one value per ray ({n}), "
                         f"not of shape {w.shape}")
    return np.ascontiguousarray(w)


def _exact_f32(array):
    """True when every value of the float64 array (or None) is exactly a float32."""
    if array is None:
        return True
    with np.errstate(over="ignore", invalid="ignore"):
        rounded = array.astype(np.float32).astype(np.float64)
    return bool(np.all((rounded == array) | (np.isnan(array) & np.isnan(rounded))))


def _check_precision(precision):
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, not {precision!r}")
    return precision


def _send_f64(precision, rays):
    """Whether rays (from _rays, or one message's rows of them) go in f64: "f64" always, "f32"
    never, "auto" when a direction, tnear or tfar is not exactly a float32 (so f32 would round
    it). The C++ client decides so message by message too."""
    _check_precision(precision)
    if precision != "auto":
        return precision == "f64"
    return not all(_exact_f32(a) for a in rays[1:])


def _method_path(service, name):
    """gRPC's path of method `name` of a generated service descriptor."""
    return f"/{service.full_name}/{service.methods_by_name[name].name}"


def read_token_file(path):
    """The first token of a token file (one a line; blank lines and '#' comments skipped)."""
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if line and not line.startswith("#"):
                return line
    raise ValueError(f"token file {path}: no token in it")


def _channel(target, tls_ca, tls_cert, tls_key, tls_server_name):
    """A channel to `target` with the client's options: TLS when tls_ca is given."""
    options = list(_CHANNEL_OPTIONS)
    if tls_ca is None:
        if tls_cert is not None or tls_key is not None or tls_server_name is not None:
            raise ValueError("a client certificate or TLS server name without tls_ca")
        return grpc.insecure_channel(target, options=options)
    if (tls_cert is None) != (tls_key is None):
        raise ValueError("tls_cert and tls_key go together")

    def pem(path):
        with open(path, "rb") as f:
            return f.read()

    credentials = grpc.ssl_channel_credentials(
        root_certificates=pem(tls_ca),
        private_key=pem(tls_key) if tls_key else None,
        certificate_chain=pem(tls_cert) if tls_cert else None)
    if tls_server_name is not None:
        options.append(("grpc.ssl_target_name_override", tls_server_name))
    return grpc.secure_channel(target, credentials, options=options)


def _gateway(target, channel):
    """A Gateway with the callables of the RPCs on its channel. The ray RPCs carry bytes made and
    read by the codec above, not protobuf objects."""
    g = Gateway(target, channel)
    service = mortar_pb2.DESCRIPTOR.services_by_name["RayService"]
    g.stub = mortar_pb2_grpc.RayServiceStub(channel)
    g.unary = {kind: channel.unary_unary(_method_path(service, kind))
               for kind in ("Intersect", "Occluded", "IntersectAll")}
    g.stream = {kind: channel.stream_stream(_method_path(service, kind + "Stream"))
                for kind in ("Intersect", "Occluded", "IntersectAll")}
    g.trace_camera = channel.unary_stream(
        _method_path(service, "TraceCamera"),
        request_serializer=mortar_pb2.CameraRequest.SerializeToString)
    g.facet_query = channel.unary_stream(
        _method_path(service, "FacetQuery"),
        request_serializer=mortar_pb2.FacetQueryRequest.SerializeToString,
        response_deserializer=mortar_pb2.FacetValues.FromString)
    health = health_pb2.DESCRIPTOR.services_by_name["Health"]
    g.health_check = channel.unary_unary(
        _method_path(health, "Check"),
        request_serializer=health_pb2.HealthCheckRequest.SerializeToString,
        response_deserializer=health_pb2.HealthCheckResponse.FromString)
    return g


def _facets_after(request, received):
    """A FacetQueryRequest less its first `received` facets: the ids after them, or the range
    from past them."""
    rest = type(request)()
    rest.CopyFrom(request)
    if request.ids:
        del rest.ids[:]
        rest.ids.extend(request.ids[received:])
    else:
        rest.first = request.first + received
        if request.count:
            rest.count = request.count - received
    return rest


class Client:
    """A connection to a mortard: one gateway ("host:port", rank 0's by default), or several."""

    def __init__(self, target, deadline=None, *, tls_ca=None, tls_cert=None, tls_key=None,
                 tls_server_name=None, token=None, token_file=None):
        """Opens a channel to each gateway; does not wait for the server.

        target: "host:port", or several gateways of one server (SceneInfo.gateways) as a list or
            a comma-separated string: each call, and each streamed message, goes to the one with
            the fewest rays in flight, and moves to another on UNAVAILABLE (the gateway then
            rests 1 s, doubling to 8 s). ValueError names an empty or repeated entry.
        deadline: seconds per call (a whole stream is one call), None for none.
        tls_ca: path of the PEM CA that signed the server's certificate: the channel is TLS
            (else plain); tls_cert and tls_key (PEM paths) add a client certificate for mutual
            TLS; tls_server_name: the name the certificate must carry, when not target's host.
        token, or token_file (its first token; '#' comments): sent with every call as
            "authorization: Bearer <token>".
        """
        targets = parse_targets(target)
        self._deadline = deadline
        if token_file is not None:
            if token is not None:
                raise ValueError("give token or token_file, not both")
            token = read_token_file(token_file)
        self._metadata = (("authorization", "Bearer " + token),) if token else None
        self._gateways = GatewaySet(
            [_gateway(t, _channel(t, tls_ca, tls_cert, tls_key, tls_server_name))
             for t in targets])
        self._rays_per_message = 0
        # Server statistics summed over the messages of the last intersect/occluded call.
        self.last_stats = mortar_pb2.TraceStats()
        # Rays of the last intersect/occluded call sent in f64 (the others went in float32).
        self.last_f64_rays = 0

    def close(self):
        """Closes the channels."""
        for g in self._gateways.gateways:
            g.channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def wait_for_serving(self, timeout):
        """Polls grpc.health.v1.Health/Check of every gateway until each is SERVING.

        After `timeout` seconds, raises MortarError(DEADLINE_EXCEEDED) naming those that are not
        and what it saw last of each.
        """
        end = time.monotonic() + timeout
        waiting = {g.target: "no answer" for g in self._gateways.gateways}
        while True:
            for g in self._gateways.gateways:
                if g.target in waiting:
                    seen = self._health(g, timeout)
                    if seen is None:
                        del waiting[g.target]
                    else:
                        waiting[g.target] = seen
            if not waiting:
                return
            if time.monotonic() >= end:
                many = len(self._gateways) > 1
                seen = "; ".join(f"{t}: {s}" if many else s for t, s in waiting.items())
                raise MortarError(grpc.StatusCode.DEADLINE_EXCEEDED,
                                  f"server{'s' if len(waiting) > 1 else ''} "
                                  f"{', '.join(waiting)} not SERVING after {timeout} s; "
                                  f"last seen: {seen}")
            time.sleep(0.1)

    def _health(self, gateway, timeout):
        """None when the gateway is SERVING, else what it said."""
        try:
            answer = gateway.health_check(health_pb2.HealthCheckRequest(),
                                          timeout=min(max(timeout, 0.05), 1.0),
                                          metadata=self._metadata)
            if answer.status == health_pb2.HealthCheckResponse.SERVING:
                return None
            return "health status " + health_pb2.HealthCheckResponse.ServingStatus.Name(
                answer.status)
        except grpc.RpcError as e:
            return f"{e.code().name}: {e.details()}"

    def _call_end(self):
        """When a call started now must end (monotonic), None without a deadline."""
        return None if self._deadline is None else time.monotonic() + self._deadline

    @staticmethod
    def _left(end):
        """The timeout of an attempt of a call that must end at `end`."""
        return None if end is None else max(end - time.monotonic(), 0.001)

    def _unary(self, what, rays, call):
        """call(gateway, timeout) on a picked gateway, moved to another on UNAVAILABLE within the
        call's deadline; `rays` count as in flight there meanwhile. MortarError on failure."""
        end = self._call_end()
        failover = Failover(self._gateways, what)
        for i in failover:
            self._gateways.add_rays(i, rays)
            try:
                answer = call(self._gateways.gateways[i], self._left(end))
            except grpc.RpcError as e:
                if failover.retry(i, e):
                    continue
                raise MortarError(e.code(), e.details()) from None
            finally:
                self._gateways.add_rays(i, -rays)
            failover.succeeded(i)
            return answer
        raise failover.exhausted()

    def scene_info(self):
        """The server's mortar.v1.SceneInfo message."""
        return self._unary("GetSceneInfo", 0, lambda g, timeout: g.stub.GetSceneInfo(
            mortar_pb2.SceneInfoRequest(), timeout=timeout, metadata=self._metadata))

    def get_stats(self):
        """Every rank's counters since it started (rays, MPI traffic): the server's
        mortar.v1.ServerStats message, from whichever gateway answers."""
        return self._unary("GetStats", 0, lambda g, timeout: g.stub.GetStats(
            mortar_pb2.StatsRequest(), timeout=timeout, metadata=self._metadata))

    def materials(self):
        """The scene's material names, in id order (Hits.material indexes them); empty when its
        mesh has none."""
        return list(self.scene_info().materials)

    def rays_per_message(self):
        """Rays per RayBatch, from the server's SceneInfo (fetched on first use).

        min(max_batch_rays, (max_message_bytes - 4096) / 72, 65536), as the C++ client (72 bytes:
        an f64 ray on the wire).
        """
        if not self._rays_per_message:
            info = self.scene_info()
            size = info.max_message_bytes or _GRPC_DEFAULT_MESSAGE_BYTES
            rays = (size - _MESSAGE_HEADROOM_BYTES) // 72 if size > _MESSAGE_HEADROOM_BYTES else 1
            if info.max_batch_rays:
                rays = min(rays, info.max_batch_rays)
            self._rays_per_message = max(min(rays, _MAX_RAYS_PER_MESSAGE), 1)
        return self._rays_per_message

    def intersect(self, origins, directions, tnear=None, tfar=None, fields=None,
                  precision="auto"):
        """Closest hit of every ray within [tnear, tfar], as Hits in ray order.

        origins: N x 3 (sent as float64); directions: N x 3 (need not be normalised: t is in
        units of the direction); tnear, tfar: None (0 and +inf), a scalar or N values;
        fields: None (every field) or the HitBatch fields to receive, e.g. ("t", "facet")
        (16 bytes a ray on the wire instead of 40): the others hold the miss values.
        precision: how directions, tnear and tfar go (FORMATS.md section 5.1): "auto" (float32
        when every value is exactly a float32, as float32 input always is, else float64: nothing
        is rounded), "f64" or "f32" (rounded; a sensor 10 km out then lands about a millimetre
        off). last_f64_rays says how many went in f64. ValueError on bad shapes, fields or
        precision; MortarError on a failed call, naming the first bad ray by its index in the
        input.
        """
        wanted = _hit_fields(fields)
        rays = _rays(origins, directions, tnear, tfar)
        _check_precision(precision)
        out = _empty_hits(len(rays[0]))
        self._run("Intersect", rays, lambda data, m: _decode_hits(data, m, out, wanted),
                  _field_mask(wanted), precision)
        return out

    def intersect_all(self, origins, directions, max_hits, tnear=None, tfar=None, fields=None,
                      precision="auto"):
        """Every surface each ray crosses within [tnear, tfar], nearest first, up to max_hits a
        ray (IntersectAll; 1 to SceneInfo.max_hits), each crossing once (a ray through a shared
        edge or vertex reports one hit there): a MultiHits. The other arguments and the errors
        are those of intersect; messages hold at most SceneInfo.max_batch_hits / max_hits rays.
        """
        if int(max_hits) < 1:
            raise ValueError(f"max_hits must be 1 or more, not {max_hits}")
        max_hits = int(max_hits)
        wanted = _hit_fields(fields)
        rays = _rays(origins, directions, tnear, tfar)
        _check_precision(precision)
        per = self.rays_per_message()
        info = self.scene_info()
        if info.max_batch_hits:
            per = max(1, min(per, info.max_batch_hits // max_hits))
        parts = []
        extra = _varint(_RAY_MAX_HITS << 3 | _WIRE_VARINT) + _varint(max_hits)
        self._run("IntersectAll", rays,
                  lambda data, m: _decode_multi_hits(data, m, max_hits, wanted, parts),
                  _field_mask(wanted), precision, per=per, extra=extra)
        n = len(rays[0])
        count = np.concatenate([p[0] for p in parts]) if parts else np.zeros(n, np.uint32)
        more = np.concatenate([p[1] for p in parts]) if parts else np.zeros(n, bool)
        hits = _empty_hits(int(count.sum()))
        for f in dataclasses.fields(Hits):
            arrays = [getattr(p[2], f.name) for p in parts]
            if arrays:
                getattr(hits, f.name)[:] = np.concatenate(arrays)
        offset = np.zeros(n + 1, np.uint64)
        np.cumsum(count, out=offset[1:])
        return MultiHits(count=count, more=more, offset=offset, hits=hits)

    def facet_query(self, ids=None, first=0, count=0, rays_per_facet=0, seed=1, sun=None,
                    two_sided=False, tolerance=0.0):
        """Sky-view factors and sun visibility of facets, evaluated on the server (FacetQuery):
        a FacetValues of the facets `ids` (in that order), or of [first, first + count) (count 0:
        to the last facet).

        rays_per_facet > 0: skyview, the fraction of that many cosine-weighted rays about each
        facet's normal (seeded by `seed` and the facet id) that nothing blocks, NaN for a
        degenerate facet: the numbers of mortar-query skyview; skyview_stderr its standard error
        and sky_rays the rays it took. tolerance > 0: each facet's rays come in rounds (32, then
        doubling) until the 95 % half-width of its value (3.182 x skyview_stderr) is at most
        tolerance, rays_per_facet then the most. sun: a direction towards the sun
        or an N x 3 list of them (a day's sun path): lit, one bool per facet and direction, True
        when the facet faces it (either side with two_sided) and nothing blocks it.
        MortarError(INVALID_ARGUMENT) names a bad field.
        """
        request = mortar_pb2.FacetQueryRequest(first=first, count=count,
                                               rays_per_facet=rays_per_facet, seed=seed,
                                               two_sided=two_sided, tolerance=tolerance)
        if ids is not None:
            request.ids.extend(int(i) for i in np.asarray(ids, np.uint64).ravel())
        directions = np.zeros((0, 3)) if sun is None else np.atleast_2d(np.asarray(sun, float))
        if directions.ndim != 2 or directions.shape[1] != 3:
            raise ValueError(f"sun must be a direction or an N x 3 list of them, not of shape "
                             f"{directions.shape}")
        for x, y, z in directions:
            request.sun_directions.add(x=float(x), y=float(y), z=float(z))
        self.last_stats = mortar_pb2.TraceStats()
        out_ids, sky, err, rays, lit = [], [], [], [], []

        def take(block):
            n = len(block.ids)
            sky_n = n if rays_per_facet > 0 else 0
            if len(block.skyview) != sky_n or len(block.skyview_stderr) != sky_n or \
                    len(block.sky_rays) != sky_n or len(block.lit) != n * len(directions):
                raise MortarError(grpc.StatusCode.INTERNAL,
                                  f"FacetQuery: a block of {n} facets holds "
                                  f"{len(block.skyview)} skyview values, "
                                  f"{len(block.skyview_stderr)} standard errors, "
                                  f"{len(block.sky_rays)} ray counts and {len(block.lit)} "
                                  "lit flags")
            out_ids.append(np.array(block.ids, np.uint64))
            sky.append(np.array(block.skyview, np.float64))
            err.append(np.array(block.skyview_stderr, np.float64))
            rays.append(np.array(block.sky_rays, np.uint32))
            lit.append(np.frombuffer(block.lit, np.uint8).reshape(n, len(directions)))
            _add_stats(self.last_stats, block.stats)
            return n

        self._facet_blocks(request, take)
        cat = (lambda parts, empty: np.concatenate(parts) if parts else empty)
        return FacetValues(
            ids=cat(out_ids, np.empty(0, np.uint64)),
            skyview=cat(sky, np.empty(0)) if rays_per_facet > 0 else None,
            skyview_stderr=cat(err, np.empty(0)) if rays_per_facet > 0 else None,
            sky_rays=cat(rays, np.empty(0, np.uint32)) if rays_per_facet > 0 else None,
            lit=cat(lit, np.empty((0, len(directions)), np.uint8)).astype(bool)
            if len(directions) else None)

    def _facet_blocks(self, request, take):
        """FacetQuery's blocks to take(block), which returns its facets. A facet's values depend
        on its id and the request alone, so a call that ends UNAVAILABLE goes on on another
        gateway from the first facet not yet received."""
        end = self._call_end()
        failover = Failover(self._gateways, "FacetQuery")
        received = 0
        for i in failover:
            blocks = self._gateways.gateways[i].facet_query(
                _facets_after(request, received), timeout=self._left(end),
                metadata=self._metadata)
            try:
                for block in blocks:
                    received += take(block)
            except grpc.RpcError as e:
                if failover.retry(i, e):
                    continue
                raise MortarError(e.code(), e.details()) from None
            failover.succeeded(i)
            return
        raise failover.exhausted()

    def trace_camera(self, eye, look_at, width, height, up=(0.0, 0.0, 1.0), fov=60.0,
                     projection="pinhole", ortho_width=0.0, jitter_seed=None, fields=None,
                     rows_per_message=0):
        """A camera frame generated and traced on the server (TraceCamera): Hits of the
        width x height pixels, row-major from the top-left (reshape to (height, width)).

        projection: "pinhole" (fov: horizontal, in (0, 180)), "fisheye" (equidistant, fov
        across the width, in (0, 360]; pixels outside the image circle are misses) or "ortho"
        (parallel rays from a rectangle ortho_width wide around eye). jitter_seed: None for each
        pixel's centre, else a seeded point of it. fields as in intersect. The frame equals the
        same rays sent to intersect in f64, bit for bit. MortarError(INVALID_ARGUMENT) names a
        bad camera field.
        """
        names = {"pinhole": mortar_pb2.CameraRequest.PINHOLE,
                 "fisheye": mortar_pb2.CameraRequest.FISHEYE,
                 "ortho": mortar_pb2.CameraRequest.ORTHOGRAPHIC}
        if projection not in names:
            raise ValueError(f"projection must be one of {', '.join(names)}, not {projection!r}")
        wanted = _hit_fields(fields)
        request = mortar_pb2.CameraRequest(
            projection=names[projection], fov_degrees=fov, ortho_width=ortho_width,
            width=width, height=height, jitter=jitter_seed is not None,
            jitter_seed=jitter_seed or 0, rows_per_message=rows_per_message)
        for name, value in (("eye", eye), ("look_at", look_at), ("up", up)):
            x, y, z = (float(c) for c in value)
            getattr(request, name).CopyFrom(mortar_pb2.Vec3(x=x, y=y, z=z))
        if wanted is not None:
            request.hit_fields.paths.extend(wanted)
        out = _empty_hits(width * height)
        self.last_f64_rays = 0
        # CameraRequest cannot ask for the rest of a frame: a frame that ends UNAVAILABLE is
        # traced again whole on another gateway, over the rows already written.
        end = self._call_end()
        failover = Failover(self._gateways, "TraceCamera")
        for i in failover:
            bands = self._gateways.gateways[i].trace_camera(request, timeout=self._left(end),
                                                            metadata=self._metadata)
            try:
                self._read_frame(bands, width, wanted, out)
            except grpc.RpcError as e:
                if failover.retry(i, e):
                    continue
                raise MortarError(e.code(), e.details()) from None
            failover.succeeded(i)
            return out
        raise failover.exhausted()

    def _read_frame(self, bands, width, wanted, out):
        """A TraceCamera call's bands of whole rows into `out`, checked as they come."""
        n = len(out)
        self.last_stats = mortar_pb2.TraceStats()
        done = index = 0
        for data in bands:
            split = _split_hits(data, index)
            rays = _band_rays(split[1])
            if rays == 0 or rays % width or rays > n - done:
                raise MortarError(grpc.StatusCode.INTERNAL,
                                  f"TraceCamera: message {index} holds {rays} pixels: not "
                                  f"whole rows of {width} within the {n - done} left")
            _add_stats(self.last_stats,
                       _decode_hits(data, _Message(index, done, rays), out, wanted, split))
            done += rays
            index += 1
        if done != n:
            raise MortarError(grpc.StatusCode.INTERNAL,
                              f"TraceCamera: the server ended the frame after {done} of {n} "
                              "pixels")

    def occluded(self, origins, directions, tnear=None, tfar=None, precision="auto"):
        """Whether anything is hit within [tnear, tfar]: one bool per ray, in ray order.

        For shadow and visibility rays; the arguments and errors are those of intersect.
        """
        rays = _rays(origins, directions, tnear, tfar)
        _check_precision(precision)
        out = np.empty(len(rays[0]), bool)
        self._run("Occluded", rays, lambda data, m: _decode_occlusion(data, m, out), b"",
                  precision)
        return out

    def _run(self, kind, rays, decode, mask=b"", precision="auto", per=None, extra=b""):
        """Sends `rays` in messages and has `decode(answer bytes, _Message)` take each answer;
        `mask`, a serialised hit_fields, and `extra`, more serialised RayBatch fields, go into
        every message; each message's directions and windows go in f32 or f64 as `precision`
        says (_send_f64); `per`: rays a message (None: rays_per_message())."""
        self.last_stats = mortar_pb2.TraceStats()
        self.last_f64_rays = 0
        n = len(rays[0])
        if n == 0:
            return
        per = per or self.rays_per_message()
        messages = [_Message(i, first, min(per, n - first))
                    for i, first in enumerate(range(0, n, per))]

        def encode(m):
            rows = slice(m.first, m.first + m.rays)
            part = [None if a is None else a[rows] for a in rays]
            f64 = _send_f64(precision, part)
            if f64:
                self.last_f64_rays += m.rays
            return _encode_ray_batch(*part, mask, f64) + extra

        if len(messages) == 1:  # the unary RPC, whose errors name rays of the input
            data = encode(messages[0])
            answer = self._unary(kind, messages[0].rays, lambda g, timeout: g.unary[kind](
                data, timeout=timeout, metadata=self._metadata))
            _add_stats(self.last_stats, decode(answer, messages[0]))
            return
        if len(self._gateways) > 1:
            SpreadCall(self._gateways, kind, messages, encode,
                       lambda answer, m: _add_stats(self.last_stats, decode(answer, m)),
                       _annotate_ray_index, self._deadline, self._metadata,
                       _MAX_IN_FLIGHT).run()
            return
        self._stream_messages(kind, messages, encode, decode)

    def _stream_messages(self, kind, messages, encode, decode):
        """The messages on one stream to the one gateway."""
        # gRPC pulls the requests from its own thread; the semaphore holds that thread back to
        # _MAX_IN_FLIGHT unanswered messages, and `stop` lets it go when the call ends early.
        in_flight = threading.Semaphore(_MAX_IN_FLIGHT)
        stop = threading.Event()

        def requests():
            for m in messages:
                in_flight.acquire()
                if stop.is_set():
                    return
                yield encode(m)

        call = self._gateways.gateways[0].stream[kind](requests(), timeout=self._deadline,
                                                       metadata=self._metadata)
        answered = 0
        try:
            for answer in call:
                if answered == len(messages):
                    raise MortarError(grpc.StatusCode.INTERNAL,
                                      f"the server sent answer {answered} before its message")
                in_flight.release()
                _add_stats(self.last_stats, decode(answer, messages[answered]))
                answered += 1
        except grpc.RpcError as e:
            # Answers come in order, so the error is about the first unanswered message.
            failed = messages[answered] if answered < len(messages) else _Message(answered, 0, 0)
            raise MortarError(e.code(), _annotate_ray_index(e.details(), failed)) from None
        finally:
            stop.set()
            in_flight.release()
            call.cancel()
        if answered != len(messages):
            raise MortarError(grpc.StatusCode.INTERNAL,
                              f"the server ended the stream after {answered} answers, with "
                              f"{len(messages) - answered} messages unanswered")
