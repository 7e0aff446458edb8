/* obj_internal.h: the OBJ loader's shared state and helpers, internal to
 * scene_obj.c (utilities, the OBJ parser, mesh building, the entry point),
 * scene_mtl.c (MTL libraries, MTL -> cv_material, material textures) and
 * scene_ecs.c (Embree's .ecs sidecar: camera and point lights).
 *
 * Every string a helper returns as "new" is the caller's to free; tokens
 * are borrowed pointers into the line buffer they were cut from. */
#ifndef CV_OBJ_INTERNAL_H
#define CV_OBJ_INTERNAL_H

#include "scene.h"

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#define OBJ_MAX_LINE (64u << 20) /* one logical line, continuations included */
#define OBJ_MAX_PATH 4096u

/* Reads logical lines: CR stripped, a trailing backslash joins the next line,
 * '#' starts a comment, and lines are bounded by OBJ_MAX_LINE. */
typedef struct cv__obj_reader {
  FILE *f;
  const char *path;
  cv_error *err;
  char *buf;
  size_t cap;
  int line;      /* line number where the current logical line starts */
  int next_line; /* physical line number of the next line */
} cv__obj_reader;

/* String -> index table (open addressing), names in order of addition. */
typedef struct cv__obj_names {
  char **names;
  size_t count, cap;
  uint32_t *slots; /* index + 1, 0 = empty */
  size_t nslots;
} cv__obj_names;

/* --- loader state -------------------------------------------------------- */

typedef struct cv__mtl_tex {
  char *path; /* resolved, NULL = none */
  float uv[6];
  float bm;
  int line;
} cv__mtl_tex;

typedef struct cv__mtl_entry {
  const char *file; /* borrowed from cv__obj_loader.mtl_files */
  int line;
  cv_vec3 kd, ks, ke;
  int has_kd, has_ks, has_ke;
  float ns, ni;
  int illum; /* -1 = not given */
  cv__mtl_tex map_kd, map_ke, norm;
} cv__mtl_entry;

/* One face corner: indices into v, vt, vn (0-based, -1 = none). */
typedef struct cv__obj_corner {
  int32_t v, vt, vn;
} cv__obj_corner;

typedef struct cv__obj_tri {
  cv__obj_corner c[3];
  uint32_t slot; /* index into cv__obj_loader.used */
} cv__obj_tri;

typedef struct cv__obj_tex_entry {
  char *path;
  int srgb;
  int32_t index;
} cv__obj_tex_entry;

typedef struct cv__obj_loader {
  cv_scene *s;
  const char *path;
  cv_error *err;
  char *dir;
  float *v, *vt, *vn;
  size_t nv, nvt, nvn, cap_v, cap_vt, cap_vn;
  cv__obj_tri *tris;
  size_t ntri, cap_tri;
  cv__obj_corner *poly;
  size_t cap_poly;
  cv__obj_names used; /* usemtl names in order of first use; "" = none */
  int *used_line;     /* line of first use, for warnings */
  size_t cap_used_line;
  uint32_t cur_slot;
  int64_t max_ref[3]; /* largest positive index seen for v, vt, vn (1-based) */
  int max_ref_line[3];
  cv__obj_names mtl_names;
  cv__mtl_entry *mtls;
  size_t n_mtls, cap_mtls; /* n_mtls: initialised entries */
  char **mtl_files;
  size_t n_mtl_files;
  cv__obj_tex_entry *texs;
  size_t ntex, cap_tex;
} cv__obj_loader;

/* --- helpers (scene_obj.c) ----------------------------------------------- */

/* Makes room for `need` elements of `elem` bytes in *ptr (need <= max);
 * 0, CV_ELIMIT or CV_ENOMEM. */
int cv__obj_grow(void **ptr, size_t *cap, size_t need, size_t elem, size_t max);
/* A new copy of s, NULL when out of memory. */
char *cv__obj_dup_string(const char *s);
/* dir + "/" + name, or name alone when it is absolute or dir is empty.
 * New string, NULL if too long or out of memory. */
char *cv__obj_join_path(const char *dir, const char *name);
/* The folder part of path ("" when there is none). New string. */
char *cv__obj_dir_of(const char *path);
/* Blank within a line (not newline). */
int cv__obj_is_space(char c);
/* p moved past blanks (borrowed). */
char *cv__obj_skip_space(char *p);
/* Cuts the next whitespace-delimited token out of *p; NULL at end of line. */
char *cv__obj_next_token(char **p);
/* The rest of the line, trimmed (in place). */
char *cv__obj_rest_of_line(char *p);
/* 1 = a line is in r->buf, 0 = end of file, negative = error (err filled). */
int cv__obj_read_line(cv__obj_reader *r);
/* Opens path for reading into r (path and err are borrowed); 0 or -errno
 * (-EISDIR: not a regular file, -EFBIG: over CV_SCENE_MAX_FILE_BYTES). The
 * caller closes *out and frees r->buf. */
int cv__obj_open_reader(cv__obj_reader *r, const char *path, cv_error *err, FILE **out);
/* Parses one finite float token; 0, or an error naming `what`. */
int cv__obj_parse_float(const char *tok, float *out, const char *path, int line, const char *what,
                        cv_error *err);
/* 1 when the whole of tok is a number. */
int cv__obj_is_number(const char *tok);
/* Index of s in t, added (copied) if new (at most max names); CV_ELIMIT or
 * CV_ENOMEM on failure. */
int64_t cv__obj_names_intern(cv__obj_names *t, const char *s, size_t max);

/* --- materials (scene_mtl.c) --------------------------------------------- */

/* Frees e's texture paths. */
void cv__mtl_entry_free(cv__mtl_entry *e);
/* "mtllib a.mtl [b.mtl ...]" at OBJ line `line` (rest of the line in p):
 * parses each library not read yet into L->mtls. */
int cv__mtl_parse_mtllib(cv__obj_loader *L, char *p, int line);
/* MTL entry e (NULL = none: the default material) -> m, loading the textures
 * it names into the scene. */
int cv__mtl_make_material(cv__obj_loader *L, const char *name, const cv__mtl_entry *e,
                          cv_material *m);

/* --- .ecs sidecar (scene_ecs.c) ------------------------------------------ */

/* Reads the .ecs beside obj_path, if there is one, into s's camera and
 * lights; a missing file is not an error. */
int cv__ecs_load(cv_scene *s, const char *obj_path, cv_error *err);

#endif
