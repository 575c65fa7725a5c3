# Scene layer: scene JSON, the live-parameter table, protocol stages, samples.
scene_lib = static_library('tissued_scene',
  files('scene_json.c', 'param_table.c', 'schedule.c', 'scene.c', 'sample.c', 'replicas.c'),
  include_directories : inc,
  dependencies : [engine_dep, cjson_dep, m_dep])
scene_dep = declare_dependency(link_with : scene_lib,
  include_directories : inc,
  dependencies : [engine_dep, cjson_dep, m_dep])
