"""tissued_client: steer and watch a live tissued simulation from Python.

    from tissued_client import Client
    with Client("tcp://127.0.0.1:5555") as c:
        c.set(shear_rate=1e-4)
        snap = c.snapshot()            # numpy arrays + cell polygons
        for s in c.subscribe("stress", timeout=5):
            print(s["strain"], s["sxy"])

Needs only python3-zmq and python3-numpy (python3-h5py for reading HDF5
recordings with tissued_client.h5).
"""
from .client import DEFAULT_ENDPOINT, DEFAULT_STREAM_ENDPOINT, Client
from .errors import (Busy, Cancelled, InternalError, InvalidParams, InvalidRequest,
                     MethodNotFound, NotLiveSettable, ParseError, ProtocolError, SceneError,
                     SequenceGap, ShuttingDown, Timeout, TissuedError, TooLarge, Unstable,
                     Forbidden)
from .snapshot import Snapshot
from .stream import TOPICS, Gap, Subscription, decode, to_arrays

__version__ = "0.1.0"

__all__ = [
    "Client", "Snapshot", "Subscription", "Gap", "decode", "to_arrays", "TOPICS",
    "DEFAULT_ENDPOINT", "DEFAULT_STREAM_ENDPOINT",
    "TissuedError", "ParseError", "InvalidRequest", "MethodNotFound", "InvalidParams",
    "InternalError", "Unstable", "Busy", "NotLiveSettable", "Cancelled", "SceneError",
    "TooLarge", "ShuttingDown", "Timeout", "ProtocolError", "SequenceGap", "Forbidden",
]
