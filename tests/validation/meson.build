# Validation suite (issue 6): the asserted short mode of tests/validation/run_all.py
# (rigidity transition, yield stress, dt convergence, extremes and the regression
# scenes in regress/). About 30 s on an idle core; the full report is not a test
# (see docs/VALIDATION.md for the command that regenerates it).
python3_debian_val = python3_debian
if python3_debian_val.found() and is_variable('tissued_exe')
  test('validation-short', python3_debian_val,
    args : [files('run_all.py'), '--short', '--quiet', '--tissued', tissued_exe],
    suite : 'validation', timeout : 300)
endif
if python3_debian_val.found()
  test('validation-analysis', python3_debian_val,
    args : [files('test_analysis.py')],
    suite : 'validation', timeout : 60)
endif
