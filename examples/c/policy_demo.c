/*
 * policy_demo: evaluates an exported Aerodash policy through the C ABI of the `policy` crate.
 *
 *   policy_demo POLICY.safetensors OBS.csv
 *
 * POLICY.safetensors comes from `aerodash export --format safetensors`; OBS.csv holds 28
 * comma-separated numbers per row, the 27 values of the world-frame observation and the goal
 * heading goal_yaw_rad, the columns of data/examples/obs.csv (a first line starting with a letter
 * is a header; goal_yaw_rad is the last column). Prints a header and one command per row,
 * "thrust_mps2,omega_x,omega_y,omega_z" (m/s^2, rad/s), in the format of `aerodash act`, so the
 * two can be compared.
 *
 * In a flight loop (100 Hz in the paper) the pattern is: build the world-frame obs[27] from the
 * state estimate and the waypoints (layout in aerodash_policy.h), with obs[19..23] = the previous
 * call's action_normalised, obs[23..26] = p_next - p_goal and obs[26] = 1 while a waypoint follows
 * the current goal (all four 0 at the last goal), call aerodash_policy_act with the goal heading
 * beside it, send action[0] as collective thrust and action[1..4] as body rates.
 */
#include "aerodash_policy.h"

/* This program reads rows of the layout of ABI version 3 (27 observation values). */
#if AERODASH_POLICY_ABI_VERSION != 3 || AERODASH_POLICY_OBS_DIM != 27
#error "policy_demo.c is written for AERODASH_POLICY_ABI_VERSION 3 (obs_world[27])"
#endif

#include <ctype.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void die_with_policy_error(const char *what) {
    char msg[512];
    aerodash_policy_last_error(msg, sizeof msg);
    fprintf(stderr, "policy_demo: %s: %s\n", what, msg);
    exit(1);
}

/* Reads a whole file; returns NULL (errno set) on failure. */
static uint8_t *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 1 << 16, n = 0;
    uint8_t *buf = malloc(cap);
    for (;;) {
        if (!buf) { fclose(f); return NULL; }
        n += fread(buf + n, 1, cap - n, f);
        if (n < cap) break;
        cap *= 2;
        uint8_t *grown = realloc(buf, cap);
        if (!grown) { free(buf); fclose(f); return NULL; }
        buf = grown;
    }
    int failed = ferror(f);
    fclose(f);
    if (failed) { free(buf); return NULL; }
    *len = n;
    return buf;
}

/* Parses the AERODASH_POLICY_OBS_DIM (27) world-frame observation values and the goal heading
   (28 comma-separated floats, the columns of data/examples/obs.csv); returns 0 on success. */
static int parse_row(char *line, float obs[AERODASH_POLICY_OBS_DIM], float *goal_yaw_rad) {
    char *p = line;
    for (int i = 0; i <= AERODASH_POLICY_OBS_DIM; i++) {
        char *end;
        errno = 0;
        float v = strtof(p, &end);
        if (end == p || errno == ERANGE) return -1;
        if (i < AERODASH_POLICY_OBS_DIM) obs[i] = v; else *goal_yaw_rad = v;
        while (*end == ' ' || *end == '\t') end++;
        if (i < AERODASH_POLICY_OBS_DIM) {
            if (*end != ',') return -1;
            p = end + 1;
        } else if (*end != '\0' && *end != '\n' && *end != '\r') {
            return -1;
        }
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s POLICY.safetensors OBS.csv\n", argv[0]);
        return 2;
    }
    size_t len = 0;
    uint8_t *bytes = read_file(argv[1], &len);
    if (!bytes) {
        fprintf(stderr, "policy_demo: cannot read %s: %s\n", argv[1], strerror(errno));
        return 1;
    }
    AerodashPolicy *policy = aerodash_policy_new(bytes, len);
    free(bytes); /* the handle keeps its own copy */
    if (!policy) die_with_policy_error(argv[1]);

    FILE *in = fopen(argv[2], "r");
    if (!in) {
        fprintf(stderr, "policy_demo: cannot read %s: %s\n", argv[2], strerror(errno));
        aerodash_policy_free(policy);
        return 1;
    }
    printf("thrust_mps2,omega_x_body_rad_s,omega_y_body_rad_s,omega_z_body_rad_s\n");
    char line[4096];
    int line_no = 0, status = 0;
    while (fgets(line, sizeof line, in)) {
        line_no++;
        if (line_no == 1 && isalpha((unsigned char)line[0])) continue; /* header */
        if (line[0] == '\n' || line[0] == '\r' || line[0] == '\0') continue;
        float obs[AERODASH_POLICY_OBS_DIM], action[AERODASH_POLICY_ACT_DIM], normalised[AERODASH_POLICY_ACT_DIM];
        float goal_yaw_rad = 0.0f;
        if (parse_row(line, obs, &goal_yaw_rad) != 0) {
            fprintf(stderr, "policy_demo: %s line %d: expected %d numbers (the world-frame observation, then goal_yaw_rad)\n",
                    argv[2], line_no, AERODASH_POLICY_OBS_DIM + 1);
            status = 1;
            break;
        }
        if (aerodash_policy_act(policy, obs, goal_yaw_rad, action, normalised) != 0) die_with_policy_error("act");
        printf("%.9g,%.9g,%.9g,%.9g\n", action[0], action[1], action[2], action[3]);
    }
    fclose(in);
    aerodash_policy_free(policy);
    return status;
}
