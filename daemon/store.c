/* store.c: the coordinator's sqlite database (cv_store.h): opening and
 * checking the file, the schema, one prepared statement per operation, and
 * nested transactions. */
#include "cv_store.h"

#include <errno.h>
#include <math.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* 'CVST' in the header's application_id: tells a converge database from
 * another program's sqlite file that happens to have user_version 1. */
#define APPLICATION_ID 0x43565354

/* Doubles are untyped columns (BLOB affinity): a REAL column stores a
 * double with an integral value as an integer, which turns -0.0 into 0.
 * WITHOUT ROWID on passes and units: their primary key is the table's only
 * b-tree, so a unit costs one insert, not a row plus an index entry. */
static const char schema_sql[] =
    "CREATE TABLE IF NOT EXISTS scenes("
    " hash TEXT PRIMARY KEY NOT NULL, entry TEXT, path TEXT, bytes INTEGER NOT NULL,"
    " name TEXT, created_ms INTEGER NOT NULL);"
    "CREATE TABLE IF NOT EXISTS jobs("
    " id INTEGER PRIMARY KEY AUTOINCREMENT, spec TEXT NOT NULL,"
    " state TEXT NOT NULL"
    "  CHECK(state IN ('queued','running','analysing','done','cancelled','failed')),"
    " spp_done INTEGER NOT NULL DEFAULT 0, planned_end INTEGER NOT NULL DEFAULT 0,"
    " stop_reason TEXT, error TEXT, created_ms INTEGER NOT NULL, finished_ms INTEGER);"
    /* A restart reads only the unfinished jobs, not the whole history. */
    "CREATE INDEX IF NOT EXISTS jobs_unfinished ON jobs(id)"
    " WHERE state IN ('queued','running','analysing');"
    "CREATE TABLE IF NOT EXISTS passes("
    " job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,"
    " pass INTEGER NOT NULL CHECK(pass >= 1), planned_end INTEGER NOT NULL,"
    " spp INTEGER NOT NULL, seconds, render_seconds, denoise_seconds, estimate_seconds,"
    " relmse, relmse_se, p90, p90_se, p95, p95_se, p99, p99_se, goal_value, goal_se,"
    " predicted_spp INTEGER NOT NULL,"
    " PRIMARY KEY(job_id, pass)) WITHOUT ROWID;"
    "CREATE TABLE IF NOT EXISTS workers("
    " id INTEGER PRIMARY KEY AUTOINCREMENT, name TEXT, peer TEXT, cores INTEGER NOT NULL,"
    " connected_ms INTEGER NOT NULL, disconnected_ms INTEGER,"
    " units_done INTEGER NOT NULL DEFAULT 0);"
    "CREATE TABLE IF NOT EXISTS units("
    " unit_id INTEGER NOT NULL,"
    " job_id INTEGER NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,"
    " worker INTEGER REFERENCES workers(id) ON DELETE SET NULL,"
    " x0 INTEGER NOT NULL, y0 INTEGER NOT NULL, w INTEGER NOT NULL, h INTEGER NOT NULL,"
    " spp_begin INTEGER NOT NULL, spp_end INTEGER NOT NULL, done_ms INTEGER NOT NULL,"
    " PRIMARY KEY(job_id, unit_id)) WITHOUT ROWID;";

#define JOB_COLUMNS \
  "id, spec, state, spp_done, planned_end, stop_reason, error, created_ms, finished_ms"
#define PASS_COLUMNS                                                                     \
  "pass, planned_end, spp, seconds, render_seconds, denoise_seconds, estimate_seconds, " \
  "relmse, relmse_se, p90, p90_se, p95, p95_se, p99, p99_se, goal_value, goal_se, "      \
  "predicted_spp"

enum {
  ST_BEGIN,
  ST_COMMIT,
  ST_ROLLBACK,
  ST_SAVEPOINT,
  ST_RELEASE,
  ST_ROLLBACK_TO,
  ST_SCENE_PUT,
  ST_SCENES,
  ST_JOB_INSERT,
  ST_JOB_UPDATE,
  ST_JOB_DELETE,
  ST_JOBS_ALL,
  ST_JOBS_UNFINISHED,
  ST_PASS_PUT,
  ST_PASSES,
  ST_UNIT_PUT,
  ST_UNITS_COUNT,
  ST_WORKER_CONNECTED,
  ST_WORKER_DISCONNECTED,
  ST_COUNT
};

/* ON CONFLICT .. DO NOTHING rather than INSERT OR IGNORE: only a repeated
 * key is skipped; a NULL or out-of-range value still fails. */
static const char *const statement_sql[ST_COUNT] = {
    [ST_BEGIN] = "BEGIN IMMEDIATE",
    [ST_COMMIT] = "COMMIT",
    [ST_ROLLBACK] = "ROLLBACK",
    /* One name serves every depth: RELEASE and ROLLBACK TO act on the
     * innermost savepoint of that name. */
    [ST_SAVEPOINT] = "SAVEPOINT cv_nested",
    [ST_RELEASE] = "RELEASE cv_nested",
    [ST_ROLLBACK_TO] = "ROLLBACK TO cv_nested",
    [ST_SCENE_PUT] =
        "INSERT INTO scenes(hash, entry, path, bytes, name, created_ms)"
        " VALUES(?, ?, ?, ?, ?, ?) ON CONFLICT(hash) DO NOTHING",
    [ST_SCENES] = "SELECT hash, entry, path, bytes, name, created_ms FROM scenes ORDER BY rowid",
    [ST_JOB_INSERT] = "INSERT INTO jobs(spec, state, created_ms) VALUES(?, ?, ?)",
    [ST_JOB_UPDATE] =
        "UPDATE jobs SET state = ?, spp_done = ?, planned_end = ?,"
        " stop_reason = ?, error = ?, finished_ms = ? WHERE id = ?",
    [ST_JOB_DELETE] = "DELETE FROM jobs WHERE id = ?",
    [ST_JOBS_ALL] = "SELECT " JOB_COLUMNS " FROM jobs ORDER BY id",
    [ST_JOBS_UNFINISHED] = "SELECT " JOB_COLUMNS
                           " FROM jobs"
                           " WHERE state IN ('queued','running','analysing') ORDER BY id",
    [ST_PASS_PUT] = "INSERT INTO passes(job_id, " PASS_COLUMNS
                    ") VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
                    " ON CONFLICT(job_id, pass) DO UPDATE SET"
                    " planned_end = excluded.planned_end, spp = excluded.spp,"
                    " seconds = excluded.seconds, render_seconds = excluded.render_seconds,"
                    " denoise_seconds = excluded.denoise_seconds,"
                    " estimate_seconds = excluded.estimate_seconds, relmse = excluded.relmse,"
                    " relmse_se = excluded.relmse_se, p90 = excluded.p90,"
                    " p90_se = excluded.p90_se, p95 = excluded.p95, p95_se = excluded.p95_se,"
                    " p99 = excluded.p99, p99_se = excluded.p99_se,"
                    " goal_value = excluded.goal_value, goal_se = excluded.goal_se,"
                    " predicted_spp = excluded.predicted_spp",
    [ST_PASSES] = "SELECT " PASS_COLUMNS " FROM passes WHERE job_id = ? ORDER BY pass",
    [ST_UNIT_PUT] =
        "INSERT INTO units(unit_id, job_id, worker, x0, y0, w, h, spp_begin,"
        " spp_end, done_ms) VALUES(?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
        " ON CONFLICT(job_id, unit_id) DO NOTHING",
    [ST_UNITS_COUNT] = "SELECT count(*) FROM units WHERE job_id = ?",
    [ST_WORKER_CONNECTED] =
        "INSERT INTO workers(name, peer, cores, connected_ms)"
        " VALUES(?, ?, ?, ?)",
    [ST_WORKER_DISCONNECTED] =
        "UPDATE workers SET disconnected_ms = ?, units_done = ?"
        " WHERE id = ?",
};

struct cv_store {
  sqlite3 *db;
  char *path;
  int depth; /* open transactions: 1 = BEGIN, more = savepoints inside it */
  sqlite3_stmt *st[ST_COUNT];
};

static int code_of(int rc) {
  if (rc == SQLITE_CONSTRAINT_FOREIGNKEY) return CV_ENOTFOUND;
  switch (rc & 0xff) {
    case SQLITE_NOMEM:
      return CV_ENOMEM;
    case SQLITE_NOTADB:
    case SQLITE_CORRUPT:
      return CV_EPARSE;
    case SQLITE_CANTOPEN:
    case SQLITE_IOERR:
    case SQLITE_FULL:
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_READONLY:
    case SQLITE_PERM:
    case SQLITE_PROTOCOL:
      return CV_EIO;
    case SQLITE_CONSTRAINT:
    case SQLITE_MISMATCH:
      return CV_EINVAL;
    case SQLITE_TOOBIG:
      return CV_ELIMIT;
    default:
      return CV_EINTERNAL;
  }
}

static int fail(cv_store *s, int rc, const char *what, cv_error *err) {
  return cv_error_set(err, code_of(rc), s->path, 0, "%s: %s", what, sqlite3_errmsg(s->db));
}

static int check_u64(cv_store *s, uint64_t v, const char *what, cv_error *err) {
  if (v <= (uint64_t)INT64_MAX) return CV_OK;
  return cv_error_set(err, CV_EINVAL, s->path, 0, "%s %llu is above the largest storable %lld",
                      what, (unsigned long long)v, (long long)INT64_MAX);
}

/* Binds parameters 1, 2, ... in turn, keeping the first failure, so a
 * statement's binds read as a list and are checked once. */
typedef struct binder {
  sqlite3_stmt *st;
  int index;
  int rc;
} binder;

static binder bind_start(cv_store *s, int which) {
  binder b = {s->st[which], 0, SQLITE_OK};
  return b;
}

static void keep(binder *b, int rc) {
  if (b->rc == SQLITE_OK) b->rc = rc;
}

static void bind_i64(binder *b, int64_t v) { keep(b, sqlite3_bind_int64(b->st, ++b->index, v)); }

/* 0 is "none" in the API and NULL in the table. */
static void bind_i64_or_null(binder *b, int64_t v) {
  keep(b, v ? sqlite3_bind_int64(b->st, ++b->index, v) : sqlite3_bind_null(b->st, ++b->index));
}

/* SQLITE_STATIC: the caller's string outlives the step that follows. */
static void bind_text(binder *b, const char *v) {
  keep(b, v ? sqlite3_bind_text(b->st, ++b->index, v, -1, SQLITE_STATIC)
            : sqlite3_bind_null(b->st, ++b->index));
}

/* NaN as NULL, explicitly: sqlite would do the same, but saying so keeps
 * the read side (NULL -> NaN) honest. */
static void bind_double(binder *b, double v) {
  keep(b,
       isnan(v) ? sqlite3_bind_null(b->st, ++b->index) : sqlite3_bind_double(b->st, ++b->index, v));
}

static void finish(sqlite3_stmt *st) {
  /* reset only repeats the step's result, which the caller has handled. */
  sqlite3_reset(st);
  sqlite3_clear_bindings(st);
}

/* Steps a bound statement that returns no rows, then resets it. */
static int run(cv_store *s, binder *b, const char *what, cv_error *err) {
  int rc = b->rc == SQLITE_OK ? sqlite3_step(b->st) : b->rc;
  int out = rc == SQLITE_DONE ? CV_OK : fail(s, rc, what, err);
  finish(b->st);
  return out;
}

static int run_plain(cv_store *s, int which, const char *what, cv_error *err) {
  binder b = bind_start(s, which);
  return run(s, &b, what, err);
}

/* A walk's statement that is mid-walk was started again from a callback:
 * resetting it would restart the outer walk. */
static int walk_start(cv_store *s, int which, const char *what, cv_error *err) {
  if (!sqlite3_stmt_busy(s->st[which])) return CV_OK;
  return cv_error_set(err, CV_EINVAL, s->path, 0, "%s: called again from its own callback", what);
}

static const char *column_text(sqlite3_stmt *st, int i) {
  return (const char *)sqlite3_column_text(st, i);
}

static double column_double(sqlite3_stmt *st, int i) {
  return sqlite3_column_type(st, i) == SQLITE_NULL ? NAN : sqlite3_column_double(st, i);
}

/* ---- transactions ---- */

static int tx_begin(cv_store *s, cv_error *err) {
  /* sqlite rolls a whole transaction back on some errors (I/O, full disk,
   * out of memory): a savepoint now would start a new one that the outer
   * level never meant to commit on its own. */
  if (s->depth > 0 && sqlite3_get_autocommit(s->db))
    return cv_error_set(err, CV_EIO, s->path, 0,
                        "the enclosing transaction was rolled back after an earlier error");
  int rc = run_plain(s, s->depth ? ST_SAVEPOINT : ST_BEGIN, "cannot begin a transaction", err);
  if (rc == CV_OK) s->depth++;
  return rc;
}

/* Ends the innermost transaction: commits if result is 0, else rolls back
 * and returns result. */
static int tx_end(cv_store *s, int result, cv_error *err) {
  int depth = s->depth--;
  if (sqlite3_get_autocommit(s->db)) {
    /* Already rolled back by sqlite, savepoints and all. */
    if (result != CV_OK) return result;
    return cv_error_set(err, CV_EIO, s->path, 0,
                        "the transaction was rolled back after an earlier error");
  }
  if (result == CV_OK) {
    result = run_plain(s, depth > 1 ? ST_RELEASE : ST_COMMIT, "cannot commit", err);
    if (result == CV_OK) return CV_OK;
    if (sqlite3_get_autocommit(s->db)) return result;
  }
  if (depth > 1) {
    /* ROLLBACK TO keeps the savepoint open: RELEASE pops it. */
    if (run_plain(s, ST_ROLLBACK_TO, "cannot roll back", err) == CV_OK)
      run_plain(s, ST_RELEASE, "cannot roll back", err);
  } else {
    run_plain(s, ST_ROLLBACK, "cannot roll back", err);
  }
  return result;
}

int cv_store_transaction(cv_store *s, int (*fn)(void *user, cv_error *err), void *user,
                         cv_error *err) {
  if (!s || !fn) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no function");
  int rc = tx_begin(s, err);
  if (rc != CV_OK) return rc;
  return tx_end(s, fn(user, err), err);
}

/* ---- opening ---- */

/* Runs one pragma that returns one integer. */
static int pragma_int(cv_store *s, const char *sql, int64_t *value, const char *what,
                      cv_error *err) {
  sqlite3_stmt *st;
  int rc = sqlite3_prepare_v2(s->db, sql, -1, &st, NULL);
  if (rc != SQLITE_OK) return fail(s, rc, what, err);
  rc = sqlite3_step(st);
  int out = CV_OK;
  if (rc == SQLITE_ROW)
    *value = sqlite3_column_int64(st, 0);
  else if (rc == SQLITE_DONE)
    out =
        cv_error_set(err, CV_EUNSUPPORTED, s->path, 0, "%s: this sqlite does not support it", what);
  else
    out = fail(s, rc, what, err);
  sqlite3_finalize(st);
  return out;
}

static int exec_sql(cv_store *s, const char *sql, const char *what, cv_error *err) {
  int rc = sqlite3_exec(s->db, sql, NULL, NULL, NULL);
  return rc == SQLITE_OK ? CV_OK : fail(s, rc, what, err);
}

/* Refuses a file another program or a newer converge wrote. */
static int check_header(cv_store *s, int64_t version, cv_error *err) {
  int64_t app_id = 0, tables = 0;
  int rc = pragma_int(s, "PRAGMA application_id", &app_id, "cannot read the application id", err);
  if (rc != CV_OK) return rc;
  if (version == 0) {
    /* No schema version yet: only a database with nothing in it is ours to
     * fill (our schema is created whole, in one transaction). */
    rc =
        pragma_int(s, "SELECT count(*) FROM sqlite_master", &tables, "cannot read the schema", err);
    if (rc != CV_OK) return rc;
    if (tables > 0)
      return cv_error_set(err, CV_EUNSUPPORTED, s->path, 0,
                          "not a converge database: it holds %lld tables but no schema version",
                          (long long)tables);
    return CV_OK;
  }
  if (app_id != APPLICATION_ID)
    return cv_error_set(err, CV_EUNSUPPORTED, s->path, 0,
                        "not a converge database (application_id 0x%08llx)",
                        (unsigned long long)app_id);
  if (version > CV_STORE_SCHEMA_VERSION)
    return cv_error_set(err, CV_EUNSUPPORTED, s->path, 0,
                        "schema version %lld is newer than this converge's %d: the database was "
                        "written by a newer converge",
                        (long long)version, CV_STORE_SCHEMA_VERSION);
  if (version < 0)
    return cv_error_set(err, CV_EUNSUPPORTED, s->path, 0, "unknown schema version %lld",
                        (long long)version);
  return CV_OK;
}

/* Creates the tables if the file has none; another process may have done so
 * between our first look and the write lock, hence the second look. */
static int create_schema(cv_store *s, cv_error *err) {
  /* Plain SQL, not tx_begin: the kept statements are prepared once the
   * tables exist. */
  int rc = exec_sql(s, "BEGIN IMMEDIATE", "cannot begin a transaction", err);
  if (rc != CV_OK) return rc;
  int64_t version = 0;
  rc = pragma_int(s, "PRAGMA user_version", &version, "cannot read the schema version", err);
  if (rc == CV_OK) rc = check_header(s, version, err);
  if (rc == CV_OK && version == 0) {
    char pragmas[128];
    snprintf(pragmas, sizeof pragmas, "PRAGMA application_id = %d; PRAGMA user_version = %d;",
             APPLICATION_ID, CV_STORE_SCHEMA_VERSION);
    rc = exec_sql(s, schema_sql, "cannot create the tables", err);
    if (rc == CV_OK) rc = exec_sql(s, pragmas, "cannot set the schema version", err);
  }
  if (rc == CV_OK) rc = exec_sql(s, "COMMIT", "cannot commit the tables", err);
  if (rc != CV_OK && !sqlite3_get_autocommit(s->db))
    exec_sql(s, "ROLLBACK", "cannot roll back the tables", err);
  return rc;
}

static int configure(cv_store *s, cv_error *err) {
  /* The first read of the file: a file that is not a database fails here,
   * before anything is written to it. */
  int64_t version = 0;
  int rc = pragma_int(s, "PRAGMA user_version", &version, "cannot read the database", err);
  if (rc == CV_OK) rc = check_header(s, version, err);
  if (rc != CV_OK) return rc;

  /* WAL: readers never block the writer, and a commit appends to the log
   * instead of rewriting pages through a rollback journal. */
  sqlite3_stmt *st;
  rc = sqlite3_prepare_v2(s->db, "PRAGMA journal_mode = WAL", -1, &st, NULL);
  if (rc != SQLITE_OK) return fail(s, rc, "cannot set the journal mode", err);
  rc = sqlite3_step(st);
  if (rc == SQLITE_ROW) {
    const char *mode = column_text(st, 0);
    int in_memory = strcmp(s->path, ":memory:") == 0;
    if (!mode || strcmp(mode, in_memory ? "memory" : "wal") != 0)
      rc = cv_error_set(err, CV_EIO, s->path, 0, "cannot use WAL: the journal mode stays %s",
                        mode ? mode : "unknown");
    else
      rc = CV_OK;
  } else {
    rc = fail(s, rc, "cannot set the journal mode", err);
  }
  sqlite3_finalize(st);
  if (rc != CV_OK) return rc;

  /* synchronous=NORMAL with WAL syncs the log at checkpoints, not at every
   * commit: a crash of the process loses nothing committed (the log is in
   * the OS's hands), a power loss or OS crash may lose the last committed
   * transactions but never corrupts the file. The coordinator re-renders a
   * lost unit or pass; an fsync per unit batch would cost more than that. */
  rc = exec_sql(s, "PRAGMA synchronous = NORMAL", "cannot set synchronous", err);
  /* foreign_keys is per connection, off by default, and ignored inside a
   * transaction: set it before the schema transaction, and check it took. */
  if (rc == CV_OK) rc = exec_sql(s, "PRAGMA foreign_keys = ON", "cannot enable foreign keys", err);
  int64_t fk = 0;
  if (rc == CV_OK) rc = pragma_int(s, "PRAGMA foreign_keys", &fk, "cannot read foreign_keys", err);
  if (rc == CV_OK && fk != 1)
    rc =
        cv_error_set(err, CV_EUNSUPPORTED, s->path, 0, "this sqlite does not enforce foreign keys");
  if (rc == CV_OK && version == 0) rc = create_schema(s, err);
  return rc;
}

/* sqlite takes a file shorter than one page for an empty database and
 * writes over it, so a small file of another kind given by mistake would be
 * lost: anything non-empty must start with sqlite's header. */
static int check_magic(const char *path, cv_error *err) {
  static const char magic[16] = "SQLite format 3"; /* and its NUL */
  if (strcmp(path, ":memory:") == 0) return CV_OK;
  FILE *f = fopen(path, "rb");
  if (!f) return CV_OK; /* absent: sqlite creates it; unopenable: sqlite says why */
  char head[sizeof magic];
  size_t n = fread(head, 1, sizeof head, f);
  int read_errno = ferror(f) ? errno : 0;
  fclose(f);
  if (read_errno)
    return cv_error_set(err, CV_EIO, path, 0, "cannot read the file: %s", strerror(read_errno));
  if (n > 0 && (n < sizeof magic || memcmp(head, magic, sizeof magic) != 0))
    return cv_error_set(err, CV_EPARSE, path, 0,
                        "not a sqlite database (the file does not start with sqlite's header)");
  return CV_OK;
}

int cv_store_open(const char *path, cv_store **out, cv_error *err) {
  if (!out) return cv_error_set(err, CV_EINVAL, "store", 0, "no output pointer");
  *out = NULL;
  if (!path || !path[0]) return cv_error_set(err, CV_EINVAL, "store", 0, "no database path");
  int rc = check_magic(path, err);
  if (rc != CV_OK) return rc;
  cv_store *s = calloc(1, sizeof *s);
  if (!s || !(s->path = strdup(path))) {
    free(s);
    return cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
  }
  rc = sqlite3_open_v2(path, &s->db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, NULL);
  if (rc != SQLITE_OK) {
    int code = s->db ? fail(s, rc, "cannot open the database", err)
                     : cv_error_set(err, CV_ENOMEM, path, 0, "out of memory");
    cv_store_close(s);
    return code;
  }
  sqlite3_extended_result_codes(s->db, 1);
  /* Another connection (an operator's sqlite3 shell, a second reader) may
   * hold the write lock briefly: wait for it rather than fail a commit. */
  sqlite3_busy_timeout(s->db, 5000);
  rc = configure(s, err);
  for (int i = 0; rc == CV_OK && i < ST_COUNT; i++) {
    int r =
        sqlite3_prepare_v3(s->db, statement_sql[i], -1, SQLITE_PREPARE_PERSISTENT, &s->st[i], NULL);
    if (r != SQLITE_OK) rc = fail(s, r, "cannot prepare a statement", err);
  }
  if (rc != CV_OK) {
    cv_store_close(s);
    return rc;
  }
  *out = s;
  return CV_OK;
}

void cv_store_close(cv_store *s) {
  if (!s) return;
  for (int i = 0; i < ST_COUNT; i++) sqlite3_finalize(s->st[i]);
  /* Every statement is finalized, so close cannot be refused; it rolls back
   * an open transaction and checkpoints the log. */
  sqlite3_close(s->db);
  free(s->path);
  free(s);
}

/* ---- scenes ---- */

int cv_store_scene_put(cv_store *s, const cv_store_scene *scene, cv_error *err) {
  if (!s || !scene || !scene->hash_hex || !scene->hash_hex[0])
    return cv_error_set(err, CV_EINVAL, s ? s->path : "store", 0, "no store, scene or hash");
  int rc = check_u64(s, scene->bytes, "scene size", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_SCENE_PUT);
  bind_text(&b, scene->hash_hex);
  bind_text(&b, scene->entry);
  bind_text(&b, scene->path);
  bind_i64(&b, (int64_t)scene->bytes);
  bind_text(&b, scene->name);
  bind_i64(&b, scene->created_ms);
  return run(s, &b, "cannot record the scene", err);
}

int cv_store_scenes_each(cv_store *s, cv_store_scene_cb cb, void *user, cv_error *err) {
  if (!s || !cb) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no callback");
  int rc = walk_start(s, ST_SCENES, "cv_store_scenes_each", err);
  if (rc != CV_OK) return rc;
  sqlite3_stmt *st = s->st[ST_SCENES];
  for (;;) {
    int r = sqlite3_step(st);
    if (r == SQLITE_DONE) break;
    if (r != SQLITE_ROW) {
      rc = fail(s, r, "cannot read the scenes", err);
      break;
    }
    cv_store_scene scene = {
        .hash_hex = column_text(st, 0),
        .entry = column_text(st, 1),
        .path = column_text(st, 2),
        .bytes = (uint64_t)sqlite3_column_int64(st, 3),
        .name = column_text(st, 4),
        .created_ms = sqlite3_column_int64(st, 5),
    };
    if ((rc = cb(user, &scene)) != 0) break;
  }
  finish(st);
  return rc;
}

/* ---- jobs ---- */

static int check_state(cv_store *s, const char *state, cv_error *err) {
  static const char *const states[] = {"queued", "running",   "analysing",
                                       "done",   "cancelled", "failed"};
  if (!state) return cv_error_set(err, CV_EINVAL, s->path, 0, "no job state");
  for (size_t i = 0; i < sizeof states / sizeof states[0]; i++)
    if (strcmp(state, states[i]) == 0) return CV_OK;
  return cv_error_set(err, CV_EINVAL, s->path, 0, "unknown job state \"%s\"", state);
}

int cv_store_job_insert(cv_store *s, const char *spec_json, const char *state, int64_t created_ms,
                        uint64_t *id, cv_error *err) {
  if (!s || !spec_json || !id)
    return cv_error_set(err, CV_EINVAL, s ? s->path : "store", 0, "no store, spec or id pointer");
  int rc = check_state(s, state, err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_JOB_INSERT);
  bind_text(&b, spec_json);
  bind_text(&b, state);
  bind_i64(&b, created_ms);
  rc = run(s, &b, "cannot record the job", err);
  if (rc == CV_OK) *id = (uint64_t)sqlite3_last_insert_rowid(s->db);
  return rc;
}

int cv_store_job_update(cv_store *s, const cv_store_job *job, cv_error *err) {
  if (!s || !job) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no job");
  int rc = check_state(s, job->state, err);
  if (rc == CV_OK) rc = check_u64(s, job->id, "job id", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_JOB_UPDATE);
  bind_text(&b, job->state);
  bind_i64(&b, job->spp_done);
  bind_i64(&b, job->planned_end);
  bind_text(&b, job->stop_reason);
  bind_text(&b, job->error);
  bind_i64_or_null(&b, job->finished_ms);
  bind_i64(&b, (int64_t)job->id);
  rc = run(s, &b, "cannot update the job", err);
  if (rc == CV_OK && sqlite3_changes(s->db) == 0)
    rc = cv_error_set(err, CV_ENOTFOUND, s->path, 0, "no job %llu", (unsigned long long)job->id);
  return rc;
}

int cv_store_job_delete(cv_store *s, uint64_t id, cv_error *err) {
  if (!s) return cv_error_set(err, CV_EINVAL, "store", 0, "no store");
  int rc = check_u64(s, id, "job id", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_JOB_DELETE);
  bind_i64(&b, (int64_t)id);
  rc = run(s, &b, "cannot delete the job", err);
  if (rc == CV_OK && sqlite3_changes(s->db) == 0)
    rc = cv_error_set(err, CV_ENOTFOUND, s->path, 0, "no job %llu", (unsigned long long)id);
  return rc;
}

int cv_store_jobs_each(cv_store *s, int unfinished_only, cv_store_job_cb cb, void *user,
                       cv_error *err) {
  if (!s || !cb) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no callback");
  int which = unfinished_only ? ST_JOBS_UNFINISHED : ST_JOBS_ALL;
  int rc = walk_start(s, which, "cv_store_jobs_each", err);
  if (rc != CV_OK) return rc;
  sqlite3_stmt *st = s->st[which];
  for (;;) {
    int r = sqlite3_step(st);
    if (r == SQLITE_DONE) break;
    if (r != SQLITE_ROW) {
      rc = fail(s, r, "cannot read the jobs", err);
      break;
    }
    cv_store_job job = {
        .id = (uint64_t)sqlite3_column_int64(st, 0),
        .spec_json = column_text(st, 1),
        .state = column_text(st, 2),
        .spp_done = (uint32_t)sqlite3_column_int64(st, 3),
        .planned_end = (uint32_t)sqlite3_column_int64(st, 4),
        .stop_reason = column_text(st, 5),
        .error = column_text(st, 6),
        .created_ms = sqlite3_column_int64(st, 7),
        .finished_ms = sqlite3_column_int64(st, 8), /* NULL reads as 0 */
    };
    if ((rc = cb(user, &job)) != 0) break;
  }
  finish(st);
  return rc;
}

/* ---- passes ---- */

int cv_store_pass_put(cv_store *s, uint64_t job_id, uint32_t pass, uint32_t planned_end,
                      const cv_pass_record *r, cv_error *err) {
  if (!s || !r) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no record");
  if (pass == 0) return cv_error_set(err, CV_EINVAL, s->path, 0, "pass numbers start at 1");
  int rc = check_u64(s, job_id, "job id", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_PASS_PUT);
  bind_i64(&b, (int64_t)job_id);
  bind_i64(&b, pass);
  bind_i64(&b, planned_end);
  bind_i64(&b, r->spp);
  bind_double(&b, r->seconds);
  bind_double(&b, r->render_seconds);
  bind_double(&b, r->denoise_seconds);
  bind_double(&b, r->estimate_seconds);
  bind_double(&b, r->relmse);
  bind_double(&b, r->relmse_se);
  bind_double(&b, r->p90);
  bind_double(&b, r->p90_se);
  bind_double(&b, r->p95);
  bind_double(&b, r->p95_se);
  bind_double(&b, r->p99);
  bind_double(&b, r->p99_se);
  bind_double(&b, r->goal_value);
  bind_double(&b, r->goal_se);
  bind_i64(&b, r->predicted_spp);
  int step = b.rc == SQLITE_OK ? sqlite3_step(b.st) : b.rc;
  if (step == SQLITE_CONSTRAINT_FOREIGNKEY)
    rc = cv_error_set(err, CV_ENOTFOUND, s->path, 0, "cannot record pass %u: no job %llu", pass,
                      (unsigned long long)job_id);
  else if (step != SQLITE_DONE)
    rc = fail(s, step, "cannot record the pass", err);
  finish(b.st);
  return rc;
}

int cv_store_passes_each(cv_store *s, uint64_t job_id, cv_store_pass_cb cb, void *user,
                         cv_error *err) {
  if (!s || !cb) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no callback");
  int rc = walk_start(s, ST_PASSES, "cv_store_passes_each", err);
  if (rc == CV_OK) rc = check_u64(s, job_id, "job id", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_PASSES);
  bind_i64(&b, (int64_t)job_id);
  sqlite3_stmt *st = b.st;
  for (;;) {
    int r = b.rc == SQLITE_OK ? sqlite3_step(st) : b.rc;
    if (r == SQLITE_DONE) break;
    if (r != SQLITE_ROW) {
      rc = fail(s, r, "cannot read the passes", err);
      break;
    }
    cv_pass_record rec = {
        .spp = (uint32_t)sqlite3_column_int64(st, 2),
        .seconds = column_double(st, 3),
        .render_seconds = column_double(st, 4),
        .denoise_seconds = column_double(st, 5),
        .estimate_seconds = column_double(st, 6),
        .relmse = column_double(st, 7),
        .relmse_se = column_double(st, 8),
        .p90 = column_double(st, 9),
        .p90_se = column_double(st, 10),
        .p95 = column_double(st, 11),
        .p95_se = column_double(st, 12),
        .p99 = column_double(st, 13),
        .p99_se = column_double(st, 14),
        .goal_value = column_double(st, 15),
        .goal_se = column_double(st, 16),
        .predicted_spp = (uint32_t)sqlite3_column_int64(st, 17),
    };
    rc = cb(user, (uint32_t)sqlite3_column_int64(st, 0), (uint32_t)sqlite3_column_int64(st, 1),
            &rec);
    if (rc != 0) break;
  }
  finish(st);
  return rc;
}

/* ---- units ---- */

static int put_unit(cv_store *s, const cv_store_unit *u, cv_error *err) {
  int rc = check_u64(s, u->unit_id, "unit id", err);
  if (rc == CV_OK) rc = check_u64(s, u->job_id, "job id", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_UNIT_PUT);
  bind_i64(&b, (int64_t)u->unit_id);
  bind_i64(&b, (int64_t)u->job_id);
  bind_i64_or_null(&b, u->worker);
  bind_i64(&b, u->x0);
  bind_i64(&b, u->y0);
  bind_i64(&b, u->w);
  bind_i64(&b, u->h);
  bind_i64(&b, u->spp_begin);
  bind_i64(&b, u->spp_end);
  bind_i64(&b, u->done_ms);
  int r = b.rc == SQLITE_OK ? sqlite3_step(b.st) : b.rc;
  if (r == SQLITE_CONSTRAINT_FOREIGNKEY)
    rc = cv_error_set(
        err, CV_ENOTFOUND, s->path, 0, "cannot record unit %llu: no job %llu or no worker row %lld",
        (unsigned long long)u->unit_id, (unsigned long long)u->job_id, (long long)u->worker);
  else if (r != SQLITE_DONE)
    rc = fail(s, r, "cannot record a unit", err);
  finish(b.st);
  return rc;
}

int cv_store_units_put(cv_store *s, const cv_store_unit *units, size_t count, cv_error *err) {
  if (!s || (!units && count))
    return cv_error_set(err, CV_EINVAL, s ? s->path : "store", 0, "no store or no units");
  if (count == 0) return CV_OK;
  int rc = tx_begin(s, err);
  if (rc != CV_OK) return rc;
  for (size_t i = 0; rc == CV_OK && i < count; i++) rc = put_unit(s, &units[i], err);
  return tx_end(s, rc, err);
}

int cv_store_units_count(cv_store *s, uint64_t job_id, uint64_t *count, cv_error *err) {
  if (!s || !count) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no count");
  int rc = check_u64(s, job_id, "job id", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_UNITS_COUNT);
  bind_i64(&b, (int64_t)job_id);
  int r = b.rc == SQLITE_OK ? sqlite3_step(b.st) : b.rc;
  if (r == SQLITE_ROW)
    *count = (uint64_t)sqlite3_column_int64(b.st, 0);
  else
    rc = fail(s, r, "cannot count the units", err);
  finish(b.st);
  return rc;
}

/* ---- workers ---- */

int cv_store_worker_connected(cv_store *s, const char *name, const char *peer, uint32_t cores,
                              int64_t connected_ms, int64_t *row, cv_error *err) {
  if (!s || !row) return cv_error_set(err, CV_EINVAL, "store", 0, "no store or no row pointer");
  binder b = bind_start(s, ST_WORKER_CONNECTED);
  bind_text(&b, name);
  bind_text(&b, peer);
  bind_i64(&b, cores);
  bind_i64(&b, connected_ms);
  int rc = run(s, &b, "cannot record the worker", err);
  if (rc == CV_OK) *row = sqlite3_last_insert_rowid(s->db);
  return rc;
}

int cv_store_worker_disconnected(cv_store *s, int64_t row, int64_t disconnected_ms,
                                 uint64_t units_done, cv_error *err) {
  if (!s) return cv_error_set(err, CV_EINVAL, "store", 0, "no store");
  int rc = check_u64(s, units_done, "units done", err);
  if (rc != CV_OK) return rc;
  binder b = bind_start(s, ST_WORKER_DISCONNECTED);
  bind_i64(&b, disconnected_ms);
  bind_i64(&b, (int64_t)units_done);
  bind_i64(&b, row);
  rc = run(s, &b, "cannot record the worker's disconnection", err);
  if (rc == CV_OK && sqlite3_changes(s->db) == 0)
    rc = cv_error_set(err, CV_ENOTFOUND, s->path, 0, "no worker row %lld", (long long)row);
  return rc;
}
