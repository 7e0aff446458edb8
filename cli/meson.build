# cli: the `converge` command (render, denoise, estimate now; submit/wait/fetch with the farm).
converge_exe = executable('converge',
  'converge.c', 'args.c', 'cmd_render.c', 'cmd_denoise.c', 'cmd_estimate.c', 'result.c',
  'progress.c', 'cmd_farm.c', 'http_client.c',
  dependencies: [render_dep, image_dep, denoise_dep, estimate_dep, auth_dep, jansson_dep],
  install: true)
