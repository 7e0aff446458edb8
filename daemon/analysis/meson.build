# daemon/analysis: the image-analysis library the coordinator runs after
# every pass, and the CLI, tests and benchmarks call directly: denoisers,
# the error estimator and its numerics, goals, the pass loop, the report and
# the result files. No sockets, no database, nothing of the coordinator
# (README.md here; tests/check_includes.py holds it to that).
analysis_inc = include_directories('.')
denoise_lib = static_library('cv_denoise',
  'denoise.c', 'parallel.c', 'denoise_nlm.c', 'nlm_prefilter.c', 'denoise_regression.c',
  'box_filter_regression.c', 'feature_prefilter_regression.c',
  include_directories: analysis_inc,
  dependencies: [proto_dep, threads_dep, m_dep])
denoise_dep = declare_dependency(link_with: denoise_lib, include_directories: analysis_inc,
  dependencies: [proto_dep, threads_dep, m_dep])

# The error estimator's numerics: the noncentral chi-squared distribution
# with one degree of freedom, and the image's mixture of them.
ncx2_lib = static_library('cv_ncx2', 'ncx2.c', 'mixture.c',
  include_directories: analysis_inc,
  dependencies: [proto_dep, m_dep])
ncx2_dep = declare_dependency(link_with: ncx2_lib, include_directories: analysis_inc,
  dependencies: [proto_dep, m_dep])

# The error estimator of the denoised image (cv_estimate.h): probes through
# a denoiser, the kd-tree, the chi-squared model.
# The pass loop (goal, plan, analyse, decide) and its JSON report sit on top.
estimate_lib = static_library('cv_estimate', 'estimate.c', 'kdtree.c', 'analysis.c',
  'variance_trust.c', 'goal.c', 'pass_loop.c', 'report.c',
  include_directories: analysis_inc,
  dependencies: [denoise_dep, ncx2_dep, jansson_dep, m_dep])
estimate_dep = declare_dependency(link_with: estimate_lib, include_directories: analysis_inc,
  dependencies: [denoise_dep, ncx2_dep, jansson_dep, m_dep])

# A render's result files (EXR, JSON report, PNG preview): the CLI and the
# daemon write the same ones.
outputs_lib = static_library('cv_outputs', 'outputs.c', include_directories: analysis_inc,
  dependencies: [estimate_dep, image_dep, jansson_dep])
outputs_dep = declare_dependency(link_with: outputs_lib, include_directories: analysis_inc,
  dependencies: [estimate_dep, image_dep, jansson_dep])
