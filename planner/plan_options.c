/*
 * plan_options.c — the shared planning options (see plan_options.h).
 */
#include "planner/plan_options.h"
#include "common/macro.h"
#include "common/parse.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

static const char *const fit_words[] = { "contain", "cover", "stretch", NULL };
static const char *const tone_words[] = { "linear", "local", NULL };
static const char *const depth_words[] = { "fit", "cell-mean", NULL };
static const char *const order_words[] = { "none", "serpentine", "tsp", NULL };

#define REAL(id, n, j, lo, hi, what, help) [id] = { id, n, j, PLAN_OPT_REAL, lo, hi, NULL, what, help }
#define WHOLE(id, n, j, lo, hi, what, help) [id] = { id, n, j, PLAN_OPT_WHOLE, lo, hi, NULL, what, help }
#define WORD(id, n, j, w, what, help) [id] = { id, n, j, PLAN_OPT_WORD, 0, 0, w, what, help }
const plan_option_spec_t plan_option_specs[PLAN_OPT__COUNT] = {
	REAL(PLAN_OPT_DIAMETER, "diameter", "diameter", 0.01, 50, "a pit diameter in mm",
	     "pit diameter (default: the material's)"),
	REAL(PLAN_OPT_WALL, "wall", "wall", 0, 50, "a wall thickness in mm", "minimum wall between pits (default 0.2)"),
	REAL(PLAN_OPT_MARGIN, "margin", "margin", 0, 1e4, "a margin in mm", "undrilled border (default 5)"),
	REAL(PLAN_OPT_PITCH, "pitch", "pitch", 0.01, 1e3, "a pitch in mm", "hex pitch instead of a count"),
	WORD(PLAN_OPT_FIT, "fit", "fit", fit_words, "a fit", "image onto the plate (default contain)"),
	WHOLE(PLAN_OPT_ITERATIONS, "iterations", "iterations", 1, 100000, "a number of Lloyd steps",
	      "Lloyd steps (default: the method's)"),
	WORD(PLAN_OPT_TONE, "tone", "tone", tone_words, "a tone mapping", "tone mapping (default local)"),
	WORD(PLAN_OPT_DEPTH, "depth", "depth", depth_words, "a depth method", "albedo per pit (default fit)"),
	REAL(PLAN_OPT_VIEW_SIGMA, "view-sigma", "view_sigma", 0.01, 100, "an eye sigma in pitches",
	     "the eye's blur in pitches, for fit (default 0.5)"),
	WORD(PLAN_OPT_ORDER, "order", "order", order_words, "a drilling order", "drilling order (default tsp)"),
};
#undef REAL
#undef WHOLE
#undef WORD

const plan_option_spec_t *plan_option_find(const char *name)
{
	for (size_t i = 0; i < ARRAY_SIZE(plan_option_specs); i++)
		if (!strcmp(name, plan_option_specs[i].name) || !strcmp(name, plan_option_specs[i].json_name))
			return &plan_option_specs[i];
	return NULL;
}

static void list_words(const plan_option_spec_t *o, char *buf, size_t bufsz)
{
	size_t used = 0;
	buf[0] = 0;
	for (size_t i = 0; o->words[i] && used < bufsz; i++)
		used += (size_t)snprintf(buf + used, bufsz - used, "%s%s", i ? ", " : "", o->words[i]);
}

int plan_option_parse(const plan_option_spec_t *o, const char *text, double *ret, char *err, size_t errsz)
{
	if (o->kind == PLAN_OPT_WORD) {
		for (size_t i = 0; o->words[i]; i++)
			if (!strcmp(text, o->words[i]))
				return *ret = (double)i, 0;
		char words[128];
		list_words(o, words, sizeof words);
		snprintf(err, errsz, "'%s' is not one of %s", text, words);
		return -EINVAL;
	}
	uint64_t whole;
	int r = o->kind == PLAN_OPT_REAL ? parse_real(text, o->lo, o->hi, ret)
					 : parse_unsigned(text, 10, (uint64_t)o->lo, (uint64_t)o->hi, &whole);
	if (r < 0) {
		snprintf(err, errsz, "'%s' is not %s from %.10g to %.10g", text, o->what, o->lo, o->hi);
		return -EINVAL;
	}
	if (o->kind == PLAN_OPT_WHOLE)
		*ret = (double)whole;
	return 0;
}

void plan_option_format(const plan_option_spec_t *o, double value, char *buf, size_t bufsz)
{
	if (o->kind == PLAN_OPT_WORD)
		snprintf(buf, bufsz, "%s", o->words[(size_t)value]);
	else
		snprintf(buf, bufsz, "%.17g", value);
}

static int option_from_json(plan_options_t *ret, const char *key, const json_t *v, char *err, size_t errsz)
{
	const plan_option_spec_t *o = plan_option_find(key);
	if (!o || strcmp(key, o->json_name)) {
		char known[256];
		size_t used = 0;
		for (size_t i = 0; i < ARRAY_SIZE(plan_option_specs) && used < sizeof known; i++)
			used += (size_t)snprintf(known + used, sizeof known - used, "%s%s", i ? ", " : "",
						 plan_option_specs[i].json_name);
		snprintf(err, errsz, "options: unknown member \"%s\"; known: %s", key, known);
		return -EINVAL;
	}
	char text[64], why[200];
	if (o->kind == PLAN_OPT_WORD ? !json_is_string(v)
				     : !(json_is_integer(v) || (o->kind == PLAN_OPT_REAL && json_is_real(v)))) {
		snprintf(err, errsz, "options.%s has the wrong type: it must be %s", key,
			 o->kind == PLAN_OPT_WORD ? "a string" : o->kind == PLAN_OPT_WHOLE ? "an integer" : "a number");
		return -EINVAL;
	}
	if (json_is_string(v))
		snprintf(text, sizeof text, "%s", json_string_value(v));
	else if (json_is_integer(v))
		snprintf(text, sizeof text, "%" JSON_INTEGER_FORMAT, json_integer_value(v));
	else
		snprintf(text, sizeof text, "%.17g", json_real_value(v));
	if (plan_option_parse(o, text, &ret->value[o->id], why, sizeof why) < 0) {
		snprintf(err, errsz, "options.%s: %s", key, why);
		return -ERANGE;
	}
	ret->set |= 1u << o->id;
	return 0;
}

int plan_options_from_json(plan_options_t *ret, const json_t *obj, char *err, size_t errsz)
{
	*ret = (plan_options_t){ 0 };
	if (!obj || json_is_null(obj))
		return 0;
	if (!json_is_object(obj)) {
		snprintf(err, errsz, "options has the wrong type: it must be an object");
		return -EINVAL;
	}
	const char *key;
	json_t *v;
	json_object_foreach((json_t *)obj, key, v) {
		int r = option_from_json(ret, key, v, err, errsz);
		if (r < 0)
			return r;
	}
	return 0;
}

json_t *plan_options_to_json(const plan_options_t *o)
{
	json_t *obj = json_object();
	for (size_t i = 0; obj && i < ARRAY_SIZE(plan_option_specs); i++) {
		const plan_option_spec_t *s = &plan_option_specs[i];
		if (!(o->set & (1u << s->id)))
			continue;
		double v = o->value[s->id];
		json_object_set_new(obj, s->json_name,
				    s->kind == PLAN_OPT_WORD    ? json_string(s->words[(size_t)v])
				    : s->kind == PLAN_OPT_WHOLE ? json_integer((json_int_t)v)
								: json_real(v));
	}
	return obj;
}
