# worker/render: the path tracer over a loaded scene: the light table and
# the Embree BVH (prepare.c), BSDFs, shading, the integrator and the work
# units (render.c). cv_render.h is the renderer's public API; the worker
# process, the CLI and the coordinator's upload check link it. It may
# include worker/scene/, proto/ and image/, never the worker process.
render_inc = include_directories('.')
render_lib = static_library('cv_render',
  'prepare.c', 'lights.c', 'bvh.c', 'shading.c', 'bsdf.c', 'integrator.c', 'render.c',
  include_directories: render_inc,
  dependencies: [scene_dep, embree_dep, threads_dep, m_dep])
# The renderer for its users: both include folders, since cv_render.h
# includes cv_scene.h (and the renderer's tests look inside both).
render_dep = declare_dependency(link_with: [render_lib, scene_lib],
  include_directories: [render_inc, scene_inc],
  dependencies: [proto_dep, image_dep, embree_dep, threads_dep, m_dep])
