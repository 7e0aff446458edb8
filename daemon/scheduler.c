/* scheduler.c: the work-unit scheduler of cv_scheduler.h.
 *
 * A job's current pass keeps one small state record per unit, in an array
 * indexed by (unit_id - the pass's first id); a unit's geometry is computed
 * from that index, never stored. Pending units are found without scanning:
 * a cursor over units never handed out, plus a min-heap of units handed back
 * (always below the cursor, so the heap goes first and "lowest id first"
 * holds). Leased units sit in one min-heap by deadline, so expire touches
 * only what expired, and in their worker's holdings, so worker_lost touches
 * only what the worker holds. Both record the unit's position in it, so a
 * unit leaves either in O(log L) / O(1) when it completes. Unit ids map to
 * (job, pass) through a table of id ranges, one per pass of a live job,
 * sorted because ids only grow: a binary search. */
#include "cv_scheduler.h"

#include "cv_array.h"

#include <stdlib.h>
#include <string.h>

enum { UNIT_PENDING = 0, UNIT_LEASED = 1, UNIT_DONE = 2 };

typedef struct job job;

typedef struct unit_state {
  uint64_t holder;    /* worker id while leased, else 0 */
  uint32_t lease_pos; /* index in the lease heap while leased */
  uint32_t hold_pos;  /* index in the holder's holdings while leased */
  uint8_t state;
} unit_state;

typedef struct unit_ref {
  job *j;
  uint32_t idx;
} unit_ref;

typedef struct lease {
  uint64_t deadline;
  job *j;
  uint32_t idx;
} lease;

struct job {
  uint64_t id;
  int priority;
  uint32_t width, height, tile, spu, tiles_x, tiles_y;
  int has_pass;
  uint32_t pass, spp_begin, spp_end, ranges; /* ranges: sample ranges per tile */
  uint64_t first_id;
  uint32_t n;
  unit_state *units;
  uint32_t cursor;
  /* Capacity n: a unit enters only on leased -> pending and leaves on the
   * way back, and a completed one never returns, so it never overflows and
   * handing units back needs no allocation. Completed entries are skipped
   * when popped. */
  uint32_t *requeue;
  uint32_t requeue_len;
  size_t pending, leased, done;
  uint64_t reassigned, duplicates;
  uint64_t served; /* tick of the last unit handed out: the round-robin among equals */
  /* Workers that get none of its units (cv_scheduler_exclude): a handful at
   * most, the workers that could not render it, so a scan serves. */
  uint64_t *excluded;
  size_t nexcluded, excluded_cap;
};

typedef struct id_range {
  uint64_t first_id;
  uint32_t count;
  job *j;
} id_range;

typedef struct worker {
  uint64_t id;
  unit_ref *held;
  size_t len, cap;
} worker;

struct cv_scheduler {
  uint32_t lease_ms;
  uint64_t next_unit_id;
  uint64_t tick;
  job **jobs; /* in the order added: the tie-break among equal priority and tick */
  size_t njobs, jobs_cap;
  id_range *ranges;
  size_t nranges, ranges_cap;
  worker *workers; /* sorted by id; a worker is here only while it holds units */
  size_t nworkers, workers_cap;
  lease *leases; /* min-heap by deadline */
  size_t nleases, leases_cap;
};

/* ---- lookups ---- */

static job *find_job(const cv_scheduler *s, uint64_t job_id, size_t *index) {
  for (size_t i = 0; i < s->njobs; i++) {
    if (s->jobs[i]->id == job_id) {
      if (index) *index = i;
      return s->jobs[i];
    }
  }
  return NULL;
}

static const id_range *find_range(const cv_scheduler *s, uint64_t unit_id) {
  size_t lo = 0, hi = s->nranges; /* the last range with first_id <= unit_id */
  while (lo < hi) {
    size_t mid = lo + (hi - lo) / 2;
    if (s->ranges[mid].first_id <= unit_id)
      lo = mid + 1;
    else
      hi = mid;
  }
  if (lo == 0) return NULL;
  const id_range *r = &s->ranges[lo - 1];
  return unit_id - r->first_id < r->count ? r : NULL;
}

/* The unit's job and index if it belongs to a live job's current pass;
 * *old_pass says it belongs to an earlier pass of a live job. */
static job *find_unit(const cv_scheduler *s, uint64_t unit_id, uint32_t *idx, int *old_pass) {
  *old_pass = 0;
  const id_range *r = find_range(s, unit_id);
  if (!r) return NULL;
  if (r->first_id != r->j->first_id) {
    *old_pass = 1;
    return r->j;
  }
  *idx = (uint32_t)(unit_id - r->first_id);
  return r->j;
}

/* The index of worker id in s->workers, or where it would go (*found 0). */
static size_t find_worker(const cv_scheduler *s, uint64_t id, int *found) {
  size_t lo = 0, hi = s->nworkers;
  while (lo < hi) {
    size_t mid = lo + (hi - lo) / 2;
    if (s->workers[mid].id < id)
      lo = mid + 1;
    else
      hi = mid;
  }
  *found = lo < s->nworkers && s->workers[lo].id == id;
  return lo;
}

static void fill_unit(const job *j, uint32_t idx, cv_unit *out) {
  uint32_t t = idx / j->ranges, r = idx % j->ranges;
  uint32_t tx = t % j->tiles_x, ty = t / j->tiles_x;
  out->unit_id = j->first_id + idx;
  out->job_id = j->id;
  out->pass = j->pass;
  out->x0 = tx * j->tile;
  out->y0 = ty * j->tile;
  out->tile_w = j->width - out->x0 < j->tile ? j->width - out->x0 : j->tile;
  out->tile_h = j->height - out->y0 < j->tile ? j->height - out->y0 : j->tile;
  out->spp_begin = j->spp_begin + r * j->spu;
  out->spp_end = j->spp_end - out->spp_begin < j->spu ? j->spp_end : out->spp_begin + j->spu;
  out->holder = j->units[idx].state == UNIT_LEASED ? j->units[idx].holder : 0;
}

/* ---- the lease heap ---- */

static void lease_put(cv_scheduler *s, size_t pos, lease e) {
  s->leases[pos] = e;
  e.j->units[e.idx].lease_pos = (uint32_t)pos;
}

static void lease_sift_up(cv_scheduler *s, size_t pos) {
  lease e = s->leases[pos];
  while (pos > 0) {
    size_t parent = (pos - 1) / 2;
    if (s->leases[parent].deadline <= e.deadline) break;
    lease_put(s, pos, s->leases[parent]);
    pos = parent;
  }
  lease_put(s, pos, e);
}

static void lease_sift_down(cv_scheduler *s, size_t pos) {
  lease e = s->leases[pos];
  for (;;) {
    size_t c = 2 * pos + 1;
    if (c >= s->nleases) break;
    if (c + 1 < s->nleases && s->leases[c + 1].deadline < s->leases[c].deadline) c++;
    if (e.deadline <= s->leases[c].deadline) break;
    lease_put(s, pos, s->leases[c]);
    pos = c;
  }
  lease_put(s, pos, e);
}

static void lease_remove(cv_scheduler *s, size_t pos) {
  lease last = s->leases[--s->nleases];
  if (pos == s->nleases) return;
  lease_put(s, pos, last);
  if (pos > 0 && s->leases[(pos - 1) / 2].deadline > last.deadline)
    lease_sift_up(s, pos);
  else
    lease_sift_down(s, pos);
}

/* ---- the re-queue heap of a job (unit indices, smallest first) ---- */

static void requeue_push(job *j, uint32_t idx) {
  uint32_t pos = j->requeue_len++;
  while (pos > 0) {
    uint32_t parent = (pos - 1) / 2;
    if (j->requeue[parent] <= idx) break;
    j->requeue[pos] = j->requeue[parent];
    pos = parent;
  }
  j->requeue[pos] = idx;
}

static uint32_t requeue_pop(job *j) {
  uint32_t top = j->requeue[0], last = j->requeue[--j->requeue_len], pos = 0;
  for (;;) {
    uint32_t c = 2 * pos + 1;
    if (c >= j->requeue_len) break;
    if (c + 1 < j->requeue_len && j->requeue[c + 1] < j->requeue[c]) c++;
    if (last <= j->requeue[c]) break;
    j->requeue[pos] = j->requeue[c];
    pos = c;
  }
  if (j->requeue_len > 0) j->requeue[pos] = last;
  return top;
}

/* The job's lowest pending unit; the caller has checked j->pending > 0. */
static uint32_t take_pending(job *j) {
  while (j->requeue_len > 0) {
    uint32_t idx = requeue_pop(j);
    if (j->units[idx].state == UNIT_PENDING) return idx;
  }
  /* Beyond the cursor a unit is pending, or done by an early completion. */
  while (j->units[j->cursor].state != UNIT_PENDING) j->cursor++;
  return j->cursor++;
}

/* ---- holdings ---- */

/* Takes the leased unit out of the lease heap and its holder's holdings
 * (freeing the holder's entry when it holds nothing more); the caller sets
 * the unit's new state. */
static void release_unit(cv_scheduler *s, job *j, uint32_t idx) {
  unit_state *u = &j->units[idx];
  lease_remove(s, u->lease_pos);
  int found;
  size_t wi = find_worker(s, u->holder, &found);
  if (found) {
    worker *w = &s->workers[wi];
    unit_ref last = w->held[--w->len];
    if (u->hold_pos < w->len) {
      w->held[u->hold_pos] = last;
      last.j->units[last.idx].hold_pos = u->hold_pos;
    }
    if (w->len == 0) {
      free(w->held);
      memmove(w, w + 1, (s->nworkers - wi - 1) * sizeof *w);
      s->nworkers--;
    }
  }
  u->holder = 0;
  j->leased--;
}

static void hand_back(cv_scheduler *s, job *j, uint32_t idx) {
  release_unit(s, j, idx);
  j->units[idx].state = UNIT_PENDING;
  requeue_push(j, idx);
  j->pending++;
  j->reassigned++;
}

/* ---- jobs and passes ---- */

int cv_scheduler_new(uint32_t lease_ms, cv_scheduler **out, cv_error *err) {
  if (!out) return cv_error_set(err, CV_EINVAL, NULL, 0, "scheduler: no output pointer");
  *out = NULL;
  if (lease_ms == 0 || lease_ms > CV_SCHEDULER_MAX_LEASE_MS)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "scheduler: lease must be 1..%u ms, got %u",
                        CV_SCHEDULER_MAX_LEASE_MS, lease_ms);
  cv_scheduler *s = calloc(1, sizeof *s);
  if (!s) return cv_error_set(err, CV_ENOMEM, NULL, 0, "scheduler: out of memory");
  s->lease_ms = lease_ms;
  s->next_unit_id = 1;
  *out = s;
  return CV_OK;
}

static void job_free(job *j) {
  if (!j) return;
  free(j->units);
  free(j->requeue);
  free(j->excluded);
  free(j);
}

void cv_scheduler_free(cv_scheduler *s) {
  if (!s) return;
  for (size_t i = 0; i < s->njobs; i++) job_free(s->jobs[i]);
  for (size_t i = 0; i < s->nworkers; i++) free(s->workers[i].held);
  free(s->jobs);
  free(s->ranges);
  free(s->workers);
  free(s->leases);
  free(s);
}

int cv_scheduler_add_job(cv_scheduler *s, uint64_t job_id, int priority, uint32_t width,
                         uint32_t height, uint32_t tile, uint32_t samples_per_unit, cv_error *err) {
  if (!s) return cv_error_set(err, CV_EINVAL, NULL, 0, "scheduler: none given");
  if (width < 1 || width > 16384 || height < 1 || height > 16384)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "job %llu: width and height must be 1..16384, got %ux%u",
                        (unsigned long long)job_id, width, height);
  if (tile < 8 || tile > 256)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "job %llu: tile size must be 8..256, got %u",
                        (unsigned long long)job_id, tile);
  if (samples_per_unit < 1 || samples_per_unit > 4096)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "job %llu: samples per unit must be 1..4096, got %u",
                        (unsigned long long)job_id, samples_per_unit);
  if (find_job(s, job_id, NULL))
    return cv_error_set(err, CV_EINVAL, NULL, 0, "job %llu: already scheduled",
                        (unsigned long long)job_id);
  if (cv_array_reserve((void **)&s->jobs, &s->jobs_cap, s->njobs + 1, sizeof *s->jobs) != 0)
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "job %llu: out of memory",
                        (unsigned long long)job_id);
  job *j = calloc(1, sizeof *j);
  if (!j)
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "job %llu: out of memory",
                        (unsigned long long)job_id);
  j->id = job_id;
  j->priority = priority;
  j->width = width;
  j->height = height;
  j->tile = tile;
  j->spu = samples_per_unit;
  j->tiles_x = (width + tile - 1) / tile;
  j->tiles_y = (height + tile - 1) / tile;
  s->jobs[s->njobs++] = j;
  return CV_OK;
}

int cv_scheduler_start_pass(cv_scheduler *s, uint64_t job_id, uint32_t spp_begin, uint32_t spp_end,
                            cv_error *err) {
  if (!s) return cv_error_set(err, CV_EINVAL, NULL, 0, "scheduler: none given");
  unsigned long long jid = (unsigned long long)job_id;
  job *j = find_job(s, job_id, NULL);
  if (!j) return cv_error_set(err, CV_ENOTFOUND, NULL, 0, "job %llu: not scheduled", jid);
  if (spp_end <= spp_begin)
    return cv_error_set(err, CV_EINVAL, NULL, 0, "job %llu: empty sample range [%u, %u)", jid,
                        spp_begin, spp_end);
  if (j->has_pass && j->done != j->n)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "job %llu: pass %u is not done (%zu of %u units complete)", jid, j->pass,
                        j->done, j->n);
  if (j->has_pass && spp_begin != j->spp_end)
    return cv_error_set(err, CV_EINVAL, NULL, 0,
                        "job %llu: a pass must start at the previous pass's end %u, not at %u", jid,
                        j->spp_end, spp_begin);
  uint32_t ranges = (spp_end - spp_begin - 1) / j->spu + 1;
  uint64_t n = (uint64_t)j->tiles_x * j->tiles_y * ranges;
  if (n > CV_SCHEDULER_MAX_PASS_UNITS)
    return cv_error_set(err, CV_ELIMIT, NULL, 0,
                        "job %llu: a pass of %llu units exceeds the limit of %u; use larger "
                        "tiles or more samples per unit",
                        jid, (unsigned long long)n, CV_SCHEDULER_MAX_PASS_UNITS);
  unit_state *units = calloc((size_t)n, sizeof *units);
  uint32_t *requeue = malloc((size_t)n * sizeof *requeue);
  if (!units || !requeue ||
      cv_array_reserve((void **)&s->ranges, &s->ranges_cap, s->nranges + 1, sizeof *s->ranges) !=
          0) {
    free(units);
    free(requeue);
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "job %llu: out of memory for %llu units", jid,
                        (unsigned long long)n);
  }
  /* Every unit of the previous pass is done, so none is leased or queued. */
  free(j->units);
  free(j->requeue);
  j->pass = j->has_pass ? j->pass + 1 : 0;
  j->has_pass = 1;
  j->spp_begin = spp_begin;
  j->spp_end = spp_end;
  j->ranges = ranges;
  j->first_id = s->next_unit_id;
  j->n = (uint32_t)n;
  j->units = units;
  j->requeue = requeue;
  j->requeue_len = 0;
  j->cursor = 0;
  j->pending = (size_t)n;
  j->leased = 0;
  j->done = 0;
  s->next_unit_id += n;
  s->ranges[s->nranges++] = (id_range){j->first_id, j->n, j};
  return CV_OK;
}

int cv_scheduler_pass_done(const cv_scheduler *s, uint64_t job_id) {
  const job *j = s ? find_job(s, job_id, NULL) : NULL;
  if (!j) return CV_ENOTFOUND;
  return j->has_pass && j->done == j->n;
}

size_t cv_scheduler_cancel_job(cv_scheduler *s, uint64_t job_id, cv_unit *leased_out, size_t max) {
  size_t ji;
  job *j = s ? find_job(s, job_id, &ji) : NULL;
  if (!j) return 0;
  size_t count = 0;
  for (uint32_t i = 0; i < j->n && j->leased > 0; i++) {
    if (j->units[i].state != UNIT_LEASED) continue;
    if (leased_out && count < max) fill_unit(j, i, &leased_out[count]);
    release_unit(s, j, i);
    count++;
  }
  size_t keep = 0;
  for (size_t i = 0; i < s->nranges; i++)
    if (s->ranges[i].j != j) s->ranges[keep++] = s->ranges[i];
  s->nranges = keep;
  memmove(&s->jobs[ji], &s->jobs[ji + 1], (s->njobs - ji - 1) * sizeof *s->jobs);
  s->njobs--;
  job_free(j);
  return count;
}

int cv_scheduler_job_stats_get(const cv_scheduler *s, uint64_t job_id,
                               cv_scheduler_job_stats *out) {
  const job *j = s ? find_job(s, job_id, NULL) : NULL;
  if (!j || !out) return CV_ENOTFOUND;
  *out = (cv_scheduler_job_stats){.pass = j->pass,
                                  .units = j->n,
                                  .pending = j->pending,
                                  .leased = j->leased,
                                  .done = j->done,
                                  .reassigned = j->reassigned,
                                  .duplicates = j->duplicates};
  return CV_OK;
}

/* ---- leases ---- */

static int is_excluded(const job *j, uint64_t worker_id) {
  for (size_t i = 0; i < j->nexcluded; i++)
    if (j->excluded[i] == worker_id) return 1;
  return 0;
}

/* The job to serve worker_id next: the highest priority with pending units
 * that does not exclude it, and among those the one served longest ago
 * (ties: the first added). O(J). */
static job *pick_job(const cv_scheduler *s, uint64_t worker_id) {
  job *best = NULL;
  for (size_t i = 0; i < s->njobs; i++) {
    job *j = s->jobs[i];
    if (j->pending == 0 || is_excluded(j, worker_id)) continue;
    if (!best || j->priority > best->priority ||
        (j->priority == best->priority && j->served < best->served))
      best = j;
  }
  return best;
}

int cv_scheduler_exclude(cv_scheduler *s, uint64_t job_id, uint64_t worker_id, cv_error *err) {
  job *j = s ? find_job(s, job_id, NULL) : NULL;
  if (!j || worker_id == 0)
    return cv_error_set(err, CV_ENOTFOUND, NULL, 0, "scheduler: no job %llu to exclude from",
                        (unsigned long long)job_id);
  if (is_excluded(j, worker_id)) return CV_OK;
  if (cv_array_reserve((void **)&j->excluded, &j->excluded_cap, j->nexcluded + 1,
                       sizeof *j->excluded))
    return cv_error_set(err, CV_ENOMEM, NULL, 0, "scheduler: out of memory");
  j->excluded[j->nexcluded++] = worker_id;
  return CV_OK;
}

size_t cv_scheduler_next(cv_scheduler *s, uint64_t worker_id, uint64_t now_ms, cv_unit *out,
                         size_t max) {
  if (!s || worker_id == 0 || !out || max == 0) return 0;
  size_t pending = 0;
  for (size_t i = 0; i < s->njobs; i++)
    if (!is_excluded(s->jobs[i], worker_id)) pending += s->jobs[i]->pending;
  size_t k = max < pending ? max : pending;
  /* lease_pos and hold_pos are 32-bit. */
  if (k > UINT32_MAX - s->nleases) k = UINT32_MAX - s->nleases;
  if (k == 0) return 0;
  /* Reserve first, so nothing below can fail halfway. */
  if (cv_array_reserve((void **)&s->leases, &s->leases_cap, s->nleases + k, sizeof *s->leases) != 0)
    return 0;
  int found;
  size_t wi = find_worker(s, worker_id, &found);
  if (!found) {
    if (cv_array_reserve((void **)&s->workers, &s->workers_cap, s->nworkers + 1,
                         sizeof *s->workers) != 0)
      return 0;
    unit_ref *held = malloc(k * sizeof *held);
    if (!held) return 0;
    memmove(&s->workers[wi + 1], &s->workers[wi], (s->nworkers - wi) * sizeof *s->workers);
    s->workers[wi] = (worker){worker_id, held, 0, k};
    s->nworkers++;
  } else {
    worker *w = &s->workers[wi];
    if (cv_array_reserve((void **)&w->held, &w->cap, w->len + k, sizeof *w->held) != 0) return 0;
  }
  worker *w = &s->workers[wi];
  uint64_t deadline = now_ms > UINT64_MAX - s->lease_ms ? UINT64_MAX : now_ms + s->lease_ms;
  for (size_t n = 0; n < k; n++) {
    job *j = pick_job(s, worker_id);
    uint32_t idx = take_pending(j);
    unit_state *u = &j->units[idx];
    u->state = UNIT_LEASED;
    u->holder = worker_id;
    u->hold_pos = (uint32_t)w->len;
    w->held[w->len++] = (unit_ref){j, idx};
    s->leases[s->nleases] = (lease){deadline, j, idx};
    lease_sift_up(s, s->nleases++);
    j->pending--;
    j->leased++;
    j->served = ++s->tick;
    fill_unit(j, idx, &out[n]);
  }
  return k;
}

void cv_scheduler_heartbeat(cv_scheduler *s, uint64_t worker_id, const uint64_t *unit_ids,
                            size_t count, uint64_t now_ms) {
  if (!s || worker_id == 0 || !unit_ids) return;
  uint64_t deadline = now_ms > UINT64_MAX - s->lease_ms ? UINT64_MAX : now_ms + s->lease_ms;
  for (size_t i = 0; i < count; i++) {
    uint32_t idx;
    int old;
    job *j = find_unit(s, unit_ids[i], &idx, &old);
    if (!j || old) continue;
    unit_state *u = &j->units[idx];
    if (u->state != UNIT_LEASED || u->holder != worker_id) continue;
    /* A caller's clock may step back: a lease is never shortened. */
    if (deadline <= s->leases[u->lease_pos].deadline) continue;
    s->leases[u->lease_pos].deadline = deadline;
    lease_sift_down(s, u->lease_pos);
  }
}

size_t cv_scheduler_expire(cv_scheduler *s, uint64_t now_ms) {
  if (!s) return 0;
  size_t count = 0;
  while (s->nleases > 0 && s->leases[0].deadline <= now_ms) {
    hand_back(s, s->leases[0].j, s->leases[0].idx);
    count++;
  }
  return count;
}

size_t cv_scheduler_held_jobs(const cv_scheduler *s, uint64_t worker_id, uint64_t *job_ids,
                              size_t max) {
  int found;
  size_t wi = s && worker_id ? find_worker(s, worker_id, &found) : 0;
  if (!s || !worker_id || !found) return 0;
  size_t n = 0;
  for (uint32_t k = 0; k < s->workers[wi].len && n < max; k++) {
    uint64_t id = s->workers[wi].held[k].j->id;
    size_t i = 0;
    while (i < n && job_ids[i] != id) i++;
    if (i == n) job_ids[n++] = id;
  }
  return n;
}

size_t cv_scheduler_worker_lost(cv_scheduler *s, uint64_t worker_id) {
  if (!s || worker_id == 0) return 0;
  size_t count = 0;
  for (;;) {
    /* Looked up each time: the entry goes away with its last unit. */
    int found;
    size_t wi = find_worker(s, worker_id, &found);
    if (!found) break;
    unit_ref r = s->workers[wi].held[s->workers[wi].len - 1];
    hand_back(s, r.j, r.idx);
    count++;
  }
  return count;
}

int cv_scheduler_release(cv_scheduler *s, uint64_t unit_id, uint64_t worker_id) {
  if (!s || worker_id == 0) return CV_ENOTFOUND;
  uint32_t idx;
  int old;
  job *j = find_unit(s, unit_id, &idx, &old);
  if (!j || old || j->units[idx].state != UNIT_LEASED || j->units[idx].holder != worker_id)
    return CV_ENOTFOUND;
  hand_back(s, j, idx);
  return CV_OK;
}

cv_unit_outcome cv_scheduler_complete(cv_scheduler *s, uint64_t unit_id, uint64_t worker_id,
                                      cv_unit *unit_out) {
  (void)worker_id; /* results are deterministic: who sent one does not matter */
  if (!s) return CV_UNIT_UNKNOWN;
  uint32_t idx;
  int old;
  job *j = find_unit(s, unit_id, &idx, &old);
  if (!j) return CV_UNIT_UNKNOWN;
  /* An earlier pass ended with every unit complete: this is a second copy. */
  if (old || j->units[idx].state == UNIT_DONE) {
    j->duplicates++;
    return CV_UNIT_DUPLICATE;
  }
  if (j->units[idx].state == UNIT_LEASED)
    release_unit(s, j, idx);
  else
    j->pending--;
  j->units[idx].state = UNIT_DONE;
  j->done++;
  if (unit_out) fill_unit(j, idx, unit_out);
  return CV_UNIT_ACCEPTED;
}

int cv_scheduler_unit(const cv_scheduler *s, uint64_t unit_id, cv_unit *out) {
  if (!s) return CV_ENOTFOUND;
  uint32_t idx;
  int old;
  const job *j = find_unit(s, unit_id, &idx, &old);
  if (!j || old || j->units[idx].state == UNIT_DONE) return CV_ENOTFOUND;
  fill_unit(j, idx, out);
  return CV_OK;
}

uint64_t cv_scheduler_holder(const cv_scheduler *s, uint64_t unit_id) {
  if (!s) return 0;
  uint32_t idx;
  int old;
  const job *j = find_unit(s, unit_id, &idx, &old);
  if (!j || old || j->units[idx].state != UNIT_LEASED) return 0;
  return j->units[idx].holder;
}
