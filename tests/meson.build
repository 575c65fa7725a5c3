# check.h, the C tests' shared minimal harness
test_inc = include_directories('include')
subdir('engine')
subdir('scene')
subdir('h5')
subdir('server')
subdir('clients')
subdir('validation')
