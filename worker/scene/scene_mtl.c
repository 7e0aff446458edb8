/* scene_mtl.c: the OBJ loader's MTL material libraries (mtllib, newmtl
 * and its statements), the MTL -> cv_material mapping, and loading the
 * textures materials name.
 *
 * Choices (also in the test data's expectations):
 * - Materials: Kd -> Lambertian base colour; illum 5 -> mirror (metallic,
 *   base colour Ks, roughness 0); illum 4/6/7/9 -> clear glass (transmission
 *   1, ior Ni, white: Tf and Kd are ignored); illum 2/3/8 with a non-zero Ks
 *   -> a dielectric GGX layer with roughness sqrt(sqrt(2 / (Ns + 2))) (the
 *   Ks colour itself has no slot). Ke/map_Ke emission, map_Kd base colour
 *   (sRGB), norm normal map (linear, -bm = scale); map_Bump is a height map
 *   and is ignored. A texture without its factor (map_Kd, no Kd) is used at
 *   full strength.
 * - A missing or unreadable .mtl is an error (a render farm should not turn a
 *   forgotten upload into a silently grey image).
 * - A texture that a used material names must load; materials no face uses
 *   are not turned into cv_materials, so their textures are not read. */
#include "obj_internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#define OBJ_MAX_MTL_FILES 1024u

void cv__mtl_entry_free(cv__mtl_entry *e) {
  free(e->map_kd.path);
  free(e->map_ke.path);
  free(e->norm.path);
}

/* --- MTL ----------------------------------------------------------------- */

static void mtl_tex_reset(cv__mtl_tex *t) {
  free(t->path);
  memset(t, 0, sizeof *t);
  t->uv[0] = t->uv[4] = 1.0f;
  t->bm = 1.0f;
}

static void mtl_entry_init(cv__mtl_entry *e, const char *file, int line) {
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
  char *tok = cv__obj_next_token(&p);
  if (tok && (!strcasecmp(tok, "spectral") || !strcasecmp(tok, "xyz")))
    return cv_error_set(err, CV_EUNSUPPORTED, path, line, "%s %s colours are not supported", kw,
                        tok);
  float c[3];
  int rc = cv__obj_parse_float(tok, &c[0], path, line, kw, err);
  if (rc) return rc;
  char *g = cv__obj_next_token(&p);
  if (g) {
    if ((rc = cv__obj_parse_float(g, &c[1], path, line, kw, err))) return rc;
    if ((rc = cv__obj_parse_float(cv__obj_next_token(&p), &c[2], path, line, kw, err))) return rc;
  } else {
    c[1] = c[2] = c[0];
  }
  if (c[0] < 0 || c[1] < 0 || c[2] < 0)
    return cv_error_set(err, CV_EPARSE, path, line, "%s: negative colour %g %g %g", kw, c[0], c[1],
                        c[2]);
  *out = v3(c[0], c[1], c[2]);
  return 0;
}

/* Copies the token at *p (without modifying the line) into tok and moves *p
 * past it; 0 at end of line. Longer tokens are cut (they are never numbers
 * or option names). */
static size_t peek_token(char **p, char *tok, size_t size) {
  char *s = cv__obj_skip_space(*p), *e = s;
  while (*e && !cv__obj_is_space(*e)) e++;
  size_t n = (size_t)(e - s);
  size_t k = n < size - 1 ? n : size - 1;
  memcpy(tok, s, k);
  tok[k] = 0;
  *p = e;
  return n;
}

/* "map_Kd [-options] file": -o/-s become the uv transform (expressed for
 * scene.h's flipped v), -bm the normal scale; other options are skipped. */
static int parse_texture(cv__obj_loader *L, char *p, cv__mtl_tex *t, const char *mtl_path,
                         const char *mtl_dir, int line, const char *kw) {
  float o[2] = {0, 0}, sc[2] = {1, 1};
  float bm = 1.0f;
  char opt[64], arg[64];
  for (;;) {
    char *after = p;
    if (!peek_token(&after, opt, sizeof opt) || opt[0] != '-' || cv__obj_is_number(opt)) break;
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
        return cv_error_set(L->err, CV_EPARSE, mtl_path, line, "%s: option %s needs a value", kw,
                            opt);
      }
      int num = cv__obj_is_number(arg);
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
  char *name = cv__obj_rest_of_line(p);
  if (!*name)
    return cv_error_set(L->err, CV_EPARSE, mtl_path, line, "%s: missing texture file name", kw);
  for (char *q = name; *q; q++)
    if (*q == '\\') *q = '/'; /* files exported on Windows */
  if (!isfinite(o[0]) || !isfinite(o[1]) || !isfinite(sc[0]) || !isfinite(sc[1]) || !isfinite(bm))
    return cv_error_set(L->err, CV_EPARSE, mtl_path, line, "%s: non-finite option value", kw);
  mtl_tex_reset(t);
  t->path = cv__obj_join_path(mtl_dir, name);
  if (!t->path)
    return cv_error_set(L->err, CV_ELIMIT, mtl_path, line, "%s: texture path too long", kw);
  /* Judged here, not when a face uses it: a scene from the network that
   * names a file outside is refused whole. */
  char what[300];
  snprintf(what, sizeof what, "%s texture '%.256s'", kw, name);
  int rc = cv__scene_path_confined(L->s, name, t->path, mtl_path, line, what, L->err);
  if (rc) return rc;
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

static int parse_mtl(cv__obj_loader *L, const char *mtl_path, int obj_line) {
  cv__obj_reader r;
  FILE *f = NULL;
  int orc = cv__obj_open_reader(&r, mtl_path, L->err, &f);
  if (orc)
    return cv_error_set(L->err, CV_EIO, L->path, obj_line, "cannot open material library %s: %s",
                        mtl_path, strerror(-orc));
  char *mtl_dir = cv__obj_dir_of(mtl_path);
  int rc = mtl_dir ? 0 : cv_error_set(L->err, CV_ENOMEM, mtl_path, 0, "out of memory");
  cv__mtl_entry *cur = NULL;
  while (!rc && (rc = cv__obj_read_line(&r)) == 1) {
    rc = 0;
    char *p = r.buf;
    char *kw = cv__obj_next_token(&p);
    if (!kw) continue;
    int line = r.line;
    if (!strcasecmp(kw, "newmtl")) {
      char *name = cv__obj_rest_of_line(p);
      if (!*name) {
        rc = cv_error_set(L->err, CV_EPARSE, mtl_path, line, "newmtl without a name");
        break;
      }
      size_t before = L->mtl_names.count;
      int64_t idx = cv__obj_names_intern(&L->mtl_names, name, CV_SCENE_MAX_MATERIALS);
      if (idx == CV_ELIMIT) {
        rc = cv_error_set(L->err, CV_ELIMIT, mtl_path, line, "more than %u materials",
                          CV_SCENE_MAX_MATERIALS);
        break;
      }
      if (idx < 0 || cv__obj_grow((void **)&L->mtls, &L->cap_mtls, L->mtl_names.count,
                                  sizeof *L->mtls, CV_SCENE_MAX_MATERIALS)) {
        rc = cv_error_set(L->err, CV_ENOMEM, mtl_path, line, "out of memory");
        break;
      }
      cur = &L->mtls[idx];
      /* A later definition of the same name replaces the earlier one. */
      if ((size_t)idx < before) cv__mtl_entry_free(cur);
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
      rc = cv__obj_parse_float(cv__obj_next_token(&p), &x, mtl_path, line, kw, L->err);
      cur->ns = x > 0 ? x : 0;
    } else if (!strcasecmp(kw, "Ni")) {
      rc = cv__obj_parse_float(cv__obj_next_token(&p), &x, mtl_path, line, kw, L->err);
      cur->ni = x;
    } else if (!strcasecmp(kw, "illum")) {
      rc = cv__obj_parse_float(cv__obj_next_token(&p), &x, mtl_path, line, kw, L->err);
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
int cv__mtl_parse_mtllib(cv__obj_loader *L, char *p, int line) {
  char *all = cv__obj_rest_of_line(p);
  if (!*all) return cv_error_set(L->err, CV_EPARSE, L->path, line, "mtllib without a file name");
  for (char *q = all; *q; q++)
    if (*q == '\\') *q = '/';
  char *whole = cv__obj_join_path(L->dir, all);
  if (!whole) return cv_error_set(L->err, CV_ELIMIT, L->path, line, "mtllib path too long");
  struct stat st;
  /* Confinement first: stat must not tell whether a file outside exists. */
  int single = cv__scene_path_confined(L->s, all, whole, NULL, 0, "", NULL) == CV_OK &&
               stat(whole, &st) == 0;
  free(whole);
  char *cursor = all;
  for (;;) {
    char *name = single ? all : cv__obj_next_token(&cursor);
    if (!name || !*name) break;
    char *full = cv__obj_join_path(L->dir, name);
    if (!full) return cv_error_set(L->err, CV_ELIMIT, L->path, line, "mtllib path too long");
    char what[300];
    snprintf(what, sizeof what, "material library '%.256s'", name);
    int crc = cv__scene_path_confined(L->s, name, full, L->path, line, what, L->err);
    if (crc) {
      free(full);
      return crc;
    }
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

static int load_texture(cv__obj_loader *L, const cv__mtl_entry *e, const cv__mtl_tex *t, int srgb,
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
      return cv_error_set(L->err, (int)idx, e->file, t->line, "cannot add texture %s", t->path);
    if (cv__obj_grow((void **)&L->texs, &L->cap_tex, L->ntex + 1, sizeof *L->texs,
                     CV_SCENE_MAX_TEXTURES))
      return cv_error_set(L->err, CV_ENOMEM, e->file, t->line, "out of memory");
    char *path = cv__obj_dup_string(t->path);
    if (!path) return cv_error_set(L->err, CV_ENOMEM, e->file, t->line, "out of memory");
    L->texs[L->ntex++] = (cv__obj_tex_entry){path, srgb, (int32_t)idx};
    index = (int32_t)idx;
  }
  out->texture = index;
  memcpy(out->uv_transform, t->uv, sizeof t->uv);
  return 0;
}

/* MTL -> cv_material (see the cv_material comment in scene.h). */
int cv__mtl_make_material(cv__obj_loader *L, const char *name, const cv__mtl_entry *e,
                          cv_material *m) {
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
  if (e->map_kd.path && !mirror)
    rc = load_texture(L, e, &e->map_kd, 1, "map_Kd", &m->base_color_tex);
  if (!rc && e->map_ke.path) rc = load_texture(L, e, &e->map_ke, 1, "map_Ke", &m->emission_tex);
  if (!rc && e->norm.path) {
    rc = load_texture(L, e, &e->norm, 0, "norm", &m->normal_tex);
    m->normal_scale = e->norm.bm;
  }
  return rc;
}
