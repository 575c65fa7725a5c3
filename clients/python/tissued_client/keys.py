"""CURVE keys for the client side (protocol/PROTOCOL.md, "Authentication and roles").

A server started with --curve-secret only talks to clients that know its public
key and present a key of their own that it lists. Keys are ZeroMQ certificate
files (``tissued keygen NAME`` or pyzmq's ``zmq.auth.create_certificates``):
give the server's public ``server.key`` and your own ``NAME.key_secret``. A
40-character Z85 key string works too (public key for the server; for the
client, the secret key, whose public half is derived).

The environment variables TISSUED_SERVER_KEY and TISSUED_KEY are used when the
arguments are not given. A secret key file that other users may read is refused
(PermissionError), as the server refuses its own and tissuectl refuses yours:
``chmod 600`` it (pyzmq's create_certificates leaves the mode to the umask).
"""
import os

import zmq
import zmq.auth


def _load(key, want_secret):
    """(public, secret or None) as Z85 bytes, from a certificate file or a Z85 string."""
    if isinstance(key, bytes):
        key = key.decode("ascii")
    if isinstance(key, str) and len(key) == 40 and not os.path.exists(key):
        z = key.encode("ascii")
        if want_secret:
            return zmq.curve_public(z), z
        return z, None
    path = os.fspath(key)
    if want_secret:
        mode = os.stat(path).st_mode
        if mode & 0o077:
            # anyone who can read it can act as you: refused like the server's own
            raise PermissionError("secret key file %s is open to other users (mode %04o): "
                                  "chmod 600 %s" % (path, mode & 0o7777, path))
    public, secret = zmq.auth.load_certificate(path)
    if want_secret and not secret:
        raise ValueError("%s holds no secret key: give NAME.key_secret, not NAME.key" % path)
    return public, secret


def curve_credentials(server_key=None, client_key=None):
    """(client public, client secret, server public) as Z85 bytes, or None for plaintext."""
    server_key = server_key or os.environ.get("TISSUED_SERVER_KEY") or None
    client_key = client_key or os.environ.get("TISSUED_KEY") or None
    if not server_key and not client_key:
        return None
    if not (server_key and client_key):
        raise ValueError("CURVE needs both the server's public key (server_key / "
                         "TISSUED_SERVER_KEY) and your secret key (client_key / TISSUED_KEY)")
    spub, _ = _load(server_key, False)
    cpub, csec = _load(client_key, True)
    return cpub, csec, spub


def apply_curve(sock, creds):
    """Make sock a CURVE client with creds from curve_credentials (None: leave it plain)."""
    if creds is None:
        return
    sock.curve_publickey, sock.curve_secretkey, sock.curve_serverkey = creds
