"""The error every failed call raises (mortar_client.MortarError)."""


class MortarError(Exception):
    """A failed call: the gRPC status code and the server's (or the client's) message."""

    def __init__(self, code, details):
        super().__init__(f"{code.name}: {details}")
        self.code = code
        self.details = details
