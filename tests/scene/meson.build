# Scene layer and `tissued run` tests (suite 'scene').
test_scene_parse = executable('test_scene_parse', 'test_scene_parse.c',
  dependencies : [scene_dep])
test('scene_parse', test_scene_parse, suite : 'scene', timeout : 30)

test_protocol = executable('test_protocol', 'test_protocol.c',
  dependencies : [scene_dep])
test('protocol_stages', test_protocol, suite : 'scene', timeout : 60)
