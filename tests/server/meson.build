# Server tests (suite 'server'): a real `tissued serve` on free ports, driven by
# Python ZeroMQ clients (Debian's /usr/bin/python3 with python3-zmq and
# python3-jsonschema); every reply and stream header is checked against
# protocol/schemas.
python3_debian_srv = find_program('/usr/bin/python3', required : false)
server_tests = [
  ['server_commands', 'test_commands.py', 60],
  ['server_bad_input', 'test_bad_input.py', 60],
  ['server_streams', 'test_streams.py', 60],
  ['server_physics', 'test_physics.py', 60],
  ['server_lifecycle', 'test_lifecycle.py', 60],
]
if python3_debian_srv.found() and is_variable('tissued_exe')
  foreach t : server_tests
    test(t[0], python3_debian_srv,
      args : [files(t[1])],
      env : ['TISSUED=' + tissued_exe.full_path()],
      depends : tissued_exe,
      suite : 'server', timeout : t[2])
  endforeach
endif
