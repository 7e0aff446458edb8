/* variance_trust.h: which zero variances the analysis may believe.
 *
 * A pixel-channel whose n >= 2 samples were all equal has a sample
 * variance of exactly 0. That is proof of a converged value only where the
 * value does not depend on random path choices: a channel the surface does
 * not reflect (albedo 0: only emission or the environment reach the
 * camera) or a pixel whose camera rays all left the scene (its depth
 * feature never varied). Elsewhere, a lit surface whose paths simply have
 * not found the light yet (a room lit through a gap at 64 spp: most pixels
 * are 0 and their truth is not) would be taken for exact: its error scored
 * as known, and the denoiser's inverse-variance weights would trust it
 * without bound.
 *
 * cv__variance_trust gives such an entry the variance its neighbourhood
 * shows: the mean per-sample variance (v * n) of the random entries within
 * TRUST_RADIUS pixels, its own zero included, over its own n (for samples
 * spread alike, an unbiased estimate of its true variance). An entry with
 * no varying neighbour keeps 0: nothing near it has ever varied. */
#ifndef CV_VARIANCE_TRUST_H
#define CV_VARIANCE_TRUST_H

#include "cv_error.h"
#include "cv_film.h"

#include <stddef.h>

/* Pixels either side of an entry whose variance it may borrow: 13x13
 * pixels, 10816 samples at 64 spp. */
#define CV_VARIANCE_TRUST_RADIUS 6

/* Writes film's variance to out (3 floats per pixel, not film->variance),
 * the untrusted zero entries replaced as above; *replaced (may be NULL)
 * counts them. Returns 0 or CV_ENOMEM (out then undefined). */
int cv__variance_trust(const cv_film *film, float *out, size_t *replaced);

#endif
