# Server tests (suite 'server'): a real `tissued serve` on free ports, driven by
# Python ZeroMQ clients (Debian's /usr/bin/python3 with python3-zmq and
# python3-jsonschema); every reply and stream header is checked against
# protocol/schemas.
server_tests = [
  ['server_commands', 'test_commands.py', 60],
  ['server_bad_input', 'test_bad_input.py', 60],
  ['server_streams', 'test_streams.py', 60],
  ['server_batch', 'test_batch.py', 60],  # stress rows in batches for subscribers that ask (issue 14)
  ['server_physics', 'test_physics.py', 60],
  ['server_lifecycle', 'test_lifecycle.py', 60],
  ['server_protocol_doc', 'test_protocol_doc.py', 60],
  ['server_promises', 'test_promises.py', 60],
  ['server_security', 'test_security.py', 90],  # CURVE keys and roles (issue 13)
  ['server_key_errors', 'test_key_errors.py', 60],  # a bad key file's message, word for word
  ['server_responsive', 'test_responsive.py', 90],  # reset off the loop (issue 13)
  ['server_threads', 'test_threads.py', 60],  # --threads (issue 12)
  ['server_gen_tables', 'test_gen_tables.py', 60],  # command specs -> table, schemas, doc
  ['server_stream_reset', 'test_stream_reset.py', 90],  # reset under a full snapshot queue (issue 13)
  ['server_ensemble', 'test_ensemble.py', 180],  # R replicas, the steady estimate (issue 10)
  ['server_connections', 'test_connections.py', 120],  # stale waits of closed connections (fd reuse)
]
server_tests += [['server_ipv6', 'test_security.py', 60, 'ipv6']]  # SKIP (77) without ::1
foreach t : server_tests
  test(t[0], python3_debian,
    args : [files(t[1])] + (t.length() > 3 ? [t[3]] : []),
    env : ['TISSUED=' + tissued_exe.full_path(), 'TISSUECTL=' + tissuectl_exe.full_path()],
    depends : [tissued_exe, tissuectl_exe],
    suite : 'server', timeout : t[2])
endforeach

# Envelope checks and the JSON printer, in C.
test_jsonrpc = executable('test_jsonrpc', 'test_jsonrpc.c',
  include_directories : test_inc, dependencies : [server_dep])
test('server_jsonrpc', test_jsonrpc, suite : 'server', timeout : 30)

# A param's choices (protocol/commands/) and its handler's branches agree (record's action).
test_command_choices = executable('test_command_choices', 'test_command_choices.c',
  include_directories : test_inc, dependencies : [server_dep])
test('server_command_choices', test_command_choices, suite : 'server', timeout : 30)

# The request fuzz target as a replay driver (every prefix of each corpus file),
# and the short libFuzzer run (clang; skips with a message when it is missing).
fuzz_server_replay = executable('fuzz_server_replay', 'fuzz_server.c',
  include_directories : test_inc,
  dependencies : [server_dep])
test('server_fuzz_replay', fuzz_server_replay,
  args : files(
    'fuzz_corpus/status.json', 'fuzz_corpus/set.json', 'fuzz_corpus/step.json',
    'fuzz_corpus/run_until.json', 'fuzz_corpus/protocol.json', 'fuzz_corpus/stream.json',
    'fuzz_corpus/batch.json', 'fuzz_corpus/snapshot.json', 'fuzz_corpus/reset.json',
    'fuzz_corpus/help.json', 'fuzz_corpus/hello.json', 'fuzz_corpus/shutdown.json',
    'fuzz_corpus/unstable.json'),
  suite : 'server', timeout : 60)
test('server_fuzz_short', find_program('fuzz_short.sh'),
  env : ['FUZZ_SECONDS=15'],
  suite : ['server', 'fuzz'], timeout : 300)

# The ZAP handler's decision (CURVE keys and roles), fuzzed: replay here, libFuzzer in
# fuzz_short.sh.
fuzz_zap_replay = executable('fuzz_zap_replay', 'fuzz_zap.c', dependencies : [server_dep],
  include_directories : test_inc)
test('server_fuzz_zap_replay', fuzz_zap_replay,
  args : files('fuzz_corpus_zap/controller.bin', 'fuzz_corpus_zap/observer.bin',
    'fuzz_corpus_zap/stranger.bin', 'fuzz_corpus_zap/plain.bin', 'fuzz_corpus_zap/bad_version.bin'),
  suite : 'server', timeout : 60)

# Every file made from the parameter table and the command specs (tools/gen_tables.py:
# commands.def, the request/result schemas, common.json's params, PROTOCOL.md's command
# table) is current.
test('schemas_generated', python3_debian,
  args : [files('../../tools/gen_tables.py'), '--check', tissued_exe, meson.project_source_root()],
  suite : 'server', timeout : 30)
