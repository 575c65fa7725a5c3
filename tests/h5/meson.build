# HDF5 layer tests (suite 'h5'): safe paths, checkpoints, recording, exact restart.
test_path = executable('test_h5_path', 'test_path.c', dependencies : [h5_dep])
test('h5-safe-path', test_path, suite : 'h5', timeout : 30)

test_ckpt = executable('test_h5_ckpt', 'test_ckpt.c', dependencies : [h5_dep])
foreach t : ['roundtrip', 'restart', 'errors']
  test('h5-ckpt-' + t, test_ckpt, args : [t], suite : 'h5', timeout : 60)
endforeach
