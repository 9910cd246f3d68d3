/*
 * plan_options.h — the planning options a job can carry, as one table that
 * `pitmill plan`, `pitmill submit` and pitmilld all check against.
 *
 * What an operator approves must be what is milled: a plate planned with
 * `pitmill plan --fit cover --tone linear` and the same image submitted with
 * the same options must be the same plate. So the options both commands take
 * are defined once, here — name, kind, range or words, and what the value is
 * for a message — and each program applies them its own way:
 * planner/cli/cmd_plan.c sets its planner options, client/cmd_daemon.c sends
 * them as typed JSON members of a submit's "options" object, pitmilld checks
 * them again (a socket client may be anyone) and passes them to
 * `pitmill-planner job` as --NAME=VALUE. Pure data and parsing: it links into
 * the light programs without pulling in any planner stage.
 */
#ifndef PITMILL_PLANNER_PLAN_OPTIONS_H
#define PITMILL_PLANNER_PLAN_OPTIONS_H

#include <jansson.h>
#include <stdbool.h>
#include <stddef.h>

typedef enum plan_option_id {
	PLAN_OPT_DIAMETER,
	PLAN_OPT_WALL,
	PLAN_OPT_MARGIN,
	PLAN_OPT_PITCH,
	PLAN_OPT_FIT,
	PLAN_OPT_ITERATIONS,
	PLAN_OPT_TONE,
	PLAN_OPT_DEPTH,
	PLAN_OPT_VIEW_SIGMA,
	PLAN_OPT_ORDER,
	PLAN_OPT__COUNT,
} plan_option_id_t;

typedef enum plan_option_kind {
	PLAN_OPT_REAL,    /* a number in [lo, hi] */
	PLAN_OPT_WHOLE,   /* a whole number in [lo, hi] */
	PLAN_OPT_WORD,    /* one of `words`; its value is the word's index */
} plan_option_kind_t;

typedef struct plan_option_spec {
	plan_option_id_t id;
	const char *name;          /* --NAME on a command line */
	const char *json_name;     /* the member of a submit's "options" */
	plan_option_kind_t kind;
	double lo, hi;
	const char *const *words;  /* PLAN_OPT_WORD, NULL-terminated */
	const char *what;          /* "a pit diameter in mm" */
	const char *help;          /* for --help, with the default */
} plan_option_spec_t;

/* The options a job may carry: a value for each set bit. */
typedef struct plan_options {
	unsigned set;                   /* 1u << plan_option_id_t */
	double value[PLAN_OPT__COUNT];  /* a word's index for PLAN_OPT_WORD */
} plan_options_t;

extern const plan_option_spec_t plan_option_specs[PLAN_OPT__COUNT];

/* By --NAME (without the dashes) or by JSON member name; NULL if none. */
const plan_option_spec_t *plan_option_find(const char *name);
/* Text to value: 0, or -EINVAL with "'VALUE' is not WHAT from LO to HI" (or
 * "is not one of A, B, C") in err. */
int plan_option_parse(const plan_option_spec_t *o, const char *text, double *ret, char *err, size_t errsz);
/* The value in the form plan_option_parse() reads back. */
void plan_option_format(const plan_option_spec_t *o, double value, char *buf, size_t bufsz);

/* A submit's "options" object into `ret`: numbers must be JSON numbers,
 * words strings. -EINVAL (wrong type, unknown member: err names it and the
 * known ones) or -ERANGE (err: member, value, range). */
int plan_options_from_json(plan_options_t *ret, const json_t *obj, char *err, size_t errsz);
/* Its JSON form (numbers as numbers, words as strings); NULL on ENOMEM. */
json_t *plan_options_to_json(const plan_options_t *o);

#endif
