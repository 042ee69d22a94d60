/*
 * aerodash_policy.h — C ABI of the Aerodash `policy` crate (libaerodash_policy.{a,so}).
 *
 * Hand-written; crates/policy/src/ffi.rs has a test that every exported function is declared here
 * and that every function declared here is exported, so the two cannot drift.
 *
 * Loads a deployment file written by `aerodash export --format safetensors` and maps one raw
 * observation to the command of the rate controller:
 *
 *   obs[23]    : vel_world[3] (m/s), rot_body_to_world[9] (row-major), pos_rel_goal_world[3] (m),
 *                omega_body[3] (rad/s), heading_rel_goal (rad, wrapped to [-pi, pi]),
 *                prev_action[4] (the previous call's action_normalised, in [-1, 1])
 *   action[4]  : collective mass-normalised thrust (m/s^2), body rates x, y, z (rad/s)
 *
 * A handle owns its work buffers: one handle per thread. Nothing allocates after
 * aerodash_policy_new. Linking the static library needs the system libraries Rust's std uses:
 *   cc app.c libaerodash_policy.a -lpthread -ldl -lm
 */
#ifndef AERODASH_POLICY_H
#define AERODASH_POLICY_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Observation and action lengths. */
#define AERODASH_POLICY_OBS_DIM 23
#define AERODASH_POLICY_ACT_DIM 4

/* Opaque policy handle. */
typedef struct AerodashPolicy AerodashPolicy;

/* Loads a deployment file from `len` bytes (copied; the caller keeps ownership of `bytes`).
 * Returns NULL on failure; aerodash_policy_last_error() then says why. */
AerodashPolicy *aerodash_policy_new(const uint8_t *bytes, size_t len);

/* obs[23] -> action[4] (physical units, see above). If `action_normalised` is not NULL it
 * receives the sanitised network action in [-1, 1], which the next observation's prev_action
 * block must hold. Returns 0 on success, -1 on error (NULL arguments). */
int32_t aerodash_policy_act(AerodashPolicy *policy, const float *obs, float *action, float *action_normalised);

/* Releases a handle; NULL is ignored. */
void aerodash_policy_free(AerodashPolicy *policy);

/* Copies the most recent error message (NUL-terminated, cut to fit `len`) into `buf` and returns
 * its full length in bytes, like snprintf (0: no error yet). buf may be NULL when len is 0.
 * The message slot is process-wide, not per thread, and success does not clear it. */
size_t aerodash_policy_last_error(char *buf, size_t len);

#ifdef __cplusplus
}
#endif

#endif /* AERODASH_POLICY_H */
