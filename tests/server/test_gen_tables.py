"""tools/gen_tables.py: adding a command is its spec file (plus its handler). In a copy of the
tree, a new spec gives its dispatcher row, its schemas and its PROTOCOL.md row; --check then
passes; removing the spec removes its schemas; a malformed spec is refused with its reason."""
import contextlib
import io
import json
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tdharness as h  # noqa: E402

sys.path.insert(0, os.path.join(h.ROOT, "tools"))
import gen_tables  # noqa: E402

PING = {"name": "ping", "summary": "answer at once", "description": "A test command.",
        "handler": "cmd_ping", "role": "observer", "mutates": False,
        "params": [{"name": "echo", "type": "string", "required": True, "min_length": 1,
                    "choices": ["a", "b"], "doc": "what to echo"}],
        "result": {"type": "object"}}


def tree():
    """A copy of the generated files' sources and outputs."""
    root = tempfile.mkdtemp(prefix="gen_tables_")
    shutil.copytree(os.path.join(h.ROOT, "protocol"), os.path.join(root, "protocol"))
    os.makedirs(os.path.join(root, "src", "server"))
    shutil.copy(os.path.join(h.ROOT, "src", "server", "commands.def"),
                os.path.join(root, "src", "server"))
    return root


def run(*args):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = gen_tables.main([h.tissued_binary()] + list(args))
    return rc, err.getvalue()


def write_spec(root, spec):
    with open(os.path.join(root, "protocol", "commands", spec["name"] + ".json"), "w") as f:
        json.dump(spec, f)


def read(root, *parts):
    return open(os.path.join(root, *parts), encoding="utf-8").read()


def test_current_tree_is_current():
    root = tree()
    try:
        assert run("--check", root) == (0, "")
    finally:
        shutil.rmtree(root)


def test_add_and_remove_a_command():
    root = tree()
    try:
        write_spec(root, PING)
        with open(os.path.join(root, "protocol", "PROTOCOL.md"), "a") as f:
            f.write("\n### ping\n\nAnswers.\n")
        rc, err = run("--check", root)
        assert rc == 1 and "commands.def" in err and "requests/ping.json" in err, err
        assert run(root) == (0, "")
        c = read(root, "src", "server", "commands.def")
        assert '{.name = "ping", .handler = cmd_ping, .args = ping_args' in c, c
        assert '.role = SRV_ROLE_OBSERVER' in c.split('"ping", .handler')[1].split("}")[0]
        assert 'ping_echo_choices[] = {"a", "b", NULL}' in c
        assert '.min_length = 1' in c.split("ping_args[]")[1]
        rq = json.loads(read(root, "protocol", "schemas", "requests", "ping.json"))
        assert rq["required"] == ["jsonrpc", "method", "params"], rq
        echo = rq["properties"]["params"]["properties"]["echo"]
        assert echo["enum"] == ["a", "b"] and echo["minLength"] == 1, echo
        rs = json.loads(read(root, "protocol", "schemas", "results", "ping.json"))
        assert rs["properties"]["result"] == {"type": "object"}, rs
        assert "| [`ping`](#ping) | observer | no | at once | `echo` | answer at once |" in \
            read(root, "protocol", "PROTOCOL.md")
        assert run("--check", root) == (0, "")
        os.remove(os.path.join(root, "protocol", "commands", "ping.json"))
        rc, err = run("--check", root)
        assert rc == 1 and "requests/ping.json (to delete)" in err, err
        assert run(root)[0] == 0
        assert not os.path.exists(os.path.join(root, "protocol", "schemas", "requests", "ping.json"))
        assert read(root, "src", "server", "commands.def") == \
            read(h.ROOT, "src", "server", "commands.def")
    finally:
        shutil.rmtree(root)


def test_bad_specs_refused():
    cases = [
        ({"colour": "red"}, "unknown keys"),
        ({"role": "admin"}, "role must be"),
        ({"mutates": True}, "observer command must not mutate"),
        ({"defers": "with_wait"}, "needs a boolean param"),
        ({"name": "pong"}, "differs from the file name"),
        ({"params": [{"name": "n", "type": "integer", "required": False, "min": 1, "doc": "d"}]},
         "min and max together"),
        ({"params": [{"name": "n", "type": "float", "required": False, "doc": "d"}]}, "type must be"),
    ]
    for change, reason in cases:
        root = tree()
        try:
            with open(os.path.join(root, "protocol", "PROTOCOL.md"), "a") as f:
                f.write("\n### ping\n")
            spec = dict(PING, **change)
            with open(os.path.join(root, "protocol", "commands", "ping.json"), "w") as f:
                json.dump(spec, f)
            rc, err = run(root)
            assert rc == 1 and reason in err, (change, rc, err)
        finally:
            shutil.rmtree(root)
    root = tree()
    try:  # a command PROTOCOL.md does not document
        write_spec(root, PING)
        rc, err = run(root)
        assert rc == 1 and "no ### heading for the command ping" in err, err
    finally:
        shutil.rmtree(root)


if __name__ == "__main__":
    h.run_tests([test_current_tree_is_current, test_add_and_remove_a_command, test_bad_specs_refused])
