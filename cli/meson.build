# cli: the `converge` command (render, denoise, estimate now; submit/wait/fetch with the farm).
# A folder as the deterministic tar `converge submit` uploads (tests/test_tar_write.c too).
tar_write_lib = static_library('cv_tar_write', 'tar_write.c', dependencies: [proto_dep])
tar_write_dep = declare_dependency(link_with: tar_write_lib,
  include_directories: include_directories('.'), dependencies: [proto_dep])
converge_exe = executable('converge',
  'converge.c', 'args.c', 'cmd_render.c', 'cmd_denoise.c', 'cmd_estimate.c', 'result.c',
  'progress.c', 'cmd_farm.c', 'http_client.c',
  dependencies: [render_dep, image_dep, denoise_dep, estimate_dep, outputs_dep, auth_dep,
    jansson_dep, tar_write_dep],
  install: true)
