# The steady-state estimate on synthetic series with a known answer.
test_steady = executable('test_steady', 'test_steady.c',
  include_directories : test_inc,
  dependencies : [steady_dep])
foreach t : ['constant', 'replicas', 'relaxation', 'exponential', 'ramp', 'step_change', 'minimum_span', 'zero_mean',
             'window_mean', 'bad_input', 'sticky', 'coverage']
  test('steady-' + t, test_steady, args : [t], suite : 'steady', timeout : 120)
endforeach
