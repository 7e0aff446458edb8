# proto: what daemon and worker share; no I/O policy here (frame_client.c is
# the blocking client the tests and benchmarks play a worker with).
proto_inc = include_directories('.')
proto_lib = static_library('cv_proto', 'error.c', 'moments.c', 'film.c',
  'crc32c.c', 'files.c', 'array.c', 'wire_frame.c', 'wire_messages.c', 'wire_pixels.c', 'tar.c',
  'frame_client.c',
  include_directories: proto_inc, dependencies: [m_dep])
proto_dep = declare_dependency(link_with: proto_lib, include_directories: proto_inc,
  dependencies: [m_dep])
# frame_handshake.c: the frame client's handshake, which needs the MACs.
auth_lib = static_library('cv_auth', 'auth.c', 'frame_handshake.c', include_directories: proto_inc,
  dependencies: [sodium_dep])
auth_dep = declare_dependency(link_with: [auth_lib, proto_lib], include_directories: proto_inc, dependencies: [sodium_dep])
