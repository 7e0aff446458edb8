# bench: benchmarks (not tests): print measured figures.

# `ninja -C build bench-render`: converge vs Embree's pathtracer tutorial vs
# Blender Cycles on the Embree Cornell box (a few minutes; see README.md).
run_target('bench-render',
  command: [files('render_bench.sh'), '--converge', converge_exe,
            '--buildtype', get_option('buildtype')],
  depends: converge_exe)

# `ninja -C build bench-cycles-adaptive`: converge's relMSE goal against
# Cycles' adaptive sampling at noise thresholds 0.1 and 0.01, wall time to
# the same true error, at 128x128 and 512x512 (references cached in
# bench-cache; about 1.5 hours on 2 cores the first time; see README.md).
run_target('bench-cycles-adaptive',
  command: [files('cycles_adaptive.py'), '--converge', converge_exe,
            '--buildtype', get_option('buildtype'),
            '--cache', meson.project_build_root() / 'bench-cache' / 'cycles-adaptive'],
  depends: converge_exe)

# `ninja -C build bench-denoise`: every denoiser on every reference scene at
# 4-256 spp against the high-spp references of tests/reference_scenes.h (the
# committed ones when fresh, else rendered once into bench-cache: 5-10
# minutes), speed on 1024x1024, the goals (see README.md).
bench_denoise_exe = executable('bench_denoise', 'bench_denoise.c',
  c_args: ['-DCV_SOURCE_ROOT="@0@"'.format(meson.project_source_root()),
           '-DCV_BENCH_CACHE_DEFAULT="@0@"'.format(meson.project_build_root() / 'bench-cache'),
           '-DCV_BUILDTYPE="@0@"'.format(get_option('buildtype'))],
  dependencies: [render_dep, image_dep, denoise_dep, reference_scenes_dep])
run_target('bench-denoise', command: [bench_denoise_exe])

# `ninja -C build bench-estimate`: what denoise + error estimate cost beside
# a 64-spp render of the Cornell box (512x512; see README.md).
bench_estimate_exe = executable('bench_estimate', 'bench_estimate.c',
  dependencies: [render_dep, denoise_dep, estimate_dep])
run_target('bench-estimate', command: [bench_estimate_exe])

# `ninja -C build bench-ingest`: unit results per second the coordinator's
# worker server takes from 1, 10 and 100 simulated workers on loopback.
bench_ingest_exe = executable('bench_ingest', 'bench_ingest.c',
  dependencies: [farm_dep, threads_dep])
run_target('bench-ingest', command: [bench_ingest_exe])

# `ninja -C build bench-farm`: one job on 1 and on 2 real worker processes
# (one render thread each): wall times, speed-up, identical files.
run_target('bench-farm', command: [files('farm_scaling.sh'), meson.project_build_root()],
  depends: [converged_exe, worker_exe])

# `ninja -C build bench-upload`: HTTP latency while scene uploads are
# checked (on the upload thread), next to each upload's time.
run_target('bench-upload', command: [files('upload_latency.sh'), meson.project_build_root()],
  depends: [converged_exe])

# `ninja -C build bench-memory`: the coordinator's resident memory after
# each of five jobs in a row (ended jobs keep no frames).
run_target('bench-memory', command: [files('daemon_memory.sh'), meson.project_build_root()],
  depends: [converged_exe, worker_exe])

# `ninja -C build bench-time-vs-error`: run time against error on the
# reference scenes: fixed spp 16..4096, the oracle's spp for a relMSE and a
# p95 goal, goal-driven runs (the pass loop of `converge render --goal`)
# against it; CSV and SVG plots in bench-out/time-vs-error (see README.md;
# all nine scenes with 5 seeds at 16..4096 spp take hours on 2 cores: the binary
# takes --scene, --seeds, --max-spp, --size, --quick).
time_vs_error_exe = executable('time_vs_error', 'time_vs_error.c', 'time_vs_error_out.c',
  'svg_plot.c',
  c_args: ['-DCV_SOURCE_ROOT="@0@"'.format(meson.project_source_root()),
           '-DCV_BENCH_CACHE_DEFAULT="@0@"'.format(meson.project_build_root() / 'bench-cache'),
           '-DCV_BENCH_OUT_DEFAULT="@0@"'.format(meson.project_build_root() / 'bench-out' / 'time-vs-error'),
           '-DCV_BUILDTYPE="@0@"'.format(get_option('buildtype'))],
  dependencies: [render_dep, image_dep, denoise_dep, estimate_dep, reference_scenes_dep])
run_target('bench-time-vs-error', command: [time_vs_error_exe])
