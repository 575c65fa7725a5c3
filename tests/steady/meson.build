# The steady-state estimate on synthetic series with a known answer.
test_steady = executable('test_steady', 'test_steady.c',
  include_directories : test_inc,
  dependencies : [steady_dep])
foreach t : ['constant', 'replicas', 'relaxation', 'exponential', 'ramp', 'step_change', 'minimum_span', 'zero_mean',
             'window_mean', 'bad_input', 'sticky', 'coverage',
             'drift_coverage', 'first_block', 'reason_text']
  test('steady-' + t, test_steady, args : [t], suite : 'steady', timeout : 120)
endforeach
# The Python rule's errors against the C estimate's on the same series (the two share one
# formula: tissued_client.analysis.block_error and steady.c window_test).
steady_series = executable('steady_series', 'steady_series.c',
  dependencies : [steady_dep])
steady_py_env = environment()
steady_py_env.set('STEADY_SERIES', steady_series.full_path())
steady_py_env.set('PYTHONDONTWRITEBYTECODE', '1')
test('steady-python-rule', python3_debian,
  args : ['-m', 'pytest', '-q', '-p', 'no:cacheprovider', files('test_python_rule.py')],
  env : steady_py_env,
  depends : [steady_series],
  workdir : meson.current_source_dir(),
  suite : 'steady',
  timeout : 120)
