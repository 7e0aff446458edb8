# worker: the renderer library (scene loading, Embree BVH, path tracer) and,
# later, the converge-worker daemon.
worker_inc = include_directories('.')
render_lib = static_library('cv_render',
  'scene.c', 'scene_builtin.c', 'scene_obj.c', 'scene_mtl.c', 'scene_ecs.c',
  'scene_gltf.c', 'gltf_json.c', 'gltf_data.c',
  'gltf_material.c', 'texture.c',
  'environment.c', 'lights.c', 'bvh.c', 'shading.c', 'bsdf.c', 'integrator.c', 'render.c',
  include_directories: worker_inc,
  dependencies: [proto_dep, image_dep, embree_dep, jansson_dep, png_dep, jpeg_dep,
                 threads_dep, m_dep])
render_dep = declare_dependency(link_with: render_lib, include_directories: worker_inc,
  dependencies: [proto_dep, image_dep, embree_dep, threads_dep, m_dep])
# How many units the worker holds: a pure rule, a library of its own so
# tests/test_inflight.c can call it.
inflight_lib = static_library('cv_inflight', 'inflight.c', dependencies: [m_dep])
inflight_dep = declare_dependency(link_with: inflight_lib, include_directories: worker_inc,
  dependencies: [m_dep])
# The converge-worker program: connects to the coordinator, renders units.
worker_exe = executable('converge-worker',
  'worker_main.c', 'session.c', 'render_thread.c', 'worker_link.c', 'scene_cache.c',
  dependencies: [render_dep, inflight_dep, auth_dep, jansson_dep, threads_dep], install: true)
