/* scene_obj.c: the Wavefront OBJ + MTL loader, and Embree's .ecs sidecar
 * (camera and point lights for the tutorial scenes).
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
 * - Materials: Kd -> Lambertian base colour; illum 5 -> mirror (metallic,
 *   base colour Ks, roughness 0); illum 4/6/7/9 -> clear glass (transmission
 *   1, ior Ni, white: Tf and Kd are ignored); illum 2/3/8 with a non-zero Ks
 *   -> a dielectric GGX layer with roughness sqrt(sqrt(2 / (Ns + 2))) (the
 *   Ks colour itself has no slot). Ke/map_Ke emission, map_Kd base colour
 *   (sRGB), norm normal map (linear, -bm = scale); map_Bump is a height map
 *   and is ignored. A texture without its factor (map_Kd, no Kd) is used at
 *   full strength.
 * - A missing or unreadable .mtl is an error (a render farm should not turn a
 *   forgotten upload into a silently grey image); a usemtl name no library
 *   defines is a warning on stderr and gets the default material.
 * - A texture that a used material names must load; materials no face uses
 *   are not turned into cv_materials, so their textures are not read.
 * - Positive indices may point forward (checked when the file ends);
 *   relative (negative) indices are resolved at their line. */
#include "scene.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#define OBJ_MAX_LINE (64u << 20)   /* one logical line, continuations included */
#define OBJ_MAX_MTL_FILES 1024u
#define OBJ_MAX_PATH 4096u
#define ECS_MAX_BYTES (1u << 20)
#define CREASE_COS 0.5f            /* cos 60 degrees */

/* --- small utilities ----------------------------------------------------- */

/* Makes room for `need` elements of `elem` bytes (need <= max). */
static int grow(void **ptr, size_t *cap, size_t need, size_t elem, size_t max) {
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

static char *dup_string(const char *s) {
  size_t n = strlen(s) + 1;
  char *d = malloc(n);
  if (d) memcpy(d, s, n);
  return d;
}

/* dir + "/" + name, or name alone when it is absolute or dir is empty.
 * New string, NULL if too long or out of memory. */
static char *join_path(const char *dir, const char *name) {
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
static char *dir_of(const char *path) {
  const char *slash = strrchr(path, '/');
  size_t n = slash ? (size_t)(slash - path) : 0;
  if (slash && n == 0) n = 1; /* "/x.obj" */
  char *d = malloc(n + 1);
  if (!d) return NULL;
  memcpy(d, path, n);
  d[n] = 0;
  return d;
}

static int is_space(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

static char *skip_space(char *p) {
  while (is_space(*p)) p++;
  return p;
}

/* Cuts the next whitespace-delimited token out of *p; NULL at end of line. */
static char *next_token(char **p) {
  char *s = skip_space(*p);
  if (!*s) return NULL;
  char *e = s;
  while (*e && !is_space(*e)) e++;
  if (*e) *e++ = 0;
  *p = e;
  return s;
}

/* The rest of the line, trimmed. */
static char *rest_of_line(char *p) {
  p = skip_space(p);
  size_t n = strlen(p);
  while (n && is_space(p[n - 1])) p[--n] = 0;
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

/* Reads logical lines: CR stripped, a trailing backslash joins the next line,
 * '#' starts a comment, and lines are bounded by OBJ_MAX_LINE. */
typedef struct line_reader {
  FILE *f;
  const char *path;
  cv_error *err;
  char *buf;
  size_t cap;
  int line;      /* line number where the current logical line starts */
  int next_line; /* physical line number of the next line */
} line_reader;

/* 1 = a line is in r->buf, 0 = end of file, negative = error (err filled). */
static int read_line(line_reader *r) {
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

static int open_reader(line_reader *r, const char *path, cv_error *err, FILE **out) {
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
static int parse_float_token(const char *tok, float *out, const char *path, int line,
                             const char *what, cv_error *err) {
  if (!tok) return cv_error_set(err, CV_EPARSE, path, line, "%s: missing number", what);
  char *end;
  errno = 0;
  double d = strtod(tok, &end);
  if (end == tok || *end)
    return cv_error_set(err, CV_EPARSE, path, line, "%s: '%s' is not a number", what, tok);
  float f = (float)d;
  if (!isfinite(f))
    return cv_error_set(err, CV_EPARSE, path, line, "%s: %s is not a finite number", what,
                        tok);
  *out = f;
  return 0;
}

static int is_number_token(const char *tok) {
  if (!tok) return 0;
  char *end;
  (void)strtod(tok, &end);
  return end != tok && !*end;
}

/* --- string -> index table ----------------------------------------------- */

typedef struct name_table {
  char **names;
  size_t count, cap;
  uint32_t *slots; /* index + 1, 0 = empty */
  size_t nslots;
} name_table;

static int64_t names_find(const name_table *t, const char *s) {
  if (!t->nslots) return -1;
  size_t mask = t->nslots - 1;
  for (size_t i = hash_string(s) & mask;; i = (i + 1) & mask) {
    uint32_t v = t->slots[i];
    if (!v) return -1;
    if (strcmp(t->names[v - 1], s) == 0) return v - 1;
  }
}

/* Index of s, added if new (at most max names). */
static int64_t names_intern(name_table *t, const char *s, size_t max) {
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
  if (grow((void **)&t->names, &t->cap, t->count + 1, sizeof *t->names, max)) return CV_ENOMEM;
  char *d = dup_string(s);
  if (!d) return CV_ENOMEM;
  size_t i = hash_string(s) & (t->nslots - 1);
  while (t->slots[i]) i = (i + 1) & (t->nslots - 1);
  t->slots[i] = (uint32_t)t->count + 1;
  t->names[t->count] = d;
  return (int64_t)t->count++;
}

static void names_free(name_table *t) {
  for (size_t i = 0; i < t->count; i++) free(t->names[i]);
  free(t->names);
  free(t->slots);
  memset(t, 0, sizeof *t);
}

/* --- loader state -------------------------------------------------------- */

typedef struct mtl_tex {
  char *path; /* resolved, NULL = none */
  float uv[6];
  float bm;
  int line;
} mtl_tex;

typedef struct mtl_entry {
  const char *file; /* borrowed from obj_loader.mtl_files */
  int line;
  cv_vec3 kd, ks, ke;
  int has_kd, has_ks, has_ke;
  float ns, ni;
  int illum; /* -1 = not given */
  mtl_tex map_kd, map_ke, norm;
} mtl_entry;

/* One face corner: indices into v, vt, vn (0-based, -1 = none). */
typedef struct obj_corner {
  int32_t v, vt, vn;
} obj_corner;

typedef struct obj_tri {
  obj_corner c[3];
  uint32_t slot; /* index into obj_loader.used */
} obj_tri;

typedef struct tex_entry {
  char *path;
  int srgb;
  int32_t index;
} tex_entry;

typedef struct obj_loader {
  cv_scene *s;
  const char *path;
  cv_error *err;
  char *dir;
  float *v, *vt, *vn;
  size_t nv, nvt, nvn, cap_v, cap_vt, cap_vn;
  obj_tri *tris;
  size_t ntri, cap_tri;
  obj_corner *poly;
  size_t cap_poly;
  name_table used; /* usemtl names in order of first use; "" = none */
  int *used_line;  /* line of first use, for warnings */
  size_t cap_used_line;
  uint32_t cur_slot;
  int64_t max_ref[3]; /* largest positive index seen for v, vt, vn (1-based) */
  int max_ref_line[3];
  name_table mtl_names;
  mtl_entry *mtls;
  size_t n_mtls, cap_mtls; /* n_mtls: initialised entries */
  char **mtl_files;
  size_t n_mtl_files;
  tex_entry *texs;
  size_t ntex, cap_tex;
} obj_loader;

static void mtl_entry_free(mtl_entry *e) {
  free(e->map_kd.path);
  free(e->map_ke.path);
  free(e->norm.path);
}

static void loader_free(obj_loader *L) {
  free(L->dir);
  free(L->v);
  free(L->vt);
  free(L->vn);
  free(L->tris);
  free(L->poly);
  names_free(&L->used);
  free(L->used_line);
  for (size_t i = 0; i < L->n_mtls; i++) mtl_entry_free(&L->mtls[i]);
  free(L->mtls);
  names_free(&L->mtl_names);
  for (size_t i = 0; i < L->n_mtl_files; i++) free(L->mtl_files[i]);
  free(L->mtl_files);
  for (size_t i = 0; i < L->ntex; i++) free(L->texs[i].path);
  free(L->texs);
}

/* --- MTL ----------------------------------------------------------------- */

static void mtl_tex_reset(mtl_tex *t) {
  free(t->path);
  memset(t, 0, sizeof *t);
  t->uv[0] = t->uv[4] = 1.0f;
  t->bm = 1.0f;
}

static void mtl_entry_init(mtl_entry *e, const char *file, int line) {
  memset(e, 0, sizeof *e);
  e->file = file;
  e->line = line;
  e->illum = -1;
  e->ni = 1.5f;
  mtl_tex_reset(&e->map_kd);
  mtl_tex_reset(&e->map_ke);
  mtl_tex_reset(&e->norm);
}

/* "Kd r [g b]": one value means grey. */
static int parse_color(char *p, cv_vec3 *out, const char *path, int line, const char *kw,
                       cv_error *err) {
  char *tok = next_token(&p);
  if (tok && (!strcasecmp(tok, "spectral") || !strcasecmp(tok, "xyz")))
    return cv_error_set(err, CV_EUNSUPPORTED, path, line, "%s %s colours are not supported",
                        kw, tok);
  float c[3];
  int rc = parse_float_token(tok, &c[0], path, line, kw, err);
  if (rc) return rc;
  char *g = next_token(&p);
  if (g) {
    if ((rc = parse_float_token(g, &c[1], path, line, kw, err))) return rc;
    if ((rc = parse_float_token(next_token(&p), &c[2], path, line, kw, err))) return rc;
  } else {
    c[1] = c[2] = c[0];
  }
  if (c[0] < 0 || c[1] < 0 || c[2] < 0)
    return cv_error_set(err, CV_EPARSE, path, line, "%s: negative colour %g %g %g", kw, c[0],
                        c[1], c[2]);
  *out = v3(c[0], c[1], c[2]);
  return 0;
}

/* Copies the token at *p (without modifying the line) into tok and moves *p
 * past it; 0 at end of line. Longer tokens are cut (they are never numbers
 * or option names). */
static size_t peek_token(char **p, char *tok, size_t size) {
  char *s = skip_space(*p), *e = s;
  while (*e && !is_space(*e)) e++;
  size_t n = (size_t)(e - s);
  size_t k = n < size - 1 ? n : size - 1;
  memcpy(tok, s, k);
  tok[k] = 0;
  *p = e;
  return n;
}

/* "map_Kd [-options] file": -o/-s become the uv transform (expressed for
 * scene.h's flipped v), -bm the normal scale; other options are skipped. */
static int parse_texture(obj_loader *L, char *p, mtl_tex *t, const char *mtl_path,
                         const char *mtl_dir, int line, const char *kw) {
  float o[2] = {0, 0}, sc[2] = {1, 1};
  float bm = 1.0f;
  char opt[64], arg[64];
  for (;;) {
    char *after = p;
    if (!peek_token(&after, opt, sizeof opt) || opt[0] != '-' || is_number_token(opt)) break;
    p = after;
    int fixed = -1; /* number of arguments; -1 = up to 3 numbers */
    if (!strcmp(opt, "-blendu") || !strcmp(opt, "-blendv") || !strcmp(opt, "-cc") ||
        !strcmp(opt, "-clamp") || !strcmp(opt, "-imfchan") || !strcmp(opt, "-type") ||
        !strcmp(opt, "-texres") || !strcmp(opt, "-boost") || !strcmp(opt, "-bm"))
      fixed = 1;
    else if (!strcmp(opt, "-mm"))
      fixed = 2;
    float vals[3] = {0, 0, 0};
    int n = 0;
    for (int k = 0; fixed < 0 ? k < 3 : k < fixed; k++) {
      char *next = p;
      if (!peek_token(&next, arg, sizeof arg)) {
        if (fixed < 0 && k > 0) break; /* the file name is checked below */
        return cv_error_set(L->err, CV_EPARSE, mtl_path, line, "%s: option %s needs a value",
                            kw, opt);
      }
      int num = is_number_token(arg);
      if (fixed < 0 && !num) break;
      p = next;
      if (num) vals[n++] = (float)strtod(arg, NULL);
    }
    if (!strcmp(opt, "-bm") && n == 1) bm = vals[0];
    if (!strcmp(opt, "-o") && n >= 1) {
      o[0] = vals[0];
      o[1] = n >= 2 ? vals[1] : 0.0f;
    }
    if (!strcmp(opt, "-s") && n >= 1) {
      sc[0] = vals[0];
      sc[1] = n >= 2 ? vals[1] : 1.0f;
    }
  }
  char *name = rest_of_line(p);
  if (!*name)
    return cv_error_set(L->err, CV_EPARSE, mtl_path, line, "%s: missing texture file name", kw);
  for (char *q = name; *q; q++)
    if (*q == '\\') *q = '/'; /* files exported on Windows */
  if (!isfinite(o[0]) || !isfinite(o[1]) || !isfinite(sc[0]) || !isfinite(sc[1]) ||
      !isfinite(bm))
    return cv_error_set(L->err, CV_EPARSE, mtl_path, line, "%s: non-finite option value", kw);
  mtl_tex_reset(t);
  t->path = join_path(mtl_dir, name);
  if (!t->path)
    return cv_error_set(L->err, CV_ELIMIT, mtl_path, line, "%s: texture path too long", kw);
  t->line = line;
  t->bm = bm;
  /* OBJ looks up (s u + o) with v up; in flipped v that is
   * v' = s_v v + (1 - s_v - o_v). */
  t->uv[0] = sc[0];
  t->uv[1] = 0.0f;
  t->uv[2] = o[0];
  t->uv[3] = 0.0f;
  t->uv[4] = sc[1];
  t->uv[5] = 1.0f - sc[1] - o[1];
  return 0;
}

static int parse_mtl(obj_loader *L, const char *mtl_path, int obj_line) {
  line_reader r;
  FILE *f = NULL;
  int orc = open_reader(&r, mtl_path, L->err, &f);
  if (orc)
    return cv_error_set(L->err, CV_EIO, L->path, obj_line,
                        "cannot open material library %s: %s", mtl_path, strerror(-orc));
  char *mtl_dir = dir_of(mtl_path);
  int rc = mtl_dir ? 0 : cv_error_set(L->err, CV_ENOMEM, mtl_path, 0, "out of memory");
  mtl_entry *cur = NULL;
  while (!rc && (rc = read_line(&r)) == 1) {
    rc = 0;
    char *p = r.buf;
    char *kw = next_token(&p);
    if (!kw) continue;
    int line = r.line;
    if (!strcasecmp(kw, "newmtl")) {
      char *name = rest_of_line(p);
      if (!*name) {
        rc = cv_error_set(L->err, CV_EPARSE, mtl_path, line, "newmtl without a name");
        break;
      }
      size_t before = L->mtl_names.count;
      int64_t idx = names_intern(&L->mtl_names, name, CV_SCENE_MAX_MATERIALS);
      if (idx == CV_ELIMIT) {
        rc = cv_error_set(L->err, CV_ELIMIT, mtl_path, line, "more than %u materials",
                          CV_SCENE_MAX_MATERIALS);
        break;
      }
      if (idx < 0 || grow((void **)&L->mtls, &L->cap_mtls, L->mtl_names.count,
                          sizeof *L->mtls, CV_SCENE_MAX_MATERIALS)) {
        rc = cv_error_set(L->err, CV_ENOMEM, mtl_path, line, "out of memory");
        break;
      }
      cur = &L->mtls[idx];
      /* A later definition of the same name replaces the earlier one. */
      if ((size_t)idx < before) mtl_entry_free(cur);
      mtl_entry_init(cur, mtl_path, line);
      if ((size_t)idx >= L->n_mtls) L->n_mtls = (size_t)idx + 1;
      continue;
    }
    if (!cur) continue; /* statements before the first newmtl have no owner */
    float x;
    if (!strcasecmp(kw, "Kd")) {
      rc = parse_color(p, &cur->kd, mtl_path, line, kw, L->err);
      cur->has_kd = 1;
    } else if (!strcasecmp(kw, "Ks")) {
      rc = parse_color(p, &cur->ks, mtl_path, line, kw, L->err);
      cur->has_ks = 1;
    } else if (!strcasecmp(kw, "Ke")) {
      rc = parse_color(p, &cur->ke, mtl_path, line, kw, L->err);
      cur->has_ke = 1;
    } else if (!strcasecmp(kw, "Ns")) {
      rc = parse_float_token(next_token(&p), &x, mtl_path, line, kw, L->err);
      cur->ns = x > 0 ? x : 0;
    } else if (!strcasecmp(kw, "Ni")) {
      rc = parse_float_token(next_token(&p), &x, mtl_path, line, kw, L->err);
      cur->ni = x;
    } else if (!strcasecmp(kw, "illum")) {
      rc = parse_float_token(next_token(&p), &x, mtl_path, line, kw, L->err);
      if (!rc && (x < 0 || x > 10 || x != floorf(x)))
        rc = cv_error_set(L->err, CV_EPARSE, mtl_path, line,
                          "illum %g is not an illumination model (0..10)", x);
      cur->illum = (int)x;
    } else if (!strcasecmp(kw, "map_Kd")) {
      rc = parse_texture(L, p, &cur->map_kd, mtl_path, mtl_dir, line, kw);
    } else if (!strcasecmp(kw, "map_Ke")) {
      rc = parse_texture(L, p, &cur->map_ke, mtl_path, mtl_dir, line, kw);
    } else if (!strcasecmp(kw, "norm")) {
      rc = parse_texture(L, p, &cur->norm, mtl_path, mtl_dir, line, kw);
    }
    /* Ka, Tf, d, Tr, map_Bump (a height map), map_Ks, ... have no place in
     * cv_material and are ignored, as are unknown statements. */
  }
  free(mtl_dir);
  fclose(f);
  free(r.buf);
  return rc < 0 ? rc : 0;
}

/* "mtllib a.mtl [b.mtl ...]"; a name with spaces is tried whole first. */
static int parse_mtllib(obj_loader *L, char *p, int line) {
  char *all = rest_of_line(p);
  if (!*all) return cv_error_set(L->err, CV_EPARSE, L->path, line, "mtllib without a file name");
  for (char *q = all; *q; q++)
    if (*q == '\\') *q = '/';
  char *whole = join_path(L->dir, all);
  if (!whole) return cv_error_set(L->err, CV_ELIMIT, L->path, line, "mtllib path too long");
  struct stat st;
  int single = stat(whole, &st) == 0;
  free(whole);
  char *cursor = all;
  for (;;) {
    char *name = single ? all : next_token(&cursor);
    if (!name || !*name) break;
    char *full = join_path(L->dir, name);
    if (!full) return cv_error_set(L->err, CV_ELIMIT, L->path, line, "mtllib path too long");
    int seen = 0;
    for (size_t i = 0; i < L->n_mtl_files && !seen; i++) seen = !strcmp(L->mtl_files[i], full);
    if (seen) {
      free(full);
    } else {
      if (L->n_mtl_files >= OBJ_MAX_MTL_FILES) {
        free(full);
        return cv_error_set(L->err, CV_ELIMIT, L->path, line, "more than %u material libraries",
                            OBJ_MAX_MTL_FILES);
      }
      char **files = realloc(L->mtl_files, (L->n_mtl_files + 1) * sizeof *files);
      if (!files) {
        free(full);
        return cv_error_set(L->err, CV_ENOMEM, L->path, line, "out of memory");
      }
      L->mtl_files = files;
      L->mtl_files[L->n_mtl_files++] = full;
      int rc = parse_mtl(L, full, line);
      if (rc) return rc;
    }
    if (single) break;
  }
  return 0;
}

/* --- OBJ statements ------------------------------------------------------ */

static int parse_vertex_line(obj_loader *L, char *p, int line, int kind) {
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
  if (grow((void **)arr, cap, want, sizeof(float), (size_t)CV_SCENE_MAX_VERTICES * 3))
    return cv_error_set(L->err, CV_ENOMEM, L->path, line, "out of memory");
  float vals[3] = {0, 0, 0};
  for (int i = 0; i < keep[kind]; i++) {
    char *tok = next_token(&p);
    if (!tok && i >= need[kind]) break; /* vt's v defaults to 0 */
    if (!tok)
      return cv_error_set(L->err, CV_EPARSE, L->path, line, "%s needs %d coordinates, got %d",
                          kw[kind], need[kind], i);
    int rc = parse_float_token(tok, &vals[i], L->path, line, kw[kind], L->err);
    if (rc) return rc;
  }
  /* Extra values (v's w or vertex colour, vt's w) are ignored. */
  memcpy(*arr + *n * (size_t)keep[kind], vals, sizeof(float) * (size_t)keep[kind]);
  (*n)++;
  return 0;
}

/* One index of a face corner; kind 0/1/2 = v/vt/vn. */
static int parse_index(obj_loader *L, char **q, int kind, int line, int32_t *out) {
  static const char *const what[3] = {"vertex", "texture coordinate", "normal"};
  size_t count = kind == 0 ? L->nv : kind == 1 ? L->nvt : L->nvn;
  char *s = *q, *end;
  if (!((*s >= '0' && *s <= '9') || ((*s == '-' || *s == '+') && s[1] >= '0' && s[1] <= '9')))
    return cv_error_set(L->err, CV_EPARSE, L->path, line,
                        "face: expected a %s index, found '%s'", what[kind], s);
  errno = 0;
  long long idx = strtoll(s, &end, 10);
  *q = end;
  if (errno == ERANGE || idx > (long long)CV_SCENE_MAX_VERTICES ||
      idx < -(long long)CV_SCENE_MAX_VERTICES)
    return cv_error_set(L->err, CV_EPARSE, L->path, line,
                        "face: %s index %.*s is out of range", what[kind], (int)(end - s), s);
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
static int parse_corner(obj_loader *L, char *tok, int line, obj_corner *c) {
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

static int parse_face(obj_loader *L, char *p, int line) {
  size_t n = 0;
  char *tok;
  while ((tok = next_token(&p))) {
    if (grow((void **)&L->poly, &L->cap_poly, n + 1, sizeof *L->poly,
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
  if (grow((void **)&L->tris, &L->cap_tri, L->ntri + (n - 2), sizeof *L->tris,
           CV_SCENE_MAX_TRIANGLES))
    return cv_error_set(L->err, CV_ENOMEM, L->path, line, "out of memory");
  for (size_t i = 1; i + 1 < n; i++) { /* a fan around the first corner */
    obj_tri *t = &L->tris[L->ntri++];
    t->c[0] = L->poly[0];
    t->c[1] = L->poly[i];
    t->c[2] = L->poly[i + 1];
    t->slot = L->cur_slot;
  }
  return 0;
}

static int use_material(obj_loader *L, const char *name, int line) {
  int64_t idx = names_intern(&L->used, name, CV_SCENE_MAX_MATERIALS);
  if (idx == CV_ELIMIT)
    return cv_error_set(L->err, CV_ELIMIT, L->path, line, "more than %u materials",
                        CV_SCENE_MAX_MATERIALS);
  if (idx < 0 || grow((void **)&L->used_line, &L->cap_used_line, L->used.count,
                      sizeof *L->used_line, CV_SCENE_MAX_MATERIALS))
    return cv_error_set(L->err, CV_ENOMEM, L->path, line, "out of memory");
  if ((size_t)idx + 1 == L->used.count) L->used_line[idx] = line;
  L->cur_slot = (uint32_t)idx;
  return 0;
}

static int parse_obj(obj_loader *L) {
  line_reader r;
  FILE *f = NULL;
  int orc = open_reader(&r, L->path, L->err, &f);
  if (orc) return cv_error_set(L->err, CV_EIO, L->path, 0, "cannot open: %s", strerror(-orc));
  int rc = use_material(L, "", 0); /* faces before any usemtl */
  while (!rc && (rc = read_line(&r)) == 1) {
    rc = 0;
    char *p = r.buf;
    char *kw = next_token(&p);
    if (!kw) continue;
    if (!strcmp(kw, "v")) rc = parse_vertex_line(L, p, r.line, 0);
    else if (!strcmp(kw, "vt")) rc = parse_vertex_line(L, p, r.line, 1);
    else if (!strcmp(kw, "vn")) rc = parse_vertex_line(L, p, r.line, 2);
    else if (!strcmp(kw, "f")) rc = parse_face(L, p, r.line);
    else if (!strcmp(kw, "usemtl")) rc = use_material(L, rest_of_line(p), r.line);
    else if (!strcmp(kw, "mtllib")) rc = parse_mtllib(L, p, r.line);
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

static cv_vec3 position(const obj_loader *L, int32_t i) {
  const float *p = L->v + (size_t)i * 3;
  return v3(p[0], p[1], p[2]);
}

/* Per-corner smooth normals for triangles tri[0..nt) (all without vn):
 * each corner averages, weighted by the corner angle, the faces around its
 * vertex that lie within the crease angle of its own face. Sets *flat when
 * every corner equals its face normal, so the caller can drop them. */
static int smooth_normals(const obj_loader *L, const uint32_t *tri, size_t nt, float *out,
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
    const obj_tri *T = &L->tris[tri[t]];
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

static int has_normal(const obj_loader *L, const obj_corner *c) {
  if (c->vn < 0) return 0;
  const float *n = L->vn + (size_t)c->vn * 3;
  return n[0] != 0.0f || n[1] != 0.0f || n[2] != 0.0f;
}

/* Builds the mesh of triangles tri[0..nt) and hands it to the scene. */
static int build_mesh(obj_loader *L, const uint32_t *tri, size_t nt, uint32_t material) {
  size_t nc = nt * 3;
  int all_vn = 1, any_vn = 0, any_vt = 0;
  for (size_t t = 0; t < nt; t++)
    for (int k = 0; k < 3; k++) {
      const obj_corner *c = &L->tris[tri[t]].c[k];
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
    const obj_corner *oc = &L->tris[tri[c / 3]].c[c % 3];
    uint32_t key[5] = {(uint32_t)oc->v, (uint32_t)oc->vt, 0, 0, 0};
    if (gen) memcpy(&key[2], gen + c * 3, 3 * sizeof(float));
    else if (all_vn) key[2] = (uint32_t)oc->vn;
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
    const obj_corner *oc = &L->tris[tri[c / 3]].c[c % 3];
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

static int load_texture(obj_loader *L, const mtl_entry *e, const mtl_tex *t, int srgb,
                        const char *kw, cv_texture_ref *out) {
  int32_t index = -1;
  for (size_t i = 0; i < L->ntex && index < 0; i++)
    if (L->texs[i].srgb == srgb && !strcmp(L->texs[i].path, t->path)) index = L->texs[i].index;
  if (index < 0) {
    cv_texture tex;
    cv_error inner;
    cv_error_clear(&inner);
    int rc = cv__texture_load_file(&tex, t->path, srgb, &inner);
    if (rc)
      return cv_error_set(L->err, rc, e->file, t->line, "%s texture %s: %s", kw, t->path,
                          inner.message);
    int64_t idx = cv__scene_add_texture(L->s, &tex);
    if (idx < 0)
      return cv_error_set(L->err, (int)idx, e->file, t->line, "cannot add texture %s",
                          t->path);
    if (grow((void **)&L->texs, &L->cap_tex, L->ntex + 1, sizeof *L->texs,
             CV_SCENE_MAX_TEXTURES))
      return cv_error_set(L->err, CV_ENOMEM, e->file, t->line, "out of memory");
    char *path = dup_string(t->path);
    if (!path) return cv_error_set(L->err, CV_ENOMEM, e->file, t->line, "out of memory");
    L->texs[L->ntex++] = (tex_entry){path, srgb, (int32_t)idx};
    index = (int32_t)idx;
  }
  out->texture = index;
  memcpy(out->uv_transform, t->uv, sizeof t->uv);
  return 0;
}

/* MTL -> cv_material (see the cv_material comment in scene.h). */
static int make_material(obj_loader *L, const char *name, const mtl_entry *e, cv_material *m) {
  cv__material_default(m);
  snprintf(m->name, sizeof m->name, "%s", name[0] ? name : "default");
  if (!e) return 0;
  int illum = e->illum >= 0 ? e->illum : (e->has_ks && !v3_is_zero(e->ks) ? 2 : 1);
  int mirror = illum == 5;
  int glass = illum == 4 || illum == 6 || illum == 7 || illum == 9;
  /* A texture without a factor shows at full strength. */
  m->base_color = e->has_kd ? e->kd : e->map_kd.path ? v3s(1) : m->base_color;
  m->metallic = 0;
  m->specular = 0;
  m->roughness = 1;
  if (mirror) {
    m->metallic = 1;
    m->specular = 1;
    m->roughness = 0;
    m->base_color = e->has_ks ? e->ks : v3s(1);
  } else if (glass) {
    /* Clear glass: Tf (0.1 in cornell-sphere, which would make the sphere
     * nearly black through its volume) and Kd are deliberately ignored. */
    m->transmission = 1;
    m->ior = e->ni > 0 ? e->ni : 1.5f;
    m->base_color = v3s(1);
    m->specular = 1;
    m->roughness = 0;
    m->thin_walled = 0;
  } else if (illum >= 2 && e->has_ks && !v3_is_zero(e->ks)) {
    /* Glossy layer: the Ks colour is not representable (a dielectric GGX
     * layer with F0 from ior), only its presence and Ns's sharpness. */
    m->specular = 1;
    m->roughness = sqrtf(sqrtf(2.0f / (e->ns + 2.0f)));
  }
  m->emission = e->has_ke ? e->ke : e->map_ke.path ? v3s(1) : v3s(0);
  int rc = 0;
  if (e->map_kd.path && !mirror) rc = load_texture(L, e, &e->map_kd, 1, "map_Kd", &m->base_color_tex);
  if (!rc && e->map_ke.path) rc = load_texture(L, e, &e->map_ke, 1, "map_Ke", &m->emission_tex);
  if (!rc && e->norm.path) {
    rc = load_texture(L, e, &e->norm, 0, "norm", &m->normal_tex);
    m->normal_scale = e->norm.bm;
  }
  return rc;
}

static int build_scene(obj_loader *L) {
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
      fprintf(stderr, "converge: %s:%d: warning: material '%s' is not defined in any mtllib; "
              "using the default material\n", L->path, L->used_line[slot], name);
    cv_material m;
    rc = make_material(L, name, mi >= 0 ? &L->mtls[mi] : NULL, &m);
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

/* --- .ecs sidecar -------------------------------------------------------- */

/* Embree reads a .ecs file as more command-line words, so options and their
 * arguments may span lines. Tokens are copied out; the buffer is untouched. */
typedef struct ecs_reader {
  const char *p;
  int line;     /* line of the read position */
  int tok_line; /* line of the last token */
  char tok[128];
} ecs_reader;

static int ecs_space(char c) { return is_space(c) || c == '\n' || c == '\r'; }

/* The next token in r->tok, or NULL at the end. */
static const char *ecs_token(ecs_reader *r) {
  for (;;) {
    while (ecs_space(*r->p)) {
      if (*r->p == '\n') r->line++;
      r->p++;
    }
    if (*r->p != '#') break;
    while (*r->p && *r->p != '\n') r->p++;
  }
  if (!*r->p) return NULL;
  const char *s = r->p;
  while (*r->p && !ecs_space(*r->p)) r->p++;
  size_t n = (size_t)(r->p - s);
  if (n >= sizeof r->tok) n = sizeof r->tok - 1; /* too long to be a number or option */
  memcpy(r->tok, s, n);
  r->tok[n] = 0;
  r->tok_line = r->line;
  return r->tok;
}

static int ecs_numbers(ecs_reader *r, const char *path, const char *opt, int n, float *out,
                       cv_error *err) {
  int line = r->tok_line;
  for (int i = 0; i < n; i++) {
    const char *tok = ecs_token(r);
    if (!tok)
      return cv_error_set(err, CV_EPARSE, path, line, "%s needs %d numbers, got %d", opt, n, i);
    int rc = parse_float_token(tok, &out[i], path, r->tok_line, opt, err);
    if (rc) return rc;
  }
  return 0;
}

/* Reads path.ecs beside the OBJ, if there is one (Embree tutorial options). */
static int load_ecs(cv_scene *s, const char *obj_path, cv_error *err) {
  size_t n = strlen(obj_path);
  const char *slash = strrchr(obj_path, '/');
  const char *dot = strrchr(obj_path, '.');
  size_t stem = dot && (!slash || dot > slash) ? (size_t)(dot - obj_path) : n;
  char *path = malloc(stem + 5);
  if (!path) return cv_error_set(err, CV_ENOMEM, obj_path, 0, "out of memory");
  memcpy(path, obj_path, stem);
  memcpy(path + stem, ".ecs", 5);
  FILE *f = fopen(path, "rb");
  if (!f) {
    int e = errno;
    int rc = e == ENOENT || e == ENOTDIR ? 0
             : cv_error_set(err, CV_EIO, path, 0, "cannot open: %s", strerror(e));
    free(path);
    return rc;
  }
  char *buf = malloc(ECS_MAX_BYTES + 1);
  size_t got = buf ? fread(buf, 1, ECS_MAX_BYTES + 1, f) : 0;
  int read_error = ferror(f);
  fclose(f);
  int rc = 0;
  if (!buf) rc = cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
  else if (read_error) rc = cv_error_set(err, CV_EIO, path, 0, "read error");
  else if (got > ECS_MAX_BYTES)
    rc = cv_error_set(err, CV_ELIMIT, path, 0, "larger than %u bytes", ECS_MAX_BYTES);
  else if (memchr(buf, 0, got))
    rc = cv_error_set(err, CV_EPARSE, path, 0, "NUL byte in the file: not a text file");
  if (rc) {
    free(buf);
    free(path);
    return rc;
  }
  buf[got] = 0;
  ecs_reader r = {.p = buf, .line = 1};
  /* Embree's default camera, for options the file leaves out. */
  float vp[3] = {0.0001f, 0.0001f, -3.0f}, vi[3] = {0, 0, 0}, vu[3] = {0, 1, 0}, fov = 90.0f;
  int has_camera = 0, camera_line = 0;
  const char *tok;
  char opt[sizeof r.tok];
  while (!rc && (tok = ecs_token(&r))) {
    int line = r.tok_line;
    memcpy(opt, tok, sizeof opt);
    if (!strcmp(opt, "-vp") || !strcmp(opt, "-vi") || !strcmp(opt, "-vu")) {
      float *dst = opt[2] == 'p' ? vp : opt[2] == 'i' ? vi : vu;
      rc = ecs_numbers(&r, path, opt, 3, dst, err);
      has_camera = 1;
      camera_line = line;
    } else if (!strcmp(opt, "-fov")) {
      rc = ecs_numbers(&r, path, opt, 1, &fov, err);
      if (!rc && !(fov > 0.0f && fov < 180.0f))
        rc = cv_error_set(err, CV_EPARSE, path, line, "-fov %g is not in (0, 180) degrees", fov);
      has_camera = 1;
      camera_line = line;
    } else if (!strcmp(opt, "-pointlight")) {
      float v[6];
      rc = ecs_numbers(&r, path, opt, 6, v, err);
      if (!rc && (v[3] < 0 || v[4] < 0 || v[5] < 0))
        rc = cv_error_set(err, CV_EPARSE, path, line, "-pointlight intensity is negative");
      if (!rc) {
        cv_punctual_light light;
        memset(&light, 0, sizeof light);
        light.type = CV_LIGHT_POINT;
        light.position = v3(v[0], v[1], v[2]);
        light.direction = v3(0, -1, 0);
        light.intensity = v3(v[3], v[4], v[5]);
        light.cos_inner = light.cos_outer = -1.0f;
        int64_t li = cv__scene_add_light(s, &light);
        if (li < 0) rc = cv_error_set(err, (int)li, path, line, "cannot add the point light");
      }
    } else if (!strcmp(opt, "-i")) {
      ecs_token(&r); /* the model file: we are loading it already */
    } else if (opt[0] == '-') {
      /* Unknown option: skip its numeric arguments. */
      for (;;) {
        ecs_reader peek = r;
        const char *arg = ecs_token(&peek);
        if (!arg || !is_number_token(arg)) break;
        r = peek;
      }
    }
  }
  if (!rc && has_camera) {
    cv_vec3 fwd = v3_sub(v3(vi[0], vi[1], vi[2]), v3(vp[0], vp[1], vp[2]));
    if (v3_is_zero(fwd) || v3_is_zero(v3(vu[0], vu[1], vu[2])))
      rc = cv_error_set(err, CV_EPARSE, path, camera_line,
                        "camera: -vp equals -vi, or -vu is zero");
    else {
      memcpy(s->camera.position, vp, sizeof vp);
      s->camera.forward[0] = fwd.x;
      s->camera.forward[1] = fwd.y;
      s->camera.forward[2] = fwd.z;
      memcpy(s->camera.up, vu, sizeof vu);
      s->camera.vfov_degrees = fov;
      s->has_camera = 1;
    }
  }
  free(buf);
  free(path);
  return rc;
}

/* --- entry point --------------------------------------------------------- */

int cv__load_obj(cv_scene *s, const char *path, cv_error *err) {
  if (!s || !path) return cv_error_set(err, CV_EINVAL, path, 0, "no scene or path");
  obj_loader L;
  memset(&L, 0, sizeof L);
  L.s = s;
  L.path = path;
  L.err = err;
  L.dir = dir_of(path);
  int rc = L.dir ? 0 : cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
  if (!rc) rc = parse_obj(&L);
  if (!rc) rc = build_scene(&L);
  loader_free(&L);
  if (!rc) rc = load_ecs(s, path, err);
  return rc;
}
