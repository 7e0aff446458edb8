# bench: benchmarks (not tests): print measured figures.

# `ninja -C build bench-render`: converge vs Embree's pathtracer tutorial vs
# Blender Cycles on the Embree Cornell box (a few minutes; see README.md).
run_target('bench-render',
  command: [files('render_bench.sh'), '--converge', converge_exe,
            '--buildtype', get_option('buildtype')],
  depends: converge_exe)
