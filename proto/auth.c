/* auth.c: key files and the challenge-response MACs of cv_auth.h, on
 * libsodium. */
#include "cv_auth.h"
#include "cv_files.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <sodium.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define RANDOM_KEY_BYTES 32
/* A key of CV_AUTH_KEY_MAX bytes may still end in "\r\n". */
#define FILE_MAX (CV_AUTH_KEY_MAX + 2)

static const char WORKER_LABEL[] = "converge worker v1";
static const char COORDINATOR_LABEL[] = "converge coordinator v1";

int cv_auth_init(cv_error *err) {
  /* 0 = initialized now, 1 = already initialized. */
  if (sodium_init() < 0)
    return cv_error_set(err, CV_EINTERNAL, NULL, 0, "auth: libsodium failed to initialize");
  return CV_OK;
}

void cv_auth_key_wipe(cv_auth_key *k) {
  if (k) sodium_memzero(k, sizeof *k);
}

void cv_auth_nonce(unsigned char out[CV_AUTH_NONCE_BYTES]) {
  randombytes_buf(out, CV_AUTH_NONCE_BYTES);
}

/* ---- key files ---- */

static int write_all(int fd, const char *buf, size_t n) {
  while (n > 0) {
    ssize_t w = write(fd, buf, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) return -1;
    buf += w;
    n -= (size_t)w;
  }
  return 0;
}

static int create_key_file(const char *path, int *existed, cv_error *err) {
  *existed = 0;
  if (cv_auth_init(err) != CV_OK) return CV_EINTERNAL;
  /* O_EXCL: a secret already handed to workers must never be replaced. */
  int fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0600);
  if (fd < 0) {
    if (errno == EEXIST) {
      *existed = 1;
      return cv_error_set(err, CV_EIO, path, 0, "key file %s exists; not overwriting it", path);
    }
    return cv_error_set(err, CV_EIO, path, 0, "cannot create key file: %s", strerror(errno));
  }
  unsigned char raw[RANDOM_KEY_BYTES];
  char text[2 * RANDOM_KEY_BYTES + 1];
  randombytes_buf(raw, sizeof raw);
  sodium_bin2hex(text, sizeof text, raw, sizeof raw);
  text[2 * RANDOM_KEY_BYTES] = '\n'; /* replaces the terminator: not written as a string */
  int rc = CV_OK;
  /* The umask may only have narrowed 0600, but make the mode exact anyway. */
  if (fchmod(fd, 0600) != 0)
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot chmod key file: %s", strerror(errno));
  else if (write_all(fd, text, sizeof text) != 0)
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot write key file: %s", strerror(errno));
  else if (fsync(fd) != 0)
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot sync key file: %s", strerror(errno));
  if (close(fd) != 0 && rc == CV_OK)
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot close key file: %s", strerror(errno));
  sodium_memzero(raw, sizeof raw);
  sodium_memzero(text, sizeof text);
  /* We created it, so removing a half-written file harms nobody. */
  if (rc != CV_OK)
    unlink(path);
  else
    cv_sync_parent_folder(path);
  return rc;
}

int cv_auth_key_create(const char *path, cv_error *err) {
  int existed;
  if (!path) return cv_error_set(err, CV_EINVAL, NULL, 0, "auth: no key file path");
  return create_key_file(path, &existed, err);
}

/* Reads up to cap bytes; *n < cap means end of file was reached. */
static int read_up_to(int fd, unsigned char *buf, size_t cap, size_t *n) {
  *n = 0;
  while (*n < cap) {
    ssize_t r = read(fd, buf + *n, cap - *n);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) return -1;
    if (r == 0) break;
    *n += (size_t)r;
  }
  return 0;
}

/* Validates the text of a key file and copies it into out. */
static int parse_key(const char *path, unsigned char *buf, size_t n, cv_auth_key *out,
                     cv_error *err) {
  if (n >= 1 && buf[n - 1] == '\n') {
    n--;
    if (n >= 1 && buf[n - 1] == '\r') n--;
  }
  if (n < CV_AUTH_KEY_MIN || n > CV_AUTH_KEY_MAX)
    return cv_error_set(err, CV_ELIMIT, path, 0, "key is %zu bytes; it must be %d to %d", n,
                        CV_AUTH_KEY_MIN, CV_AUTH_KEY_MAX);
  for (size_t i = 0; i < n; i++) {
    /* Control characters and whitespace are invisible when an operator
     * copies a key between machines, and cannot be sent in an HTTP header. */
    if (buf[i] <= ' ' || buf[i] == 0x7f)
      return cv_error_set(err, CV_EPARSE, path, 0,
                          "key has a control or whitespace character (byte 0x%02x) at offset %zu",
                          (unsigned)buf[i], i);
  }
  memcpy(out->bytes, buf, n);
  out->len = n;
  return CV_OK;
}

int cv_auth_key_load(const char *path, cv_auth_key *out, cv_error *err) {
  if (!out) return cv_error_set(err, CV_EINVAL, path, 0, "auth: no key to load into");
  cv_auth_key_wipe(out);
  if (!path) return cv_error_set(err, CV_EINVAL, NULL, 0, "auth: no key file path");
  /* O_NONBLOCK: opening a FIFO must not hang before the file-type check. */
  int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT)
      return cv_error_set(err, CV_ENOTFOUND, path, 0, "key file %s does not exist", path);
    return cv_error_set(err, CV_EIO, path, 0, "cannot open key file: %s", strerror(errno));
  }
  struct stat st;
  unsigned char buf[FILE_MAX + 1];
  size_t n = 0;
  int rc = CV_OK;
  if (fstat(fd, &st) != 0) {
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot stat key file: %s", strerror(errno));
  } else if (!S_ISREG(st.st_mode)) {
    rc = cv_error_set(err, CV_EINVAL, path, 0, "key file %s is not a regular file", path);
  } else if (st.st_mode & 077) {
    rc = cv_error_set(err, CV_EINVAL, path, 0,
                      "key file is accessible to group or others (mode %03o); chmod 600 %s",
                      (unsigned)(st.st_mode & 0777), path);
  } else if (st.st_size > FILE_MAX) {
    rc = cv_error_set(err, CV_ELIMIT, path, 0, "key file is %lld bytes; at most %d expected",
                      (long long)st.st_size, FILE_MAX);
  } else if (read_up_to(fd, buf, sizeof buf, &n) != 0) {
    rc = cv_error_set(err, CV_EIO, path, 0, "cannot read key file: %s", strerror(errno));
  } else if (n > FILE_MAX) {
    /* Grew after fstat. */
    rc = cv_error_set(err, CV_ELIMIT, path, 0, "key file is over %d bytes", FILE_MAX);
  } else {
    rc = parse_key(path, buf, n, out, err);
  }
  close(fd);
  sodium_memzero(buf, sizeof buf);
  if (rc != CV_OK) cv_auth_key_wipe(out);
  return rc;
}

int cv_auth_key_ensure(const char *path, cv_auth_key *out, int *created, cv_error *err) {
  if (created) *created = 0;
  /* The first load's "not found" is expected; keep it out of err, which
   * keeps only its first error. */
  cv_error first;
  cv_error_clear(&first);
  int rc = cv_auth_key_load(path, out, &first);
  if (rc != CV_ENOTFOUND) {
    if (rc != CV_OK) cv_error_set(err, rc, first.source, first.line, "%s", first.message);
    return rc;
  }
  int existed;
  cv_error race;
  cv_error_clear(&race);
  rc = create_key_file(path, &existed, &race);
  if (rc != CV_OK && !existed)
    return cv_error_set(err, rc, race.source, race.line, "%s", race.message);
  /* existed: another process created it between our load and create. */
  if (rc == CV_OK && created) *created = 1;
  return cv_auth_key_load(path, out, err);
}

/* ---- MACs ---- */

void cv_auth_hmac_sha256(const unsigned char *key, size_t key_len, const unsigned char *msg,
                         size_t msg_len, unsigned char out[32]) {
  crypto_auth_hmacsha256_state st;
  /* init hashes a key longer than the SHA-256 block, as RFC 2104 says. */
  crypto_auth_hmacsha256_init(&st, key, key_len);
  crypto_auth_hmacsha256_update(&st, msg, msg_len);
  crypto_auth_hmacsha256_final(&st, out);
  sodium_memzero(&st, sizeof st);
}

/* label || first || second, each nonce fixed-size so the message is
 * unambiguous without separators. */
static void handshake_mac(const cv_auth_key *k, const char *label,
                          const unsigned char first[CV_AUTH_NONCE_BYTES],
                          const unsigned char second[CV_AUTH_NONCE_BYTES],
                          unsigned char mac[CV_AUTH_MAC_BYTES]) {
  if (!k || k->len < CV_AUTH_KEY_MIN || k->len > CV_AUTH_KEY_MAX) {
    /* Anyone can compute an HMAC under an empty key: an unloaded or wiped
     * key must fail the handshake rather than let it pass. */
    randombytes_buf(mac, CV_AUTH_MAC_BYTES);
    return;
  }
  crypto_auth_hmacsha256_state st;
  crypto_auth_hmacsha256_init(&st, k->bytes, k->len);
  crypto_auth_hmacsha256_update(&st, (const unsigned char *)label, strlen(label));
  crypto_auth_hmacsha256_update(&st, first, CV_AUTH_NONCE_BYTES);
  crypto_auth_hmacsha256_update(&st, second, CV_AUTH_NONCE_BYTES);
  crypto_auth_hmacsha256_final(&st, mac);
  sodium_memzero(&st, sizeof st);
}

void cv_auth_worker_mac(const cv_auth_key *k, const unsigned char server_nonce[CV_AUTH_NONCE_BYTES],
                        const unsigned char client_nonce[CV_AUTH_NONCE_BYTES],
                        unsigned char mac[CV_AUTH_MAC_BYTES]) {
  handshake_mac(k, WORKER_LABEL, server_nonce, client_nonce, mac);
}

void cv_auth_coordinator_mac(const cv_auth_key *k,
                             const unsigned char server_nonce[CV_AUTH_NONCE_BYTES],
                             const unsigned char client_nonce[CV_AUTH_NONCE_BYTES],
                             unsigned char mac[CV_AUTH_MAC_BYTES]) {
  handshake_mac(k, COORDINATOR_LABEL, client_nonce, server_nonce, mac);
}

int cv_auth_mac_equal(const unsigned char a[CV_AUTH_MAC_BYTES],
                      const unsigned char b[CV_AUTH_MAC_BYTES]) {
  return crypto_verify_32(a, b) == 0;
}

int cv_auth_token_matches(const cv_auth_key *k, const char *given, size_t given_len) {
  if (!k || k->len < CV_AUTH_KEY_MIN || k->len > CV_AUTH_KEY_MAX) return 0;
  if (!given && given_len > 0) return 0;
  const unsigned char *g = given ? (const unsigned char *)given : (const unsigned char *)"";
  /* Comparing fixed-size digests instead of the texts hides both where they
   * differ and how long the key is. */
  unsigned char hk[32], hg[32];
  crypto_generichash(hk, sizeof hk, k->bytes, k->len, NULL, 0);
  crypto_generichash(hg, sizeof hg, g, given_len, NULL, 0);
  int equal = crypto_verify_32(hk, hg) == 0;
  sodium_memzero(hk, sizeof hk);
  return equal;
}
