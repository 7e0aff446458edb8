# daemon: converged (issue 5) and the image-processing library it runs after
# every pass: denoisers now, the error estimator next. No network or database
# code in this library, so the CLI, tests and benchmarks call it directly.
daemon_inc = include_directories('.')
denoise_lib = static_library('cv_denoise',
  'denoise.c', 'parallel.c', 'denoise_nlm.c', 'nlm_prefilter.c', 'denoise_regression.c',
  'box_filter_regression.c', 'feature_prefilter_regression.c',
  include_directories: daemon_inc,
  dependencies: [proto_dep, threads_dep, m_dep])
denoise_dep = declare_dependency(link_with: denoise_lib, include_directories: daemon_inc,
  dependencies: [proto_dep, threads_dep, m_dep])
