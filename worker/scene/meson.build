# worker/scene: the scene description and its loaders (built-in scenes,
# OBJ/MTL with Embree's .ecs sidecar, glTF 2.0 and .glb, PNG/JPEG textures,
# environments). Reads files, never traces a ray: it may include proto/ and
# image/ only (tests/check_includes.py).
scene_inc = include_directories('.')
scene_lib = static_library('cv_scene',
  'scene.c', 'scene_builtin.c', 'scene_obj.c', 'scene_mtl.c', 'scene_ecs.c',
  'scene_gltf.c', 'gltf_json.c', 'gltf_data.c', 'gltf_material.c', 'texture.c',
  'environment.c',
  include_directories: scene_inc,
  dependencies: [proto_dep, image_dep, jansson_dep, png_dep, jpeg_dep, m_dep])
scene_dep = declare_dependency(link_with: scene_lib, include_directories: scene_inc,
  dependencies: [proto_dep, image_dep, m_dep])
