/* test_auth.c: HMAC-SHA256 against RFC 4231, the handshake MACs, key files
 * (creation, refusals, ensure) and bearer-token comparison. */
#include "cv_auth.h"
#include "cv_test.h"

#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static char g_dir[64];

static void hex_to_bin(const char *hex, unsigned char *out, size_t n) {
  ASSERT_EQ(strlen(hex), 2 * n);
  for (size_t i = 0; i < n; i++) {
    unsigned v;
    ASSERT_EQ(sscanf(hex + 2 * i, "%2x", &v), 1);
    out[i] = (unsigned char)v;
  }
}

static void check_hmac(const unsigned char *key, size_t key_len, const char *msg,
                       const char *expected_hex) {
  unsigned char want[32], got[32];
  hex_to_bin(expected_hex, want, sizeof want);
  cv_auth_hmac_sha256(key, key_len, (const unsigned char *)msg, strlen(msg), got);
  if (memcmp(want, got, 32) != 0) CV_FAIL("HMAC-SHA256 of \"%s\" differs from RFC 4231", msg);
}

static void test_rfc4231(void) {
  unsigned char key1[20], key6[131];
  memset(key1, 0x0b, sizeof key1);
  check_hmac(key1, sizeof key1, "Hi There",
             "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7");
  check_hmac((const unsigned char *)"Jefe", 4, "what do ya want for nothing?",
             "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
  /* Case 6: a key longer than the block, which HMAC must hash first. */
  memset(key6, 0xaa, sizeof key6);
  check_hmac(key6, sizeof key6, "Test Using Larger Than Block-Size Key - Hash Key First",
             "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54");
}

static void key_from_text(cv_auth_key *k, const char *text) {
  memset(k, 0, sizeof *k);
  k->len = strlen(text);
  ASSERT_TRUE(k->len <= CV_AUTH_KEY_MAX);
  memcpy(k->bytes, text, k->len);
}

static void test_handshake_macs(void) {
  cv_auth_key k, other;
  key_from_text(&k, "0123456789abcdef0123456789abcdef");
  key_from_text(&other, "0123456789abcdef0123456789abcdeF");
  unsigned char sn[CV_AUTH_NONCE_BYTES], cn[CV_AUTH_NONCE_BYTES];
  for (int i = 0; i < CV_AUTH_NONCE_BYTES; i++) {
    sn[i] = (unsigned char)(i * 7 + 1);
    cn[i] = (unsigned char)(i * 13 + 5);
  }
  unsigned char w[CV_AUTH_MAC_BYTES], w2[CV_AUTH_MAC_BYTES], c[CV_AUTH_MAC_BYTES],
      m[CV_AUTH_MAC_BYTES];

  /* Same inputs, same MAC: both sides can recompute it. */
  cv_auth_worker_mac(&k, sn, cn, w);
  cv_auth_worker_mac(&k, sn, cn, w2);
  ASSERT_EQ(cv_auth_mac_equal(w, w2), 1);

  /* The MAC is the documented HMAC, so another implementation can interoperate. */
  unsigned char msg[64 + 2 * CV_AUTH_NONCE_BYTES];
  size_t label_len = strlen("converge worker v1");
  memcpy(msg, "converge worker v1", label_len);
  memcpy(msg + label_len, sn, sizeof sn);
  memcpy(msg + label_len + sizeof sn, cn, sizeof cn);
  cv_auth_hmac_sha256(k.bytes, k.len, msg, label_len + 2 * CV_AUTH_NONCE_BYTES, m);
  ASSERT_EQ(cv_auth_mac_equal(w, m), 1);
  cv_auth_coordinator_mac(&k, sn, cn, c);
  label_len = strlen("converge coordinator v1");
  memcpy(msg, "converge coordinator v1", label_len);
  memcpy(msg + label_len, cn, sizeof cn);
  memcpy(msg + label_len + sizeof cn, sn, sizeof sn);
  cv_auth_hmac_sha256(k.bytes, k.len, msg, label_len + 2 * CV_AUTH_NONCE_BYTES, m);
  ASSERT_EQ(cv_auth_mac_equal(c, m), 1);

  /* A worker's answer is not the coordinator's. */
  ASSERT_EQ(cv_auth_mac_equal(w, c), 0);

  /* Wrong secret. */
  cv_auth_worker_mac(&other, sn, cn, m);
  ASSERT_EQ(cv_auth_mac_equal(w, m), 0);

  /* One flipped bit in either nonce, anywhere. */
  for (int i = 0; i < CV_AUTH_NONCE_BYTES; i += 9) {
    sn[i] ^= 0x10;
    cv_auth_worker_mac(&k, sn, cn, m);
    ASSERT_EQ(cv_auth_mac_equal(w, m), 0);
    sn[i] ^= 0x10;
    cn[i] ^= 0x01;
    cv_auth_worker_mac(&k, sn, cn, m);
    ASSERT_EQ(cv_auth_mac_equal(w, m), 0);
    cn[i] ^= 0x01;
  }
  cv_auth_worker_mac(&k, sn, cn, m);
  ASSERT_EQ(cv_auth_mac_equal(w, m), 1);

  /* Swapped nonces. */
  cv_auth_worker_mac(&k, cn, sn, m);
  ASSERT_EQ(cv_auth_mac_equal(w, m), 0);

  /* mac_equal looks at every byte, the last one included. */
  memcpy(m, w, sizeof m);
  m[CV_AUTH_MAC_BYTES - 1] ^= 0x80;
  ASSERT_EQ(cv_auth_mac_equal(w, m), 0);

  /* A wiped key must not yield the HMAC under an empty key, which anyone
   * could compute. */
  cv_auth_key_wipe(&k);
  ASSERT_EQ(k.len, 0);
  unsigned char empty_mac[CV_AUTH_MAC_BYTES];
  label_len = strlen("converge worker v1");
  memcpy(msg, "converge worker v1", label_len);
  memcpy(msg + label_len, sn, sizeof sn);
  memcpy(msg + label_len + sizeof sn, cn, sizeof cn);
  cv_auth_hmac_sha256((const unsigned char *)"", 0, msg, label_len + 2 * CV_AUTH_NONCE_BYTES,
                      empty_mac);
  cv_auth_worker_mac(&k, sn, cn, w);
  cv_auth_worker_mac(&k, sn, cn, w2);
  ASSERT_EQ(cv_auth_mac_equal(w, empty_mac), 0);
  ASSERT_EQ(cv_auth_mac_equal(w, w2), 0);
}

static void path_in_dir(char *out, size_t size, const char *name) {
  ASSERT_TRUE(snprintf(out, size, "%s/%s", g_dir, name) < (int)size);
}

static void write_file(const char *path, const void *data, size_t n, mode_t mode) {
  int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0600);
  ASSERT_TRUE(fd >= 0);
  ASSERT_EQ(write(fd, data, n), (long long)n);
  ASSERT_OK(fchmod(fd, mode));
  ASSERT_OK(close(fd));
}

static size_t read_file(const char *path, char *buf, size_t cap) {
  FILE *f = fopen(path, "rb");
  ASSERT_TRUE(f != NULL);
  size_t n = fread(buf, 1, cap, f);
  fclose(f);
  return n;
}

/* Loads a file with the given contents and mode; returns the code and
 * leaves the error in *err. */
static int load_text(const char *name, const void *data, size_t n, mode_t mode, cv_auth_key *k,
                     cv_error *err) {
  char path[256];
  path_in_dir(path, sizeof path, name);
  write_file(path, data, n, mode);
  cv_error_clear(err);
  int rc = cv_auth_key_load(path, k, err);
  ASSERT_EQ(err->code, rc);
  ASSERT_OK(unlink(path));
  return rc;
}

static void test_key_create(void) {
  char path[256], buf[512];
  cv_error err;
  cv_auth_key k;
  path_in_dir(path, sizeof path, "worker-secret");

  cv_error_clear(&err);
  ASSERT_OK(cv_auth_key_create(path, &err));
  struct stat st;
  ASSERT_OK(stat(path, &st));
  ASSERT_EQ(st.st_mode & 0777, 0600);
  ASSERT_EQ(st.st_size, 65);
  ASSERT_EQ(read_file(path, buf, sizeof buf), 65);
  ASSERT_EQ(buf[64], '\n');
  for (int i = 0; i < 64; i++)
    ASSERT_TRUE((buf[i] >= '0' && buf[i] <= '9') || (buf[i] >= 'a' && buf[i] <= 'f'));
  ASSERT_OK(cv_auth_key_load(path, &k, &err));
  ASSERT_EQ(k.len, 64);
  ASSERT_TRUE(memcmp(k.bytes, buf, 64) == 0);

  /* Never overwritten: a secret workers already hold stays valid. */
  ASSERT_EQ(cv_auth_key_create(path, &err), CV_EIO);
  ASSERT_TRUE(strstr(err.message, "exists") != NULL);
  ASSERT_TRUE(strstr(err.message, path) != NULL);
  char again[512];
  ASSERT_EQ(read_file(path, again, sizeof again), 65);
  ASSERT_TRUE(memcmp(buf, again, 65) == 0);

  /* Two created keys differ (they are random). */
  char path2[256];
  path_in_dir(path2, sizeof path2, "token");
  cv_error_clear(&err);
  ASSERT_OK(cv_auth_key_create(path2, &err));
  ASSERT_EQ(read_file(path2, again, sizeof again), 65);
  ASSERT_TRUE(memcmp(buf, again, 64) != 0);

  /* Existing file of someone else's content. */
  ASSERT_OK(unlink(path2));
  write_file(path2, "operator-chosen-secret\n", 23, 0600);
  cv_error_clear(&err);
  ASSERT_EQ(cv_auth_key_create(path2, &err), CV_EIO);
  ASSERT_EQ(read_file(path2, again, sizeof again), 23);
  ASSERT_TRUE(memcmp(again, "operator-chosen-secret\n", 23) == 0);

  ASSERT_OK(unlink(path));
  ASSERT_OK(unlink(path2));
  cv_auth_key_wipe(&k);
}

static void test_key_load_refusals(void) {
  cv_error err;
  cv_auth_key k;
  char text[400];

  /* Accepted forms: "\n", "\r\n", none; only one line end is stripped. */
  ASSERT_OK(load_text("a", "abcdefghijklmnop\n", 17, 0600, &k, &err));
  ASSERT_EQ(k.len, 16);
  ASSERT_TRUE(memcmp(k.bytes, "abcdefghijklmnop", 16) == 0);
  ASSERT_OK(load_text("b", "abcdefghijklmnop\r\n", 18, 0600, &k, &err));
  ASSERT_EQ(k.len, 16);
  ASSERT_OK(load_text("c", "abcdefghijklmnop", 16, 0400, &k, &err));
  ASSERT_EQ(k.len, 16);
  ASSERT_EQ(load_text("d", "abcdefghijklmnop\n\n", 18, 0600, &k, &err), CV_EPARSE);
  ASSERT_EQ(load_text("e", "abcdefghijklmnop\r", 17, 0600, &k, &err), CV_EPARSE);

  /* Group- or other-accessible. */
  ASSERT_EQ(load_text("f", "abcdefghijklmnop\n", 17, 0644, &k, &err), CV_EINVAL);
  ASSERT_TRUE(strstr(err.message, "chmod 600") != NULL);
  ASSERT_TRUE(strstr(err.message, "/f") != NULL);
  ASSERT_EQ(k.len, 0); /* nothing left behind on failure */
  ASSERT_EQ(load_text("g", "abcdefghijklmnop\n", 17, 0640, &k, &err), CV_EINVAL);
  ASSERT_EQ(load_text("h", "abcdefghijklmnop\n", 17, 0602, &k, &err), CV_EINVAL);

  /* Lengths: 8 and 15 too short, 16 and 256 fit, 257 and 300 too long. */
  ASSERT_EQ(load_text("i", "abcdefgh\n", 9, 0600, &k, &err), CV_ELIMIT);
  ASSERT_TRUE(strstr(err.message, "8 bytes") != NULL);
  ASSERT_EQ(load_text("j", "abcdefghijklmno\n", 16, 0600, &k, &err), CV_ELIMIT);
  memset(text, 'x', sizeof text);
  memcpy(text + 256, "\r\n", 2);
  ASSERT_OK(load_text("k", text, 258, 0600, &k, &err));
  ASSERT_EQ(k.len, 256);
  text[256] = 'x';
  text[257] = '\n';
  ASSERT_EQ(load_text("l", text, 258, 0600, &k, &err), CV_ELIMIT);
  ASSERT_TRUE(strstr(err.message, "257 bytes") != NULL);
  text[300] = '\n';
  ASSERT_EQ(load_text("m", text, 301, 0600, &k, &err), CV_ELIMIT);
  ASSERT_EQ(load_text("n", "\n", 1, 0600, &k, &err), CV_ELIMIT);
  ASSERT_EQ(load_text("o", "", 0, 0600, &k, &err), CV_ELIMIT);

  /* Whitespace, NUL, control characters. */
  ASSERT_EQ(load_text("p", "abcdefgh ijklmnop\n", 18, 0600, &k, &err), CV_EPARSE);
  ASSERT_EQ(load_text("q", "abcdefgh\0ijklmnop\n", 18, 0600, &k, &err), CV_EPARSE);
  ASSERT_EQ(load_text("r", "abcdefgh\tijklmnop\n", 18, 0600, &k, &err), CV_EPARSE);
  ASSERT_EQ(load_text("s", "abcdefgh\x7fijklmnop\n", 18, 0600, &k, &err), CV_EPARSE);
  ASSERT_EQ(load_text("t", "abcdefgh\nijklmnop\n", 18, 0600, &k, &err), CV_EPARSE);
  ASSERT_EQ(load_text("u", " abcdefghijklmnop\n", 18, 0600, &k, &err), CV_EPARSE);

  /* Missing. */
  char path[256];
  path_in_dir(path, sizeof path, "no-such-key");
  cv_error_clear(&err);
  ASSERT_EQ(cv_auth_key_load(path, &k, &err), CV_ENOTFOUND);
  ASSERT_TRUE(strstr(err.message, path) != NULL);

  /* Not a regular file: a directory, a FIFO (must not block). */
  path_in_dir(path, sizeof path, "subdir");
  ASSERT_OK(mkdir(path, 0700));
  cv_error_clear(&err);
  ASSERT_EQ(cv_auth_key_load(path, &k, &err), CV_EINVAL);
  ASSERT_OK(rmdir(path));
  path_in_dir(path, sizeof path, "fifo");
  ASSERT_OK(mkfifo(path, 0600));
  cv_error_clear(&err);
  ASSERT_EQ(cv_auth_key_load(path, &k, &err), CV_EINVAL);
  ASSERT_OK(unlink(path));
}

static void test_key_ensure(void) {
  char path[256];
  cv_error err;
  cv_auth_key a, b;
  int created = -1;
  path_in_dir(path, sizeof path, "token");

  cv_error_clear(&err);
  ASSERT_OK(cv_auth_key_ensure(path, &a, &created, &err));
  ASSERT_EQ(created, 1);
  ASSERT_EQ(err.code, CV_OK); /* the expected "not found" is not reported */
  ASSERT_EQ(a.len, 64);
  struct stat st;
  ASSERT_OK(stat(path, &st));
  ASSERT_EQ(st.st_mode & 0777, 0600);

  ASSERT_OK(cv_auth_key_ensure(path, &b, &created, &err));
  ASSERT_EQ(created, 0);
  ASSERT_EQ(b.len, a.len);
  ASSERT_TRUE(memcmp(a.bytes, b.bytes, a.len) == 0);

  /* A file that exists but is refused is reported, not replaced. */
  ASSERT_OK(chmod(path, 0644));
  cv_error_clear(&err);
  ASSERT_EQ(cv_auth_key_ensure(path, &b, &created, &err), CV_EINVAL);
  ASSERT_EQ(created, 0);
  ASSERT_TRUE(strstr(err.message, "chmod 600") != NULL);
  ASSERT_OK(chmod(path, 0600));
  ASSERT_OK(cv_auth_key_ensure(path, &b, NULL, &err));
  ASSERT_TRUE(memcmp(a.bytes, b.bytes, a.len) == 0);

  ASSERT_OK(unlink(path));
  cv_auth_key_wipe(&a);
  cv_auth_key_wipe(&b);
}

static void test_token_matches(void) {
  const char *t = "s3cr3t-t0ken-for-the-api";
  size_t n = strlen(t);
  cv_auth_key k;
  key_from_text(&k, t);
  ASSERT_EQ(cv_auth_token_matches(&k, t, n), 1);
  ASSERT_EQ(cv_auth_token_matches(&k, t, n - 1), 0); /* prefix */
  ASSERT_EQ(cv_auth_token_matches(&k, "s3cr3t-t0ken-for-the-apiX", n + 1), 0);
  char diff[64];
  for (size_t i = 0; i < n; i++) {
    memcpy(diff, t, n);
    diff[i] ^= 0x01;
    ASSERT_EQ(cv_auth_token_matches(&k, diff, n), 0);
  }
  ASSERT_EQ(cv_auth_token_matches(&k, "", 0), 0);
  ASSERT_EQ(cv_auth_token_matches(&k, NULL, 0), 0);

  /* A wiped key must not accept an empty token. */
  cv_auth_key_wipe(&k);
  ASSERT_EQ(cv_auth_token_matches(&k, "", 0), 0);
  ASSERT_EQ(cv_auth_token_matches(&k, t, n), 0);
}

static void test_nonces(void) {
  unsigned char a[CV_AUTH_NONCE_BYTES], b[CV_AUTH_NONCE_BYTES];
  cv_auth_nonce(a);
  cv_auth_nonce(b);
  ASSERT_TRUE(memcmp(a, b, sizeof a) != 0);
}

int main(void) {
  cv_error err;
  cv_error_clear(&err);
  ASSERT_OK(cv_auth_init(&err));
  ASSERT_OK(cv_auth_init(&err)); /* repeatable */

  snprintf(g_dir, sizeof g_dir, "/tmp/cv_test_auth_XXXXXX");
  ASSERT_TRUE(mkdtemp(g_dir) != NULL);

  test_rfc4231();
  test_handshake_macs();
  test_key_create();
  test_key_load_refusals();
  test_key_ensure();
  test_token_matches();
  test_nonces();

  ASSERT_OK(rmdir(g_dir));
  return 0;
}
