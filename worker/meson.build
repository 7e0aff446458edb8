# worker: the renderer (scene/: the scene and its loaders; render/: the path
# tracer) and, here, the converge-worker process that runs it for the
# coordinator: its link, session, render thread, units in flight and scene
# cache.
subdir('scene')
subdir('render')
worker_inc = include_directories('.')
# How many units the worker holds: a pure rule, a library of its own so
# tests/test_inflight.c can call it.
inflight_lib = static_library('cv_inflight', 'inflight.c', dependencies: [m_dep])
inflight_dep = declare_dependency(link_with: inflight_lib, include_directories: worker_inc,
  dependencies: [m_dep])
# The worker process's own folder, for tests that compile one of its files
# in (tests/test_scene_upload.c takes scene_cache.c).
worker_process_inc_dep = declare_dependency(include_directories: worker_inc)
# The converge-worker program: connects to the coordinator, renders units.
worker_exe = executable('converge-worker',
  'worker_main.c', 'session.c', 'render_thread.c', 'render_process.c', 'worker_link.c',
  'scene_cache.c', 'fault_inject.c',
  dependencies: [render_dep, inflight_dep, auth_dep, jansson_dep, threads_dep], install: true)
