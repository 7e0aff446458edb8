# daemon: converged, the coordinator: jobs, passes and their units for the
# workers, the worker connections, the merge, the store, the HTTP API,
# uploads and the configuration. The image analysis it runs after every
# pass is a library of its own in analysis/ (also called by the CLI, the
# tests and the benchmarks), which includes nothing from here.
subdir('analysis')
daemon_inc = include_directories('.')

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
# It stores the pass loop's records (cv_pass_loop.h), so it sees analysis/'s
# headers.
store_lib = static_library('cv_store', 'store.c', include_directories: daemon_inc,
  dependencies: [proto_dep, sqlite_dep, estimate_dep])
store_dep = declare_dependency(link_with: store_lib, include_directories: daemon_inc,
  dependencies: [proto_dep, sqlite_dep, estimate_dep])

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
