/*
 * aerodash_policy.h — C ABI of the Aerodash `policy` crate (libaerodash_policy.{a,so}).
 *
 * Hand-written; crates/policy/src/ffi.rs has a test that every exported function is declared here
 * and that every function declared here is exported, so the two cannot drift.
 *
 * ABI version 3 (AERODASH_POLICY_ABI_VERSION), deployment files of format
 * "aerodash-policy-deploy/3" (AERODASH_POLICY_FORMAT; files of formats /1 and /2 are refused).
 * Version 1 of the ABI took the goal-frame observation, version 2 the 23-value world-frame
 * observation; version 3 takes the 27-value world-frame observation (with the next waypoint) and
 * the goal heading and turns the observation into the goal frame itself.
 *
 * Loads a deployment file written by `aerodash export --format safetensors` and maps one
 * world-frame observation and the goal heading to the command of the rate controller. The state
 * estimate is in the ENU world frame (x east, y north, z up):
 *
 *   obs_world[27] : vel_world[3] (m/s), rot_body_to_world[9] (row-major),
 *                   pos_rel_goal_world[3] = p - p_goal (m), omega_body[3] (rad/s, body frame),
 *                   heading_world = atan2(R10 - R01, R00 + R11) of that matrix (rad),
 *                   prev_action[4] (the previous call's action_normalised, in [-1, 1]),
 *                   next_rel_goal_world[3] = p_next - p_goal, the waypoint after the current
 *                   goal (m; 0 when the goal is the last), has_next (1 when a next waypoint
 *                   exists, else 0)
 *   goal_yaw_rad  : the goal heading psi_g (rad; finite, |psi_g| <= 1e6)
 *   action[4]     : collective mass-normalised thrust (m/s^2), body rates x, y, z (rad/s)
 *
 * The network never sees world-frame values: the library first turns the observation by
 * R_z(psi_g)^T into the goal frame (c = cos psi_g, s = sin psi_g, rounded to float; each pair
 * (x, y) of indices (0,1), (3,6), (4,7), (5,8), (12,13), (23,24) becomes (c*x + s*y, c*y - s*x);
 * index 18 becomes d - 2pi*round_half_even(d / 2pi), d = heading_world - psi_g), as in training.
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

/* Version of this ABI and the deployment file format it reads. */
#define AERODASH_POLICY_ABI_VERSION 3
#define AERODASH_POLICY_FORMAT "aerodash-policy-deploy/3"

/* Observation and action lengths. */
#define AERODASH_POLICY_OBS_DIM 27
#define AERODASH_POLICY_ACT_DIM 4

/* Opaque policy handle. */
typedef struct AerodashPolicy AerodashPolicy;

/* Loads a deployment file from `len` bytes (copied; the caller keeps ownership of `bytes`).
 * Returns NULL on failure; aerodash_policy_last_error() then says why. */
AerodashPolicy *aerodash_policy_new(const uint8_t *bytes, size_t len);

/* (obs_world[27], goal_yaw_rad) -> action[4] (physical units, see above). If `action_normalised`
 * is not NULL it receives the sanitised network action in [-1, 1], which the next observation's
 * prev_action block must hold. Returns 0 on success, -1 on error (NULL arguments, a goal heading
 * that is not finite or exceeds 1e6 rad in magnitude). */
int32_t aerodash_policy_act(AerodashPolicy *policy, const float *obs_world, float goal_yaw_rad,
                            float *action, float *action_normalised);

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
