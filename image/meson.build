# image: EXR and HDR files (OpenEXRCore C API; no C++ OpenEXR), PNG previews.
image_inc = include_directories('.')
image_lib = static_library('cv_image', 'image.c', 'film_image.c', 'exr_file.c', 'hdr_file.c',
  'png_file.c',
  include_directories: image_inc, dependencies: [proto_dep, openexr_core_dep, png_dep, m_dep])
image_dep = declare_dependency(link_with: image_lib, include_directories: image_inc,
  dependencies: [proto_dep, openexr_core_dep, png_dep])
