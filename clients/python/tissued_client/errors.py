"""Errors raised by the tissued client.

Every error the server sends back (a JSON-RPC 2.0 error object) becomes a
TissuedError carrying the server's code, its message word for word and its
optional data. Each known code has its own subclass, so callers can write
``except NotLiveSettable:`` or test ``err.code == -32002``; both work.
"""

# JSON-RPC 2.0 codes and the server's own (protocol/PROTOCOL.md, src/server/jsonrpc.h).
PARSE_ERROR = -32700
INVALID_REQUEST = -32600
METHOD_NOT_FOUND = -32601
INVALID_PARAMS = -32602
INTERNAL_ERROR = -32603
UNSTABLE = -32000
BUSY = -32001
NOT_LIVE_SETTABLE = -32002
CANCELLED = -32003
SCENE_ERROR = -32004
TOO_LARGE = -32005
SHUTTING_DOWN = -32006
FORBIDDEN = -32007
RATE_LIMITED = -32008


class TissuedError(Exception):
    """An error reported by the server (or, for subclasses below, by the client).

    Attributes:
        code: the JSON-RPC error code (an int), None for client-side errors.
        message: the server's message, exactly as it worded it.
        data: the error's optional ``data`` member (a dict or None).
        name: a short name for the code ("invalid_params", "unstable", ...).
    """

    name = "error"

    def __init__(self, code, message, data=None):
        super().__init__(message)
        self.code = code
        self.message = message
        self.data = data

    def __str__(self):
        return self.message

    def __repr__(self):
        return "%s(code=%r, message=%r, data=%r)" % (type(self).__name__, self.code,
                                                     self.message, self.data)


class ParseError(TissuedError):
    name = "parse_error"


class InvalidRequest(TissuedError):
    name = "invalid_request"


class MethodNotFound(TissuedError):
    name = "method_not_found"


class InvalidParams(TissuedError):
    name = "invalid_params"


class InternalError(TissuedError):
    name = "internal_error"


class Unstable(TissuedError):
    """Numerical instability: the simulation paused at its last good state."""
    name = "unstable"


class Busy(TissuedError):
    name = "busy"


class NotLiveSettable(TissuedError):
    """The parameter exists but cannot change while the tissue lives (use reset)."""
    name = "not_live_settable"


class Cancelled(TissuedError):
    """A waited-for goal was replaced, the tissue reset, or the server stopped."""
    name = "cancelled"


class SceneError(TissuedError):
    name = "scene_error"


class TooLarge(TissuedError):
    name = "too_large"


class ShuttingDown(TissuedError):
    name = "shutting_down"


class Forbidden(TissuedError):
    """This client's key is an observer's: it may read and subscribe, not steer."""
    name = "forbidden"


class RateLimited(TissuedError):
    """This connection sent requests faster than its share; data["retry_after_ms"]."""
    name = "rate_limited"


class Timeout(TissuedError, TimeoutError):
    """No reply (or no stream message) within the timeout. code is None."""
    name = "timeout"

    def __init__(self, message, data=None):
        TissuedError.__init__(self, None, message, data)


class ProtocolError(TissuedError):
    """The server sent something that is not a valid reply or stream message."""
    name = "protocol_error"

    def __init__(self, message, data=None):
        TissuedError.__init__(self, None, message, data)


class SequenceGap(TissuedError):
    """Stream messages were lost (a subscriber fell behind the server's queue).

    data: {"topic", "expected", "got", "lost"}.
    """
    name = "sequence_gap"

    def __init__(self, topic, expected, got):
        lost = got - expected
        TissuedError.__init__(self, None,
                              "%s: %d message(s) lost (expected seq %d, got %d)" %
                              (topic, lost, expected, got),
                              {"topic": topic, "expected": expected, "got": got, "lost": lost})
        self.topic, self.expected, self.got, self.lost = topic, expected, got, lost


_BY_CODE = {
    PARSE_ERROR: ParseError, INVALID_REQUEST: InvalidRequest,
    METHOD_NOT_FOUND: MethodNotFound, INVALID_PARAMS: InvalidParams,
    INTERNAL_ERROR: InternalError, UNSTABLE: Unstable, BUSY: Busy,
    NOT_LIVE_SETTABLE: NotLiveSettable, CANCELLED: Cancelled, SCENE_ERROR: SceneError,
    TOO_LARGE: TooLarge, SHUTTING_DOWN: ShuttingDown, FORBIDDEN: Forbidden,
    RATE_LIMITED: RateLimited,
}


def error_from_reply(err):
    """The TissuedError (subclass) for a JSON-RPC error object."""
    code = err.get("code")
    message = err.get("message", "")
    cls = _BY_CODE.get(code, TissuedError)
    return cls(code, message, err.get("data"))
