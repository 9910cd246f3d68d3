/*
 * params.h — a job's plan parameters: what a submit may set, what [job] in
 * pitmill.conf gives as defaults, and what a job's params.json holds.
 *
 * One parser serves all three so a value means the same wherever it is
 * written, and every rejection names the parameter, the value and what is
 * allowed.
 */
#ifndef PITMILL_DAEMON_PARAMS_H
#define PITMILL_DAEMON_PARAMS_H

#include "planner/plan_options.h"

#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define PARAMS_MAX_PITS 1000000u

typedef struct job_params {
	char material[64];
	double width, height;   /* plate, mm */
	unsigned pits;          /* target number of pits; 0: one per calibration cell */
	double lambda;          /* edge avoidance strength (paper eq. 4) */
	char method[16];        /* placement: hex | paper | ccpd */
	uint64_t seed;
	plan_options_t options; /* the rest of `pitmill plan`'s options (planner/plan_options.h) */
} job_params_t;

void params_defaults(job_params_t *p);
/* Sets one parameter from text ("size" takes "WxH" in mm). */
int params_set(job_params_t *p, const char *key, const char *value, char *err, size_t errsz);
/* Overrides from a JSON object's members of the same names (a submit request
 * or params.json), and its "options" object; members it does not know are
 * left to the caller. -EINVAL for a member of the wrong JSON type, -ERANGE
 * for a right-typed value that is not allowed (the protocol's bad_request
 * and invalid_argument). */
int params_from_json(job_params_t *p, const json_t *obj, char *err, size_t errsz);
json_t *params_to_json(const job_params_t *p);
/* One parameter as a submit carries it: numbers as numbers (a seed past
 * INT64_MAX as its digits), the rest as strings. */
json_t *params_member_json(const job_params_t *p, const char *key);
/* Whether the planner will find the material by this name (on the search
 * path of common/material_path.h); -ENOENT with the known ones in err. */
int params_check_material(const char *name, char *err, size_t errsz);

/* Units on top of common/parse.h, shared with the config file. */
/* "1048576", "64K", "512M", "2G" -> bytes. */
int parse_size(const char *s, uint64_t *ret);
/* "90", "90s", "15m", "2h", "7d" -> microseconds. */
int parse_duration(const char *s, uint64_t *ret_usec);

#endif
