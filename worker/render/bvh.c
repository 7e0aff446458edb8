/* bvh.c: the Embree 3 device, scene and queries behind cv_bvh. */
#include "bvh.h"

#include <embree3/rtcore.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

struct cv_bvh {
  RTCDevice device;
  RTCScene scene;
};

/* Embree reports errors through a callback; keep the first message so the
 * build can return it through cv_error. */
typedef struct embree_error_slot {
  enum RTCError code;
  char message[256];
} embree_error_slot;

static void embree_error_cb(void *user, enum RTCError code, const char *str) {
  embree_error_slot *slot = user;
  if (slot->code != RTC_ERROR_NONE) return;
  slot->code = code;
  snprintf(slot->message, sizeof slot->message, "%s", str ? str : "unknown");
}

int cv__bvh_build(const cv_scene *s, int threads, cv_bvh **out, cv_error *err) {
  *out = NULL;
  char config[64];
  snprintf(config, sizeof config, "threads=%d", threads > 0 ? threads : 0);
  cv_bvh *bvh = calloc(1, sizeof *bvh);
  if (!bvh) return cv_error_set(err, CV_ENOMEM, s->source, 0, "out of memory");
  embree_error_slot slot = {RTC_ERROR_NONE, ""};
  bvh->device = rtcNewDevice(config);
  if (!bvh->device) {
    free(bvh);
    return cv_error_set(err, CV_EINTERNAL, s->source, 0, "Embree: cannot create a device (%d)",
                        (int)rtcGetDeviceError(NULL));
  }
  rtcSetDeviceErrorFunction(bvh->device, embree_error_cb, &slot);
  bvh->scene = rtcNewScene(bvh->device);
  for (uint32_t i = 0; i < s->num_meshes && slot.code == RTC_ERROR_NONE; i++) {
    const cv_mesh *mesh = &s->meshes[i];
    RTCGeometry geom = rtcNewGeometry(bvh->device, RTC_GEOMETRY_TYPE_TRIANGLE);
    if (!geom) break;
    /* Copies, not shared buffers: Embree wants padding past the last vertex
     * that the loaders' arrays do not promise. */
    float *vertices = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                              3 * sizeof(float), mesh->num_vertices);
    unsigned *indices = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                3 * sizeof(unsigned), mesh->num_triangles);
    if (vertices && indices) {
      memcpy(vertices, mesh->positions, (size_t)mesh->num_vertices * 3 * sizeof(float));
      memcpy(indices, mesh->indices, (size_t)mesh->num_triangles * 3 * sizeof(unsigned));
      rtcCommitGeometry(geom);
      rtcAttachGeometryByID(bvh->scene, geom, i);
    }
    rtcReleaseGeometry(geom);
  }
  if (slot.code == RTC_ERROR_NONE) rtcCommitScene(bvh->scene);
  if (slot.code != RTC_ERROR_NONE) {
    int code = slot.code == RTC_ERROR_OUT_OF_MEMORY ? CV_ENOMEM : CV_EINTERNAL;
    cv_error_set(err, code, s->source, 0, "Embree: %s", slot.message);
    cv__bvh_free(bvh);
    return code;
  }
  rtcSetDeviceErrorFunction(bvh->device, NULL, NULL);
  *out = bvh;
  return CV_OK;
}

void cv__bvh_free(cv_bvh *bvh) {
  if (!bvh) return;
  if (bvh->scene) rtcReleaseScene(bvh->scene);
  if (bvh->device) rtcReleaseDevice(bvh->device);
  free(bvh);
}

/* Embree's own test (RayK::valid, an assertion that aborts the process in
 * Debian's build): every origin and direction component within
 * CV_RAY_MAX_COORDINATE, tnear and tfar not NaN. We ask for more: a
 * non-zero direction and 0 <= tnear <= tfar. The loaders keep scenes well
 * inside these bounds, so this only catches what a degenerate input or a
 * numerical accident produces, and that ray is never traced. */
static int ray_valid(cv_vec3 org, cv_vec3 dir, float tnear, float tfar) {
  const float m = CV_RAY_MAX_COORDINATE;
  return fabsf(org.x) <= m && fabsf(org.y) <= m && fabsf(org.z) <= m && fabsf(dir.x) <= m &&
         fabsf(dir.y) <= m && fabsf(dir.z) <= m &&
         (dir.x != 0.0f || dir.y != 0.0f || dir.z != 0.0f) && tnear >= 0.0f &&
         tfar >= tnear; /* false for NaN */
}

int cv__bvh_intersect(const cv_bvh *bvh, cv_vec3 org, cv_vec3 dir, float tnear, float tfar,
                      cv_hit *hit) {
  hit->mesh = CV_HIT_NONE;
  if (!ray_valid(org, dir, tnear, tfar)) return -1;
  struct RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  struct RTCRayHit rh;
  rh.ray.org_x = org.x;
  rh.ray.org_y = org.y;
  rh.ray.org_z = org.z;
  rh.ray.dir_x = dir.x;
  rh.ray.dir_y = dir.y;
  rh.ray.dir_z = dir.z;
  rh.ray.tnear = tnear;
  rh.ray.tfar = tfar;
  rh.ray.time = 0.0f;
  rh.ray.mask = 0xffffffffu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(bvh->scene, &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
    hit->mesh = CV_HIT_NONE;
    return 0;
  }
  hit->t = rh.ray.tfar;
  hit->mesh = rh.hit.geomID;
  hit->prim = rh.hit.primID;
  hit->u = rh.hit.u;
  hit->v = rh.hit.v;
  hit->ng = v3(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z);
  return 1;
}

int cv__bvh_occluded(const cv_bvh *bvh, cv_vec3 org, cv_vec3 dir, float tnear, float tfar) {
  if (!ray_valid(org, dir, tnear, tfar)) return -1;
  struct RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  struct RTCRay ray;
  ray.org_x = org.x;
  ray.org_y = org.y;
  ray.org_z = org.z;
  ray.dir_x = dir.x;
  ray.dir_y = dir.y;
  ray.dir_z = dir.z;
  ray.tnear = tnear;
  ray.tfar = tfar;
  ray.time = 0.0f;
  ray.mask = 0xffffffffu;
  ray.id = 0;
  ray.flags = 0;
  rtcOccluded1(bvh->scene, &context, &ray);
  /* Embree sets tfar to -inf when the ray is occluded. */
  return ray.tfar < 0.0f;
}
