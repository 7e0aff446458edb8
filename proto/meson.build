# proto: what daemon and worker share; no I/O policy here.
proto_inc = include_directories('.')
proto_lib = static_library('cv_proto', 'error.c', 'moments.c', 'film.c',
  include_directories: proto_inc, dependencies: [m_dep])
proto_dep = declare_dependency(link_with: proto_lib, include_directories: proto_inc,
  dependencies: [m_dep])
