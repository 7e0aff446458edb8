# proto: what daemon and worker share; no I/O policy here.
proto_inc = include_directories('.')
proto_lib = static_library('cv_proto', 'error.c', 'moments.c', 'film.c',
  'crc32c.c', 'files.c', 'array.c', 'wire_frame.c', 'wire_messages.c', 'wire_pixels.c', 'tar.c',
  include_directories: proto_inc, dependencies: [m_dep])
proto_dep = declare_dependency(link_with: proto_lib, include_directories: proto_inc,
  dependencies: [m_dep])
auth_lib = static_library('cv_auth', 'auth.c', include_directories: proto_inc, dependencies: [sodium_dep])
auth_dep = declare_dependency(link_with: [auth_lib, proto_lib], include_directories: proto_inc, dependencies: [sodium_dep])
