# cli: the `converge` command (render now; submit/wait/fetch with the farm).
converge_exe = executable('converge', 'converge.c', 'cmd_render.c', 'progress.c',
  dependencies: [render_dep, image_dep, denoise_dep], install: true)
