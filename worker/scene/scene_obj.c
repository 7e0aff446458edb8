/* scene_obj.c: the Wavefront OBJ parser and mesh building, the loader's
 * shared text helpers, and cv__load_obj. Materials (MTL) live in
 * scene_mtl.c, Embree's .ecs sidecar in scene_ecs.c.
 *
 * Choices (also in the test data's expectations):
 * - One cv_mesh per material used; groups and objects are ignored (OBJ has no
 *   transforms, so nothing is lost). Vertices are deduplicated per mesh on
 *   their (v, vt, vn) index triple.
 * - Normals: a mesh whose corners all carry a vn keeps them; a mesh where only
 *   some do gets none (the renderer's geometric normal); a mesh with no vn at
 *   all gets generated smooth normals, angle-weighted, not smoothed across
 *   edges sharper than 60 degrees, and dropped again when they come out flat
 *   (every corner equals its face normal: Cornell boxes stay exact).
 * - uv.y = 1 - vt.v (scene.h's glTF convention).
 * - A usemtl name no library defines is a warning on stderr and gets the
 *   default material.
 * - Positive indices may point forward (checked when the file ends);
 *   relative (negative) indices are resolved at their line. */
#include "obj_internal.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define CREASE_COS 0.5f /* cos 60 degrees */

/* --- small utilities ----------------------------------------------------- */

/* Makes room for `need` elements of `elem` bytes (need <= max). */
int cv__obj_grow(void **ptr, size_t *cap, size_t need, size_t elem, size_t max) {
  if (need <= *cap) return 0;
  if (need > max) return CV_ELIMIT;
  size_t n = *cap ? *cap : 256;
  while (n < need) n *= 2;
  if (n > max) n = max;
  void *p = realloc(*ptr, n * elem);
  if (!p) return CV_ENOMEM;
  *ptr = p;
  *cap = n;
  return 0;
}

char *cv__obj_dup_string(const char *s) {
  size_t n = strlen(s) + 1;
  char *d = malloc(n);
  if (d) memcpy(d, s, n);
  return d;
}

/* dir + "/" + name, or name alone when it is absolute or dir is empty.
 * New string, NULL if too long or out of memory. */
char *cv__obj_join_path(const char *dir, const char *name) {
  size_t dl = (name[0] == '/' || !dir[0]) ? 0 : strlen(dir), nl = strlen(name);
  if (dl + nl + 2 > OBJ_MAX_PATH) return NULL;
  char *p = malloc(dl + nl + 2);
  if (!p) return NULL;
  if (dl) {
    memcpy(p, dir, dl);
    p[dl] = '/';
    memcpy(p + dl + 1, name, nl + 1);
  } else {
    memcpy(p, name, nl + 1);
  }
  return p;
}

/* The folder part of path ("" when there is none). New string. */
char *cv__obj_dir_of(const char *path) {
  const char *slash = strrchr(path, '/');
  size_t n = slash ? (size_t)(slash - path) : 0;
  if (slash && n == 0) n = 1; /* "/x.obj" */
  char *d = malloc(n + 1);
  if (!d) return NULL;
  memcpy(d, path, n);
  d[n] = 0;
  return d;
}

int cv__obj_is_space(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

char *cv__obj_skip_space(char *p) {
  while (cv__obj_is_space(*p)) p++;
  return p;
}

/* Cuts the next whitespace-delimited token out of *p; NULL at end of line. */
char *cv__obj_next_token(char **p) {
  char *s = cv__obj_skip_space(*p);
  if (!*s) return NULL;
  char *e = s;
  while (*e && !cv__obj_is_space(*e)) e++;
  if (*e) *e++ = 0;
  *p = e;
  return s;
}

/* The rest of the line, trimmed. */
char *cv__obj_rest_of_line(char *p) {
  p = cv__obj_skip_space(p);
  size_t n = strlen(p);
  while (n && cv__obj_is_space(p[n - 1])) p[--n] = 0;
  return p;
}

static uint32_t hash_words(const uint32_t *w, int n) {
  uint64_t h = 0x9e3779b97f4a7c15ull;
  for (int i = 0; i < n; i++) {
    h ^= w[i];
    h *= 0xff51afd7ed558ccdull;
    h ^= h >> 32;
  }
  return (uint32_t)h;
}

static uint32_t hash_string(const char *s) {
  uint32_t h = 2166136261u; /* FNV-1a */
  for (; *s; s++) h = (h ^ (uint8_t)*s) * 16777619u;
  return h;
}

/* --- line reader --------------------------------------------------------- */

/* 1 = a line is in r->buf, 0 = end of file, negative = error (err filled). */
int cv__obj_read_line(cv__obj_reader *r) {
  size_t len = 0;
  int c = 0, got = 0;
  r->line = r->next_line;
  for (;;) {
    c = getc_unlocked(r->f);
    if (c == EOF) break;
    got = 1;
    if (c == '\n') {
      r->next_line++;
      if (len && r->buf[len - 1] == '\\') { /* continuation */
        r->buf[len - 1] = ' ';
        continue;
      }
      break;
    }
    if (c == '\r') continue;
    if (c == 0)
      return cv_error_set(r->err, CV_EPARSE, r->path, r->next_line,
                          "NUL byte in the file: this is not a text file");
    if (len + 2 > r->cap) {
      if (r->cap >= OBJ_MAX_LINE)
        return cv_error_set(r->err, CV_ELIMIT, r->path, r->line, "line longer than %u bytes",
                            OBJ_MAX_LINE);
      size_t n = r->cap ? r->cap * 2 : 4096;
      char *b = realloc(r->buf, n);
      if (!b) return cv_error_set(r->err, CV_ENOMEM, r->path, r->line, "out of memory");
      r->buf = b;
      r->cap = n;
    }
    r->buf[len++] = (char)c;
  }
  if (ferror(r->f))
    return cv_error_set(r->err, CV_EIO, r->path, r->line, "read error: %s", strerror(errno));
  if (!got) return 0;
  if (!r->buf) { /* an empty last line */
    r->buf = malloc(1);
    if (!r->buf) return cv_error_set(r->err, CV_ENOMEM, r->path, r->line, "out of memory");
    r->cap = 1;
  }
  r->buf[len] = 0;
  char *hash = strchr(r->buf, '#');
  if (hash) *hash = 0;
  return 1;
}

int cv__obj_open_reader(cv__obj_reader *r, const char *path, cv_error *err, FILE **out) {
  memset(r, 0, sizeof *r);
  r->path = path;
  r->err = err;
  r->next_line = 1;
  FILE *f = fopen(path, "rb");
  if (!f) return -errno;
  struct stat st;
  if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) {
    fclose(f);
    return -EISDIR;
  }
  if ((unsigned long long)st.st_size > CV_SCENE_MAX_FILE_BYTES) {
    fclose(f);
    return -EFBIG;
  }
  r->f = f;
  *out = f;
  return 0;
}

/* --- numbers ------------------------------------------------------------- */

/* Parses one finite float token; 0, or an error naming `what`. */
int cv__obj_parse_float(const char *tok, float *out, const char *path, int line, const char *what,
                        cv_error *err) {
  if (!tok) return cv_error_set(err, CV_EPARSE, path, line, "%s: missing number", what);
  char *end;
  errno = 0;
  double d = strtod(tok, &end);
  if (end == tok || *end)
    return cv_error_set(err, CV_EPARSE, path, line, "%s: '%s' is not a number", what, tok);
  float f = (float)d;
  if (!isfinite(f))
    return cv_error_set(err, CV_EPARSE, path, line, "%s: %s is not a finite number", what, tok);
  *out = f;
  return 0;
}

int cv__obj_is_number(const char *tok) {
  if (!tok) return 0;
  char *end;
  (void)strtod(tok, &end);
  return end != tok && !*end;
}

/* --- string -> index table ----------------------------------------------- */

static int64_t names_find(const cv__obj_names *t, const char *s) {
  if (!t->nslots) return -1;
  size_t mask = t->nslots - 1;
  for (size_t i = hash_string(s) & mask;; i = (i + 1) & mask) {
    uint32_t v = t->slots[i];
    if (!v) return -1;
    if (strcmp(t->names[v - 1], s) == 0) return v - 1;
  }
}

/* Index of s, added if new (at most max names). */
int64_t cv__obj_names_intern(cv__obj_names *t, const char *s, size_t max) {
  int64_t found = names_find(t, s);
  if (found >= 0) return found;
  if (t->count >= max) return CV_ELIMIT;
  if ((t->count + 1) * 2 > t->nslots) {
    size_t n = t->nslots ? t->nslots * 2 : 64;
    uint32_t *slots = calloc(n, sizeof *slots);
    if (!slots) return CV_ENOMEM;
    for (size_t k = 0; k < t->count; k++) {
      size_t i = hash_string(t->names[k]) & (n - 1);
      while (slots[i]) i = (i + 1) & (n - 1);
      slots[i] = (uint32_t)k + 1;
    }
    free(t->slots);
    t->slots = slots;
    t->nslots = n;
  }
  if (cv__obj_grow((void **)&t->names, &t->cap, t->count + 1, sizeof *t->names, max))
    return CV_ENOMEM;
  char *d = cv__obj_dup_string(s);
  if (!d) return CV_ENOMEM;
  size_t i = hash_string(s) & (t->nslots - 1);
  while (t->slots[i]) i = (i + 1) & (t->nslots - 1);
  t->slots[i] = (uint32_t)t->count + 1;
  t->names[t->count] = d;
  return (int64_t)t->count++;
}

static void names_free(cv__obj_names *t) {
  for (size_t i = 0; i < t->count; i++) free(t->names[i]);
  free(t->names);
  free(t->slots);
  memset(t, 0, sizeof *t);
}

static void loader_free(cv__obj_loader *L) {
  free(L->dir);
  free(L->v);
  free(L->vt);
  free(L->vn);
  free(L->tris);
  free(L->poly);
  names_free(&L->used);
  free(L->used_line);
  for (size_t i = 0; i < L->n_mtls; i++) cv__mtl_entry_free(&L->mtls[i]);
  free(L->mtls);
  names_free(&L->mtl_names);
  for (size_t i = 0; i < L->n_mtl_files; i++) free(L->mtl_files[i]);
  free(L->mtl_files);
  for (size_t i = 0; i < L->ntex; i++) free(L->texs[i].path);
  free(L->texs);
}

/* --- OBJ statements ------------------------------------------------------ */

static int parse_vertex_line(cv__obj_loader *L, char *p, int line, int kind) {
  static const char *const kw[3] = {"v", "vt", "vn"};
  static const int need[3] = {3, 1, 3};
  static const int keep[3] = {3, 2, 3};
  float **arr = kind == 0 ? &L->v : kind == 1 ? &L->vt : &L->vn;
  size_t *n = kind == 0 ? &L->nv : kind == 1 ? &L->nvt : &L->nvn;
  size_t *cap = kind == 0 ? &L->cap_v : kind == 1 ? &L->cap_vt : &L->cap_vn;
  if (*n >= CV_SCENE_MAX_VERTICES)
    return cv_error_set(L->err, CV_ELIMIT, L->path, line, "more than %u '%s' entries",
                        CV_SCENE_MAX_VERTICES, kw[kind]);
  size_t want = (*n + 1) * (size_t)keep[kind];
  if (cv__obj_grow((void **)arr, cap, want, sizeof(float), (size_t)CV_SCENE_MAX_VERTICES * 3))
    return cv_error_set(L->err, CV_ENOMEM, L->path, line, "out of memory");
  float vals[3] = {0, 0, 0};
  for (int i = 0; i < keep[kind]; i++) {
    char *tok = cv__obj_next_token(&p);
    if (!tok && i >= need[kind]) break; /* vt's v defaults to 0 */
    if (!tok)
      return cv_error_set(L->err, CV_EPARSE, L->path, line, "%s needs %d coordinates, got %d",
                          kw[kind], need[kind], i);
    int rc = cv__obj_parse_float(tok, &vals[i], L->path, line, kw[kind], L->err);
    if (rc) return rc;
  }
  /* Extra values (v's w or vertex colour, vt's w) are ignored. */
  memcpy(*arr + *n * (size_t)keep[kind], vals, sizeof(float) * (size_t)keep[kind]);
  (*n)++;
  return 0;
}

/* One index of a face corner; kind 0/1/2 = v/vt/vn. */
static int parse_index(cv__obj_loader *L, char **q, int kind, int line, int32_t *out) {
  static const char *const what[3] = {"vertex", "texture coordinate", "normal"};
  size_t count = kind == 0 ? L->nv : kind == 1 ? L->nvt : L->nvn;
  char *s = *q, *end;
  if (!((*s >= '0' && *s <= '9') || ((*s == '-' || *s == '+') && s[1] >= '0' && s[1] <= '9')))
    return cv_error_set(L->err, CV_EPARSE, L->path, line, "face: expected a %s index, found '%s'",
                        what[kind], s);
  errno = 0;
  long long idx = strtoll(s, &end, 10);
  *q = end;
  if (errno == ERANGE || idx > (long long)CV_SCENE_MAX_VERTICES ||
      idx < -(long long)CV_SCENE_MAX_VERTICES)
    return cv_error_set(L->err, CV_EPARSE, L->path, line, "face: %s index %.*s is out of range",
                        what[kind], (int)(end - s), s);
  if (idx == 0)
    return cv_error_set(L->err, CV_EPARSE, L->path, line,
                        "face: %s index 0 is invalid (OBJ indices start at 1)", what[kind]);
  if (idx < 0) {
    if ((long long)count + idx < 0)
      return cv_error_set(L->err, CV_EPARSE, L->path, line,
                          "face: relative %s index %lld is out of range (%zu defined so far)",
                          what[kind], idx, count);
    *out = (int32_t)((long long)count + idx);
  } else {
    if (idx > L->max_ref[kind]) {
      L->max_ref[kind] = idx;
      L->max_ref_line[kind] = line;
    }
    *out = (int32_t)(idx - 1);
  }
  return 0;
}

/* "v", "v/vt", "v//vn" or "v/vt/vn". */
static int parse_corner(cv__obj_loader *L, char *tok, int line, cv__obj_corner *c) {
  char *q = tok;
  c->vt = c->vn = -1;
  int rc = parse_index(L, &q, 0, line, &c->v);
  if (!rc && *q == '/') {
    q++;
    if (*q != '/') rc = parse_index(L, &q, 1, line, &c->vt);
    if (!rc && *q == '/') {
      q++;
      rc = parse_index(L, &q, 2, line, &c->vn);
    }
  }
  if (!rc && *q)
    rc = cv_error_set(L->err, CV_EPARSE, L->path, line, "face: malformed vertex '%s'", tok);
  return rc;
}

static int parse_face(cv__obj_loader *L, char *p, int line) {
  size_t n = 0;
  char *tok;
  while ((tok = cv__obj_next_token(&p))) {
    if (cv__obj_grow((void **)&L->poly, &L->cap_poly, n + 1, sizeof *L->poly,
                     (size_t)CV_SCENE_MAX_TRIANGLES + 2))
      return cv_error_set(L->err, CV_ELIMIT, L->path, line, "face has too many vertices");
    int rc = parse_corner(L, tok, line, &L->poly[n]);
    if (rc) return rc;
    n++;
  }
  if (n < 3)
    return cv_error_set(L->err, CV_EPARSE, L->path, line,
                        "face has %zu vertices; a face needs at least 3", n);
  if (L->ntri + (n - 2) > CV_SCENE_MAX_TRIANGLES)
    return cv_error_set(L->err, CV_ELIMIT, L->path, line, "more than %u triangles",
                        CV_SCENE_MAX_TRIANGLES);
  if (cv__obj_grow((void **)&L->tris, &L->cap_tri, L->ntri + (n - 2), sizeof *L->tris,
                   CV_SCENE_MAX_TRIANGLES))
    return cv_error_set(L->err, CV_ENOMEM, L->path, line, "out of memory");
  for (size_t i = 1; i + 1 < n; i++) { /* a fan around the first corner */
    cv__obj_tri *t = &L->tris[L->ntri++];
    t->c[0] = L->poly[0];
    t->c[1] = L->poly[i];
    t->c[2] = L->poly[i + 1];
    t->slot = L->cur_slot;
  }
  return 0;
}

static int use_material(cv__obj_loader *L, const char *name, int line) {
  int64_t idx = cv__obj_names_intern(&L->used, name, CV_SCENE_MAX_MATERIALS);
  if (idx == CV_ELIMIT)
    return cv_error_set(L->err, CV_ELIMIT, L->path, line, "more than %u materials",
                        CV_SCENE_MAX_MATERIALS);
  if (idx < 0 || cv__obj_grow((void **)&L->used_line, &L->cap_used_line, L->used.count,
                              sizeof *L->used_line, CV_SCENE_MAX_MATERIALS))
    return cv_error_set(L->err, CV_ENOMEM, L->path, line, "out of memory");
  if ((size_t)idx + 1 == L->used.count) L->used_line[idx] = line;
  L->cur_slot = (uint32_t)idx;
  return 0;
}

static int parse_obj(cv__obj_loader *L) {
  cv__obj_reader r;
  FILE *f = NULL;
  int orc = cv__obj_open_reader(&r, L->path, L->err, &f);
  if (orc) return cv_error_set(L->err, CV_EIO, L->path, 0, "cannot open: %s", strerror(-orc));
  int rc = use_material(L, "", 0); /* faces before any usemtl */
  while (!rc && (rc = cv__obj_read_line(&r)) == 1) {
    rc = 0;
    char *p = r.buf;
    char *kw = cv__obj_next_token(&p);
    if (!kw) continue;
    if (!strcmp(kw, "v"))
      rc = parse_vertex_line(L, p, r.line, 0);
    else if (!strcmp(kw, "vt"))
      rc = parse_vertex_line(L, p, r.line, 1);
    else if (!strcmp(kw, "vn"))
      rc = parse_vertex_line(L, p, r.line, 2);
    else if (!strcmp(kw, "f"))
      rc = parse_face(L, p, r.line);
    else if (!strcmp(kw, "usemtl"))
      rc = use_material(L, cv__obj_rest_of_line(p), r.line);
    else if (!strcmp(kw, "mtllib"))
      rc = cv__mtl_parse_mtllib(L, p, r.line);
    /* o, g, s, l, p, vp, curves and unknown statements: ignored. */
  }
  fclose(f);
  free(r.buf);
  return rc < 0 ? rc : 0;
}

/* --- building meshes ----------------------------------------------------- */

/* Open-addressing set of 5-word keys, each mapped to its insertion order. */
typedef struct key_map {
  uint32_t *slots; /* id + 1, 0 = empty */
  size_t mask;
  uint32_t (*keys)[5];
  uint32_t count;
} key_map;

static int key_map_init(key_map *m, size_t max_keys) {
  size_t n = 16;
  while (n < max_keys * 2) n *= 2;
  m->slots = calloc(n, sizeof *m->slots);
  m->keys = malloc(max_keys * sizeof *m->keys);
  m->mask = n - 1;
  m->count = 0;
  return m->slots && m->keys ? 0 : CV_ENOMEM;
}

static uint32_t key_map_get(key_map *m, const uint32_t key[5]) {
  for (size_t i = hash_words(key, 5) & m->mask;; i = (i + 1) & m->mask) {
    uint32_t s = m->slots[i];
    if (!s) {
      memcpy(m->keys[m->count], key, sizeof m->keys[0]);
      m->slots[i] = ++m->count;
      return m->count - 1;
    }
    if (!memcmp(m->keys[s - 1], key, sizeof m->keys[0])) return s - 1;
  }
}

static void key_map_free(key_map *m) {
  free(m->slots);
  free(m->keys);
  memset(m, 0, sizeof *m);
}

static cv_vec3 position(const cv__obj_loader *L, int32_t i) {
  const float *p = L->v + (size_t)i * 3;
  return v3(p[0], p[1], p[2]);
}

/* Per-corner smooth normals for triangles tri[0..nt) (all without vn):
 * each corner averages, weighted by the corner angle, the faces around its
 * vertex that lie within the crease angle of its own face. Sets *flat when
 * every corner equals its face normal, so the caller can drop them. */
static int smooth_normals(const cv__obj_loader *L, const uint32_t *tri, size_t nt, float *out,
                          int *flat) {
  size_t nc = nt * 3;
  key_map pos = {0};
  cv_vec3 *fn = malloc(nt * sizeof *fn);
  float *angle = malloc(nc * sizeof *angle);
  uint32_t *local = malloc(nc * sizeof *local);
  uint32_t *start = NULL, *adj = NULL;
  int rc = CV_ENOMEM;
  if (!fn || !angle || !local || key_map_init(&pos, nc)) goto done;
  for (size_t t = 0; t < nt; t++) {
    const cv__obj_tri *T = &L->tris[tri[t]];
    cv_vec3 p[3];
    for (int k = 0; k < 3; k++) p[k] = position(L, T->c[k].v);
    cv_vec3 n = v3_cross(v3_sub(p[1], p[0]), v3_sub(p[2], p[0]));
    float len = v3_length(n);
    fn[t] = len > 0 && isfinite(len) ? v3_scale(n, 1.0f / len) : v3s(0);
    for (int k = 0; k < 3; k++) {
      cv_vec3 e1 = v3_sub(p[(k + 1) % 3], p[k]), e2 = v3_sub(p[(k + 2) % 3], p[k]);
      angle[t * 3 + k] = atan2f(v3_length(v3_cross(e1, e2)), v3_dot(e1, e2));
      uint32_t key[5] = {(uint32_t)T->c[k].v, 0, 0, 0, 0};
      local[t * 3 + k] = key_map_get(&pos, key);
    }
  }
  /* Corners grouped by vertex (CSR). */
  start = calloc((size_t)pos.count + 1, sizeof *start);
  adj = malloc(nc * sizeof *adj);
  if (!start || !adj) goto done;
  for (size_t c = 0; c < nc; c++) start[local[c] + 1]++;
  for (uint32_t i = 0; i < pos.count; i++) start[i + 1] += start[i];
  for (size_t c = 0; c < nc; c++) adj[start[local[c]]++] = (uint32_t)c;
  for (uint32_t i = pos.count; i > 0; i--) start[i] = start[i - 1];
  start[0] = 0;
  *flat = 1;
  for (size_t c = 0; c < nc; c++) {
    cv_vec3 own = fn[c / 3], sum = v3s(0);
    int degenerate = v3_is_zero(own);
    for (uint32_t j = start[local[c]]; j < start[local[c] + 1]; j++) {
      cv_vec3 other = fn[adj[j] / 3];
      if (v3_is_zero(other)) continue;
      if (!degenerate && v3_dot(own, other) < CREASE_COS) continue;
      sum = v3_add(sum, v3_scale(other, angle[adj[j]]));
    }
    cv_vec3 n = v3_normalize(sum);
    if (!degenerate && v3_dot(n, own) < 1.0f - 1e-5f) *flat = 0;
    out[c * 3] = n.x;
    out[c * 3 + 1] = n.y;
    out[c * 3 + 2] = n.z;
  }
  rc = 0;
done:
  key_map_free(&pos);
  free(fn);
  free(angle);
  free(local);
  free(start);
  free(adj);
  return rc;
}

static int has_normal(const cv__obj_loader *L, const cv__obj_corner *c) {
  if (c->vn < 0) return 0;
  const float *n = L->vn + (size_t)c->vn * 3;
  return n[0] != 0.0f || n[1] != 0.0f || n[2] != 0.0f;
}

/* Builds the mesh of triangles tri[0..nt) and hands it to the scene. */
static int build_mesh(cv__obj_loader *L, const uint32_t *tri, size_t nt, uint32_t material) {
  size_t nc = nt * 3;
  int all_vn = 1, any_vn = 0, any_vt = 0;
  for (size_t t = 0; t < nt; t++)
    for (int k = 0; k < 3; k++) {
      const cv__obj_corner *c = &L->tris[tri[t]].c[k];
      int hn = has_normal(L, c);
      all_vn &= hn;
      any_vn |= hn;
      any_vt |= c->vt >= 0;
    }
  float *gen = NULL;
  int flat = 0;
  if (!any_vn) {
    gen = malloc(nc * 3 * sizeof *gen);
    if (!gen || smooth_normals(L, tri, nt, gen, &flat)) {
      free(gen);
      return cv_error_set(L->err, CV_ENOMEM, L->path, 0, "out of memory");
    }
    if (flat) {
      free(gen);
      gen = NULL;
    }
  }
  int with_normals = all_vn || gen;

  key_map map = {0};
  cv_mesh m;
  memset(&m, 0, sizeof m);
  m.indices = malloc(nc * sizeof *m.indices);
  if (key_map_init(&map, nc) || !m.indices) goto oom;
  for (size_t c = 0; c < nc; c++) {
    const cv__obj_corner *oc = &L->tris[tri[c / 3]].c[c % 3];
    uint32_t key[5] = {(uint32_t)oc->v, (uint32_t)oc->vt, 0, 0, 0};
    if (gen)
      memcpy(&key[2], gen + c * 3, 3 * sizeof(float));
    else if (all_vn)
      key[2] = (uint32_t)oc->vn;
    m.indices[c] = key_map_get(&map, key);
  }
  if (map.count > CV_SCENE_MAX_VERTICES) {
    free(m.indices);
    key_map_free(&map);
    free(gen);
    return cv_error_set(L->err, CV_ELIMIT, L->path, 0, "a mesh has more than %u vertices",
                        CV_SCENE_MAX_VERTICES);
  }
  m.num_vertices = map.count;
  m.num_triangles = (uint32_t)nt;
  m.material = material;
  m.first_emitter = -1;
  m.positions = malloc((size_t)map.count * 3 * sizeof(float));
  if (with_normals) m.normals = malloc((size_t)map.count * 3 * sizeof(float));
  if (any_vt) m.uvs = malloc((size_t)map.count * 2 * sizeof(float));
  if (!m.positions || (with_normals && !m.normals) || (any_vt && !m.uvs)) goto oom;
  /* Fill each vertex from the first corner that produced it. */
  uint32_t next = 0;
  for (size_t c = 0; c < nc && next < map.count; c++) {
    uint32_t vi = m.indices[c];
    if (vi != next) continue;
    next++;
    const cv__obj_corner *oc = &L->tris[tri[c / 3]].c[c % 3];
    memcpy(m.positions + (size_t)vi * 3, L->v + (size_t)oc->v * 3, 3 * sizeof(float));
    if (gen) {
      memcpy(m.normals + (size_t)vi * 3, gen + c * 3, 3 * sizeof(float));
    } else if (all_vn) {
      const float *n = L->vn + (size_t)oc->vn * 3;
      cv_vec3 u = v3_normalize(v3(n[0], n[1], n[2]));
      m.normals[(size_t)vi * 3] = u.x;
      m.normals[(size_t)vi * 3 + 1] = u.y;
      m.normals[(size_t)vi * 3 + 2] = u.z;
    }
    if (any_vt) {
      const float *uv = oc->vt >= 0 ? L->vt + (size_t)oc->vt * 2 : NULL;
      m.uvs[(size_t)vi * 2] = uv ? uv[0] : 0.0f;
      m.uvs[(size_t)vi * 2 + 1] = uv ? 1.0f - uv[1] : 0.0f;
    }
  }
  key_map_free(&map);
  free(gen);
  int64_t idx = cv__scene_add_mesh(L->s, &m); /* takes the arrays */
  if (idx < 0) return cv_error_set(L->err, (int)idx, L->path, 0, "cannot add a mesh");
  return 0;
oom:
  key_map_free(&map);
  free(gen);
  free(m.indices);
  free(m.positions);
  free(m.normals);
  free(m.uvs);
  return cv_error_set(L->err, CV_ENOMEM, L->path, 0, "out of memory");
}

static int build_scene(cv__obj_loader *L) {
  static const char *const what[3] = {"vertex", "texture coordinate", "normal"};
  size_t counts[3] = {L->nv, L->nvt, L->nvn};
  for (int k = 0; k < 3; k++)
    if (L->max_ref[k] > (int64_t)counts[k])
      return cv_error_set(L->err, CV_EPARSE, L->path, L->max_ref_line[k],
                          "face: %s index %lld is out of range (the file has %zu)", what[k],
                          (long long)L->max_ref[k], counts[k]);
  if (L->ntri == 0)
    return cv_error_set(L->err, CV_EPARSE, L->path, 0, "the file contains no faces");

  /* Triangles grouped by material slot (a counting sort). */
  size_t nslots = L->used.count;
  size_t *first = calloc(nslots + 1, sizeof *first);
  uint32_t *order = malloc(L->ntri * sizeof *order);
  if (!first || !order) {
    free(first);
    free(order);
    return cv_error_set(L->err, CV_ENOMEM, L->path, 0, "out of memory");
  }
  for (size_t t = 0; t < L->ntri; t++) first[L->tris[t].slot + 1]++;
  for (size_t i = 0; i < nslots; i++) first[i + 1] += first[i];
  for (size_t t = 0; t < L->ntri; t++) order[first[L->tris[t].slot]++] = (uint32_t)t;
  for (size_t i = nslots; i > 0; i--) first[i] = first[i - 1];
  first[0] = 0;

  int rc = 0;
  for (size_t slot = 0; slot < nslots && !rc; slot++) {
    size_t nt = first[slot + 1] - first[slot];
    if (!nt) continue;
    const char *name = L->used.names[slot];
    int64_t mi = name[0] ? names_find(&L->mtl_names, name) : -1;
    if (name[0] && mi < 0)
      fprintf(stderr,
              "converge: %s:%d: warning: material '%s' is not defined in any mtllib; "
              "using the default material\n",
              L->path, L->used_line[slot], name);
    cv_material m;
    rc = cv__mtl_make_material(L, name, mi >= 0 ? &L->mtls[mi] : NULL, &m);
    if (rc) break;
    int64_t material = cv__scene_add_material(L->s, &m);
    if (material < 0) {
      rc = cv_error_set(L->err, (int)material, L->path, 0, "cannot add material '%s'", name);
      break;
    }
    rc = build_mesh(L, order + first[slot], nt, (uint32_t)material);
  }
  free(first);
  free(order);
  return rc;
}

/* --- entry point --------------------------------------------------------- */

int cv__load_obj(cv_scene *s, const char *path, cv_error *err) {
  if (!s || !path) return cv_error_set(err, CV_EINVAL, path, 0, "no scene or path");
  cv__obj_loader L;
  memset(&L, 0, sizeof L);
  L.s = s;
  L.path = path;
  L.err = err;
  L.dir = cv__obj_dir_of(path);
  int rc = L.dir ? 0 : cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
  if (!rc) rc = parse_obj(&L);
  if (!rc) rc = build_scene(&L);
  loader_free(&L);
  if (!rc) rc = cv__ecs_load(s, path, err);
  return rc;
}
