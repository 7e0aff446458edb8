/* cv_scene_upload.h: scenes uploaded to the coordinator (POST /api/scenes):
 * a .glb, or a tar of an OBJ folder (.obj, .mtl, textures, an optional
 * Embree .ecs) or of a glTF folder (.gltf, .bin, textures). An upload is
 * checked whole before anything is kept: the archive by cv_tar_extract's
 * rules, its scene file by cv_tar_scene_entry's, and the scene by loading
 * it with the renderer, so a broken scene is refused with the loader's
 * message. A scene is kept by the SHA-256 of its bytes, the address the
 * workers fetch it by:
 *
 *   SCENES/<hex>/scene.glb   or   SCENES/<hex>/scene.tar   the uploaded bytes
 *   SCENES/<hex>/files/...   an archive's extracted tree (the coordinator's own)
 *   SCENES/<hex>/scene.info  the scene's counts, for a repeated upload
 *
 * SCENES/<hex>/ appears whole or not at all: it is built in a fresh
 * SCENES/.upload-XXXXXX folder, synced and renamed into place, and the
 * temporary folder is removed on any failure. */
#ifndef CV_SCENE_UPLOAD_H
#define CV_SCENE_UPLOAD_H

#include "cv_error.h"
#include "cv_render.h"
#include "cv_wire.h"

#include <stddef.h>
#include <stdint.h>

#define CV_SCENE_UPLOAD_PATH_MAX 4096

/* A stored scene. Paths are new copies in the struct (nothing to free). */
typedef struct cv_scene_upload_result {
  unsigned char hash[CV_WIRE_HASH_BYTES]; /* SHA-256 of the uploaded bytes */
  char hex[2 * CV_WIRE_HASH_BYTES + 1];   /* the same, 64 lowercase hex digits */
  uint64_t bytes;
  char blob_path[CV_SCENE_UPLOAD_PATH_MAX]; /* SCENES/<hex>/scene.glb or scene.tar */
  char main_path[CV_SCENE_UPLOAD_PATH_MAX]; /* the file to load: the .glb, or files/PATH */
  char entry[CV_WIRE_ENTRY_MAX + 1];        /* the wire entry: "scene.glb" or "scene.tar/PATH" */
  int existed;                              /* stored before: nothing was written */
  cv_scene_info info;                       /* triangles, meshes, lights, bounds */
} cv_scene_upload_result;

/* Checks and stores one uploaded scene of len bytes (data borrowed) under
 * scenes_dir (borrowed; created, mode 0700, if missing). kind is "glb"
 * (Content-Type model/gltf-binary) or "tar" (application/x-tar). A scene
 * stored already (the same bytes) gives the same result with existed = 1
 * and nothing rewritten. Returns 0 with *out filled; CV_ELIMIT for an
 * upload over max_bytes (or CV_WIRE_MAX_SCENE) or an archive over its
 * limits; CV_EINVAL for an unknown kind, an empty upload, or the same
 * bytes stored as the other kind; the archive's refusal (CV_EPARSE,
 * CV_EUNSUPPORTED, CV_ENOTFOUND for no scene file, CV_EINVAL for several);
 * the loader's code and message for a scene that does not load (err's
 * source names the file inside the upload, never the temporary folder);
 * CV_EIO / CV_ENOMEM with err. Blocks for as long as the load takes. */
int cv_scene_upload_store(const char *scenes_dir, const void *data, size_t len, const char *kind,
                          uint64_t max_bytes, cv_scene_upload_result *out, cv_error *err);

#endif
