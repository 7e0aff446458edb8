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

# The error estimator's numerics: the noncentral chi-squared distribution
# with one degree of freedom, and the image's mixture of them.
ncx2_lib = static_library('cv_ncx2', 'ncx2.c', 'mixture.c',
  include_directories: daemon_inc,
  dependencies: [proto_dep, m_dep])
ncx2_dep = declare_dependency(link_with: ncx2_lib, include_directories: daemon_inc,
  dependencies: [proto_dep, m_dep])

# The error estimator of the denoised image (cv_estimate.h): probes through
# a denoiser, the kd-tree, the chi-squared model.
# The pass loop (goal, plan, analyse, decide) and its JSON report sit on top.
estimate_lib = static_library('cv_estimate', 'estimate.c', 'kdtree.c', 'analysis.c',
  'goal.c', 'pass_loop.c', 'report.c',
  include_directories: daemon_inc,
  dependencies: [denoise_dep, ncx2_dep, jansson_dep, m_dep])
estimate_dep = declare_dependency(link_with: estimate_lib, include_directories: daemon_inc,
  dependencies: [denoise_dep, ncx2_dep, jansson_dep, m_dep])

# A render's result files (EXR, JSON report, PNG preview): the CLI and the
# daemon write the same ones.
outputs_lib = static_library('cv_outputs', 'outputs.c', include_directories: daemon_inc,
  dependencies: [estimate_dep, image_dep, jansson_dep])
outputs_dep = declare_dependency(link_with: outputs_lib, include_directories: daemon_inc,
  dependencies: [estimate_dep, image_dep, jansson_dep])

# The coordinator's frame merge (units in sample-range order per tile) and
# its checkpoint files.
merge_lib = static_library('cv_merge', 'merge.c', include_directories: daemon_inc,
  dependencies: [proto_dep])
merge_dep = declare_dependency(link_with: merge_lib, include_directories: daemon_inc,
  dependencies: [proto_dep])

# Scene uploads (a .glb, or a tar of an OBJ or glTF folder): checked by
# loading them with the renderer, then stored by their SHA-256.
scene_upload_lib = static_library('cv_scene_upload', 'scene_upload.c',
  include_directories: daemon_inc, dependencies: [proto_dep, render_dep, sodium_dep])
scene_upload_dep = declare_dependency(link_with: scene_upload_lib,
  include_directories: daemon_inc, dependencies: [proto_dep, render_dep, sodium_dep])

# The coordinator's scheduler: jobs -> passes -> leased work units. Pure (no
# I/O, no threads, no clock), so its tests drive it directly.
scheduler_lib = static_library('cv_scheduler', 'scheduler.c', include_directories: daemon_inc,
  dependencies: [proto_dep])
scheduler_dep = declare_dependency(link_with: scheduler_lib, include_directories: daemon_inc,
  dependencies: [proto_dep])

# The coordinator's sqlite database (cv_store.h): scenes, jobs, passes,
# completed units and worker connections, read back after a restart.
store_lib = static_library('cv_store', 'store.c', include_directories: daemon_inc,
  dependencies: [proto_dep, sqlite_dep])
store_dep = declare_dependency(link_with: store_lib, include_directories: daemon_inc,
  dependencies: [proto_dep, sqlite_dep])

# The coordinator: its jobs as workers see them (farm.c), the worker
# connections (worker_server.c), and the daemon's command line.
# The daemon's jobs (jobs.c: the pass loop over the farm, the analysis
# thread, the store) and their JSON (job_spec.c) sit on top, then HTTP.
farm_lib = static_library('cv_farm', 'farm.c', 'worker_server.c', 'job_spec.c', 'jobs.c',
  'jobs_resume.c', 'jobs_read.c',
  'http_api.c', 'upload_queue.c', 'daemon_config.c', 'daemon_log.c', 'state_lock.c',
  include_directories: daemon_inc,
  dependencies: [scheduler_dep, merge_dep, auth_dep, sodium_dep, microhttpd_dep, jansson_dep,
    image_dep, store_dep, outputs_dep, estimate_dep, scene_upload_dep, threads_dep])
farm_dep = declare_dependency(link_with: farm_lib, include_directories: daemon_inc,
  dependencies: [scheduler_dep, merge_dep, auth_dep, sodium_dep, microhttpd_dep, jansson_dep,
    image_dep, store_dep, outputs_dep, estimate_dep, scene_upload_dep, threads_dep])
converged_exe = executable('converged', 'converged.c', dependencies: [farm_dep, image_dep],
  install: true)
