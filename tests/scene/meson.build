# Scene layer and `tissued run` tests (suite 'scene').
test_scene_parse = executable('test_scene_parse', 'test_scene_parse.c',
  include_directories : test_inc, dependencies : [scene_dep])
test('scene_parse', test_scene_parse, suite : 'scene', timeout : 30)

test_schedule = executable('test_schedule', 'test_schedule.c',
  include_directories : test_inc, dependencies : [scene_dep])
test('schedule_stages', test_schedule, suite : 'scene', timeout : 60)

test_sample_number = executable('test_sample_number', 'test_sample_number.c',
  include_directories : test_inc, dependencies : [scene_dep])
# a bound for a hang, not a speed check: it proves the printer on 1.95 M doubles (23 s in a
# clean-clone CI at load ~30; at load 36 it ran past the old bound of 60 s)
test('sample_number', test_sample_number, suite : 'scene', timeout : 240)

# `tissued run` end to end.
test('run_cli', python3_debian,
  args : [files('test_run.py'), tissued_exe, meson.project_source_root()],
  suite : 'scene', timeout : 120)

# Scene-parser fuzz target: a replay driver in the suite (example scenes and
# every prefix of each), a libFuzzer binary with clang (not built by default).
fuzz_scene_replay = executable('fuzz_scene_replay', 'fuzz_scene.c',
  dependencies : [scene_dep])
test('scene_fuzz_replay', fuzz_scene_replay,
  args : files('../../scenes/default.json', '../../scenes/step_shear.json',
               '../../scenes/blowup.json', '../../scenes/quick.json',
               '../../scenes/dst_high.json', '../../scenes/paper_dst.json',
               '../../scenes/ensemble.json'),
  suite : 'scene', timeout : 60)
if cc.get_id() == 'clang' and cc.has_argument('-fsanitize=fuzzer-no-link')
  executable('fuzz_scene', 'fuzz_scene.c',
    dependencies : [scene_dep],
    c_args : ['-DTISSUED_LIBFUZZER', '-fsanitize=fuzzer'],
    link_args : ['-fsanitize=fuzzer'],
    build_by_default : false)
endif
test('scene_docs', python3_debian,
  args : [files('test_docs.py'), tissued_exe, meson.project_source_root()],
  suite : 'scene', timeout : 30)
