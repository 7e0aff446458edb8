# Tests: one file per feature, grouped in meson suites (unit, integration,
# accuracy, stress, fuzz, browser). Exit code 77 is a reported skip.
# Each section below belongs to one area; add a test inside its section.
test_inc = include_directories('.')
# The scenes the tests render: the project's own copies (scenes/, each with
# its licence and source note).
scenes_dir = meson.project_source_root() / 'scenes'
test_env = environment()
test_env.set('CV_SCENES', scenes_dir)
test_env.set('CV_TEST_DATA', meson.current_source_dir() / 'data')
test_env.set('CV_CONVERGE', converge_exe.full_path())
test_env.set('CV_BUILD_DIR', meson.project_build_root())
test_env.set('UBSAN_OPTIONS', 'print_stacktrace=1:halt_on_error=1')
test_env.set('ASAN_OPTIONS', 'detect_leaks=1:abort_on_error=0')

# Small scenes built in code (spheres, planes) for the renderer tests.
fixtures_lib = static_library('cv_test_fixtures', 'scene_fixtures.c', 'test_util.c',
  'wire_equal.c',
  include_directories: test_inc, dependencies: [render_dep])
fixtures_dep = declare_dependency(link_with: fixtures_lib)

# The nine reference scenes and their high-spp references
# (reference_scenes.h): the accuracy tests and bench/bench_denoise.c share
# them, so the dependency is declared here, before bench/ is read.
reference_scenes_lib = static_library('cv_reference_scenes', 'reference_scenes.c', 'true_error.c',
  dependencies: [render_dep, image_dep])
reference_scenes_dep = declare_dependency(link_with: reference_scenes_lib,
  include_directories: include_directories('.'), dependencies: [render_dep, image_dep])

# C unit tests: [name, suite, extra dependencies, timeout seconds]
c_tests = []

# --- moments and errors (proto/) ---
c_tests += [['test_moments', 'unit', [], 30]]
# Numerical stability at 1e9 samples and property tests of the merge.
c_tests += [['test_moments_stress', 'stress', [], 60]]
c_tests += [['test_crc32c', 'unit', [], 30]]
c_tests += [['test_array', 'unit', [], 30]]
c_tests += [['test_auth', 'unit', [auth_dep], 60]]
c_tests += [['test_wire', 'unit', [], 60]]
# Random valid messages and pixel buffers round-trip (fixed seed).
c_tests += [['test_wire_props', 'unit', [], 60]]
c_tests += [['test_frame_client', 'unit', [auth_dep], 30]]
c_tests += [['test_tar', 'unit', [], 60]]
c_tests += [['test_tar_write', 'unit', [tar_write_dep], 30]]
c_tests += [['test_scene_upload', 'unit', [scene_upload_dep, worker_process_inc_dep, jansson_dep], 120]]
c_tests += [['test_merge', 'unit', [merge_dep], 120]]
c_tests += [['test_farm_flow', 'unit', [farm_dep], 120]]
c_tests += [['test_worker_server', 'unit', [farm_dep], 120]]
# NaN and Inf samples counted through the farm, never merged.
c_tests += [['test_rejected', 'unit', [farm_dep], 30]]
c_tests += [['test_job_spec', 'unit', [farm_dep], 30]]
c_tests += [['test_scheduler', 'unit', [scheduler_dep], 120]]
c_tests += [['test_store', 'unit', [store_dep], 60]]

# --- the worker program (worker/inflight.c: how many units it holds) ---
c_tests += [['test_inflight', 'unit', [inflight_dep], 30]]

# --- renderer core (worker/render/: integrator, BSDF, lights; worker/scene/: environment) ---
c_tests += [['test_bsdf', 'unit', [], 60]]
c_tests += [['test_determinism', 'unit', [], 60]]
c_tests += [['test_rays', 'unit', [], 60]]
c_tests += [['test_furnace', 'accuracy', [], 120]]
c_tests += [['test_analytic', 'accuracy', [], 120]]
c_tests += [['test_strategies', 'accuracy', [], 240]]

# --- OBJ/MTL and textures (worker/scene/scene_obj.c, worker/scene/texture.c) ---
c_tests += [['test_obj_loader', 'unit', [], 30]]
c_tests += [['test_textures', 'unit', [png_dep, jpeg_dep], 30]]

# --- glTF (worker/scene/scene_gltf.c) ---
c_tests += [['test_gltf_loader', 'unit', [], 60]]
c_tests += [['test_scene_confine', 'unit', [], 60]]
c_tests += [['test_obj_gltf_pair', 'accuracy', [], 120]]
# (glTF tests go here)

# --- denoisers (daemon/analysis/cv_denoise.h): tests that every denoiser must pass ---
c_tests += [['test_denoise', 'unit', [], 60]]
# (denoiser tests go here)

# --- error estimator (daemon/analysis/: ncx2, mixture, estimate) ---
c_tests += [['test_ncx2', 'unit', [], 60]]
c_tests += [['test_estimate', 'unit', [], 120]]
# Fireflies of 1e8 and 1e12 through moments, every denoiser and the estimator.
c_tests += [['test_fireflies', 'stress', [], 60]]
# Which zero variances the analysis trusts (daemon/analysis/variance_trust.h).
c_tests += [['test_variance_trust', 'unit', [], 60]]
# 1x1, 1x10000, 10000x1 films through every denoiser and the estimator.
c_tests += [['test_image_sizes', 'stress', [], 60]]
c_tests += [['test_goal', 'unit', [], 30]]
c_tests += [['test_pass_loop', 'unit', [], 120]]
# The estimator's accuracy criteria (issue 4) are not met yet: these run in
# suite estimator-accuracy, which scripts/test.sh leaves out until they pass
# (scripts/test-estimator-accuracy.sh runs them). Their CI-sized forms
# (--ci, suite accuracy-ci) are below the loop.
c_tests += [['test_estimate_accuracy', 'estimator-accuracy', [reference_scenes_dep], 1500]]
c_tests += [['test_stopping', 'estimator-accuracy', [reference_scenes_dep], 3000]]
# A room lit through a gap: zero variances that are not exact (issue 13), in
# the default run, against its committed reference.
c_tests += [['test_gap_room', 'stress', [reference_scenes_dep], 300]]

# --- image files (image/) ---
c_tests += [['test_exr_file', 'unit', [], 30]]
c_tests += [['test_hdr_file', 'unit', [], 30]]
# Writes a known-values EXR in the renderer's layout for test_exr_readers.sh.
exr_fixture_exe = executable('exr_fixture', 'exr_fixture.c', dependencies: [image_dep])
test_env.set('CV_EXR_FIXTURE', exr_fixture_exe.full_path())

c_test_exes = {}
foreach t : c_tests
  exe = executable(t[0], t[0] + '.c', include_directories: test_inc,
    dependencies: [render_dep, image_dep, denoise_dep, ncx2_dep, estimate_dep, fixtures_dep] + t[2])
  test(t[0], exe, suite: t[1], env: test_env, timeout: t[3],
    workdir: meson.current_build_dir())
  c_test_exes += {t[0]: exe}
endforeach

# The CI-sized forms of the two estimator-accuracy tests (issue 14): four
# scenes, fewer seeds, bounds measured with margin (each file says what
# and when), never rendering a reference. scripts/test.sh runs suite
# accuracy-ci in the release build only, on its own after the other
# suites (about 5 minutes with the machine shared, load 6); they skip in a
# sanitizer build.
test('test_estimate_accuracy_ci', c_test_exes['test_estimate_accuracy'], args: ['--ci'],
  suite: 'accuracy-ci', env: test_env, timeout: 600, workdir: meson.current_build_dir())
test('test_stopping_ci', c_test_exes['test_stopping'], args: ['--ci'],
  suite: 'accuracy-ci', env: test_env, timeout: 1200, workdir: meson.current_build_dir())

# The layering as a check (tests/check_includes.py): no file includes across
# a boundary it must not cross; and the check itself finds planted ones.
python3 = find_program('python3')
test('check_includes', python3, args: [files('check_includes.py'), meson.project_source_root()],
  suite: 'unit', timeout: 60)
test('check_includes_self_test', python3, args: [files('check_includes.py'), '--self-test'],
  suite: 'unit', timeout: 60)

# Shell tests (the CLI and external readers): [name, suite, timeout seconds]
sh_tests = []
# --- CLI and external readers ---
sh_tests += [['test_cli_errors', 'integration', 120]]
sh_tests += [['test_exr_readers', 'integration', 60]]
sh_tests += [['test_cli_denoise', 'integration', 120]]
# 1x1, 1x10000, 10000x1 through render, denoise, estimate; 8192x8192 refused.
sh_tests += [['test_cli_sizes', 'stress', 300]]
# --- the farm: converged and converge-worker processes on loopback ---
sh_tests += [['test_farm', 'integration', 600]]
sh_tests += [['test_http', 'integration', 300]]
# --- hostile scenes and a crashing renderer (tests/data/hostile) ---
sh_tests += [['test_hostile', 'integration', 600]]
# (shell tests go here)

foreach t : sh_tests
  test(t[0], find_program(t[0] + '.sh'), suite: t[1], env: test_env, timeout: t[2],
    workdir: meson.current_build_dir())
endforeach

# Python tests (standard library only): [name, suite, timeout seconds]
py_tests = []
# --- the farm: converged on loopback ---
py_tests += [['test_http_limits', 'integration', 120]]
# NaN and Inf from a real worker (its test hook): counted, never merged.
py_tests += [['test_worker_nonfinite', 'integration', 120]]
# --- benchmarks: a smoke run of bench/time_vs_error (built by bench/,
# found through CV_BUILD_DIR) ---
py_tests += [['test_bench_time_vs_error', 'integration', 120]]

foreach t : py_tests
  test(t[0], python3, args: [files(t[0] + '.py')], suite: t[1], env: test_env, timeout: t[2],
    workdir: meson.current_build_dir())
endforeach

# The synthetic-noise accuracy half of test_estimate (see above).
test('test_estimate_gaussian', executable('test_estimate_gaussian', 'test_estimate.c',
    include_directories: test_inc, dependencies: [denoise_dep, estimate_dep]),
  args: ['--accuracy'], suite: 'estimator-accuracy', env: test_env, timeout: 120)

# libFuzzer targets (-Dfuzzers=true, clang): suite fuzz, each run for a
# bounded time (CV_FUZZ_SECONDS, default 60) on a copy of its kept corpus
# in tests/data/fuzz/<name>. scripts/test.sh builds them in build-fuzz/.
if get_option('fuzzers')
  fuzz_seconds = run_command('sh', '-c', 'echo ${CV_FUZZ_SECONDS:-60}', check: true).stdout().strip()
  fuzz_targets = [['fuzz_wire', 'wire', [proto_dep]], ['fuzz_tar', 'tar', [proto_dep]],
    ['fuzz_job_spec', 'job_spec', [farm_dep]], ['fuzz_config', 'config', [farm_dep]]]
  fuzz_exes = []
  foreach f : fuzz_targets
    exe = executable(f[0], f[0] + '.c', include_directories: test_inc, dependencies: f[2],
      c_args: ['-fsanitize=fuzzer'], link_args: ['-fsanitize=fuzzer'])
    test(f[0], find_program('run_fuzzer.sh'),
      args: [exe, meson.current_source_dir() / 'data' / 'fuzz' / f[1], fuzz_seconds],
      suite: 'fuzz', timeout: fuzz_seconds.to_int() + 120)
    fuzz_exes += exe
  endforeach
  # `ninja fuzzers` builds only these (scripts/build.sh), not the whole tree.
  alias_target('fuzzers', fuzz_exes)
endif
