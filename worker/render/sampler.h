/* sampler.h: the per-sample random stream. Sample s of pixel (x, y) of a
 * render seeded with `seed` draws every number from a PCG32 stream keyed by a
 * hash of (seed, x, y, s): reproducible anywhere, independent across samples
 * (so the variance estimate of METHOD.md 1 is unbiased). */
#ifndef CV_SAMPLER_H
#define CV_SAMPLER_H

#include <stdint.h>

typedef struct cv_sampler {
  uint64_t state;
  uint64_t inc;
} cv_sampler;

/* splitmix64's finaliser: a bijective 64-bit mix with full avalanche. */
static inline uint64_t cv__mix64(uint64_t z) {
  z += 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

static inline uint32_t cv__sampler_next_u32(cv_sampler *s) {
  uint64_t old = s->state;
  s->state = old * 6364136223846793005ull + s->inc;
  uint32_t xorshifted = (uint32_t)(((old >> 18u) ^ old) >> 27u);
  uint32_t rot = (uint32_t)(old >> 59u);
  return (xorshifted >> rot) | (xorshifted << ((-rot) & 31));
}

static inline void cv__sampler_init(cv_sampler *s, uint64_t seed, uint32_t x, uint32_t y,
                                    uint32_t sample) {
  uint64_t h = cv__mix64(seed);
  h = cv__mix64(h ^ (((uint64_t)y << 32) | x));
  h = cv__mix64(h ^ sample);
  s->state = 0;
  s->inc = (cv__mix64(h ^ 0x5851f42d4c957f2dull) << 1u) | 1u;
  cv__sampler_next_u32(s);
  s->state += h;
  cv__sampler_next_u32(s);
}

/* Uniform in [0, 1): 24 random bits, so 1.0f is never returned. */
static inline float cv__sampler_next(cv_sampler *s) {
  return (float)(cv__sampler_next_u32(s) >> 8) * 0x1p-24f;
}

#endif
