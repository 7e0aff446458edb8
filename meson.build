project('converge', 'c',
  version: '0.1.0',
  license: 'Apache-2.0',
  meson_version: '>= 1.0.0',
  default_options: ['c_std=c17', 'warning_level=2', 'werror=true',
                    'buildtype=release', 'b_ndebug=if-release',
                    # Cross-file inlining of the shading code into the path loop: ~7% faster.
                    'b_lto=true'])

cc = meson.get_compiler('c')
# Math functions never report through errno here, so let sqrtf inline.
add_project_arguments('-D_GNU_SOURCE', '-fno-math-errno', language: 'c')
# A fuzzing build (clang) instruments every library for coverage; only the
# fuzz targets link libFuzzer's main (tests/meson.build).
if get_option('fuzzers')
  add_project_arguments('-fsanitize=fuzzer-no-link', language: 'c')
endif

m_dep = cc.find_library('m')
threads_dep = dependency('threads')

# libembree-dev ships a CMake config but no pkg-config file; the library and
# header are enough for the C API.
embree_dep = cc.find_library('embree3', has_headers: ['embree3/rtcore.h'])
# Only the C API of OpenEXR (OpenEXRCore): the C++ layers are not linked.
openexr_cflags = dependency('OpenEXR').partial_dependency(compile_args: true, includes: true)
openexr_core_dep = declare_dependency(
  dependencies: [openexr_cflags, cc.find_library('OpenEXRCore-3_1')])
jansson_dep = dependency('jansson')
png_dep = dependency('libpng')
jpeg_dep = dependency('libjpeg')
microhttpd_dep = dependency('libmicrohttpd')
sqlite_dep = dependency('sqlite3')
sodium_dep = dependency('libsodium')

subdir('proto')
subdir('image')
subdir('worker')
subdir('daemon')
subdir('cli')
subdir('tests')
subdir('bench')
