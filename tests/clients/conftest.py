import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, HERE)

import pytest  # noqa: E402

from tdserver import Server  # noqa: E402


@pytest.fixture(scope="module")
def server():
    """A running 16-cell server on free 127.0.0.1 ports, stopped after the module."""
    srv = Server(cells=16, every=10)
    srv.start()
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture
def client(server):
    from tissued_client import Client
    c = Client(server.control, timeout=5)
    try:
        yield c
    finally:
        c.close()
