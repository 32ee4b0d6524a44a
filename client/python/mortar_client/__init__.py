"""Python client of the Mortar ray service (mortar.v1.RayService, FORMATS.md section 5).

Rays and answers are NumPy arrays::

    import mortar_client
    with mortar_client.Client("127.0.0.1:50051", deadline=60) as client:
        client.wait_for_serving(30)
        hits = client.intersect(origins, directions)   # origins N x 3, directions N x 3
        blocked = client.occluded(origins, directions, tfar=distances)

A server's several gateways (SceneInfo.gateways) go as a list or as "host:port,host:port": the
client spreads messages over them and moves a message to another on UNAVAILABLE.

Installed with ``pip install --no-build-isolation client/python`` once the project is built (the
build generates the protobuf and gRPC modules into ``mortar_client/_generated/``); in a built
checkout, ``PYTHONPATH=client/python`` is enough. The generated messages are
``mortar_client.mortar_pb2`` and ``mortar_client.health_pb2``, the gRPC stubs
``mortar_client.mortar_pb2_grpc``.
"""

from mortar_client.client import (
    HIT_FIELDS,
    NO_FACET,
    NO_MATERIAL,
    PRECISIONS,
    Client,
    FacetValues,
    Hits,
    MortarError,
    MultiHits,
    health_pb2,
    mortar_pb2,
    mortar_pb2_grpc,
    read_token_file,
)
from mortar_client._generated.version import __version__

__all__ = [
    "Client", "FacetValues", "Hits", "HIT_FIELDS", "MortarError", "MultiHits", "NO_FACET",
    "NO_MATERIAL", "PRECISIONS", "health_pb2", "mortar_pb2", "mortar_pb2_grpc",
    "read_token_file", "__version__",
]
