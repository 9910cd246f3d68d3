/*
 * params.c — see params.h.
 */
#include "daemon/params.h"
#include "common/macro.h"
#include "common/parse.h"

#include <ctype.h>
#include <math.h>
#include <string.h>

static const char *const methods[] = { "hex", "paper", "ccpd" };

void params_defaults(job_params_t *p)
{
	/* The planner's own defaults (planner/planner.h), so a bare submit plans
	 * what `pitmill plan` would. */
	*p = (job_params_t){ .width = 130, .height = 130, .pits = 0, .lambda = 4, .seed = 1 };
	snprintf(p->material, sizeof p->material, "wood");
	snprintf(p->method, sizeof p->method, "ccpd");
}

/* A number followed by one optional unit letter from `units`, scaled by the
 * matching factor. */
static int parse_scaled(const char *s, const char *units, const uint64_t *factors, uint64_t *ret)
{
	if (!isdigit((unsigned char)*s))
		return -EINVAL;
	char *end;
	errno = 0;
	unsigned long long v = strtoull(s, &end, 10);
	if (errno)
		return -ERANGE;
	uint64_t f = 1;
	if (*end) {
		const char *u = strchr(units, *end);
		if (!u || end[1])
			return -EINVAL;
		f = factors[u - units];
	}
	if (v > UINT64_MAX / f)
		return -ERANGE;
	*ret = v * f;
	return 0;
}

int parse_size(const char *s, uint64_t *ret)
{
	static const uint64_t f[] = { 1024, 1024, 1u << 20, 1u << 20, 1u << 30, 1u << 30 };
	return parse_scaled(s, "kKmMgG", f, ret);
}

int parse_duration(const char *s, uint64_t *ret_usec)
{
	static const uint64_t f[] = { 1000000, 60000000, 3600000000ull, 86400000000ull };
	uint64_t secs_scaled;
	int r = parse_scaled(s, "smhd", f, &secs_scaled);
	if (r < 0)
		return r;
	/* A bare number is seconds. */
	bool bare = isdigit((unsigned char)s[strlen(s) - 1]);
	if (bare && secs_scaled > UINT64_MAX / 1000000)
		return -ERANGE;
	*ret_usec = bare ? secs_scaled * 1000000 : secs_scaled;
	return 0;
}

static int bad(char *err, size_t errsz, const char *key, const char *value, const char *allowed)
{
	snprintf(err, errsz, "%s = \"%s\" is not valid; allowed: %s", key, value, allowed);
	return -EINVAL;
}

static int set_name(char *dst, size_t dstsz, const char *key, const char *value, char *err, size_t errsz)
{
	size_t n = strlen(value);
	if (n == 0 || n >= dstsz)
		return bad(err, errsz, key, value, "a name of 1 to 63 characters");
	for (size_t i = 0; i < n; i++)
		if (!isalnum((unsigned char)value[i]) && !strchr("-_.", value[i]))
			return bad(err, errsz, key, value, "letters, digits, '-', '_' and '.'");
	memcpy(dst, value, n + 1);
	return 0;
}

int params_set(job_params_t *p, const char *key, const char *value, char *err, size_t errsz)
{
	if (!strcmp(key, "material"))
		return set_name(p->material, sizeof p->material, key, value, err, errsz);
	if (!strcmp(key, "size")) {
		char *x = strchr(value, 'x');
		char w[32], h[32];
		if (!x || (size_t)(x - value) >= sizeof w || strlen(x + 1) >= sizeof h)
			return bad(err, errsz, key, value, "WIDTHxHEIGHT in mm, each 1..2000, e.g. 130x130");
		memcpy(w, value, (size_t)(x - value));
		w[x - value] = 0;
		snprintf(h, sizeof h, "%s", x + 1);
		double wv, hv;
		if (parse_real(w, 1, 2000, &wv) < 0 || parse_real(h, 1, 2000, &hv) < 0)
			return bad(err, errsz, key, value, "WIDTHxHEIGHT in mm, each 1..2000, e.g. 130x130");
		p->width = wv;
		p->height = hv;
		return 0;
	}
	if (!strcmp(key, "pits")) {
		uint64_t v;
		if (parse_unsigned(value, 10, 0, PARAMS_MAX_PITS, &v) < 0)
			return bad(err, errsz, key, value, "an integer 0..1000000 (0: one pit per calibration cell)");
		p->pits = (unsigned)v;
		return 0;
	}
	if (!strcmp(key, "lambda")) {
		if (parse_real(value, 0, 1000, &p->lambda) < 0)
			return bad(err, errsz, key, value, "a number 0..1000");
		return 0;
	}
	if (!strcmp(key, "method")) {
		for (size_t i = 0; i < ARRAY_SIZE(methods); i++)
			if (!strcmp(value, methods[i]))
				return snprintf(p->method, sizeof p->method, "%s", value), 0;
		return bad(err, errsz, key, value, "hex, paper or ccpd");
	}
	if (!strcmp(key, "seed")) {
		if (parse_unsigned(value, 10, 0, UINT64_MAX, &p->seed) < 0)
			return bad(err, errsz, key, value, "a non-negative integer");
		return 0;
	}
	snprintf(err, errsz, "unknown parameter \"%s\"; known: material, size, pits, lambda, method, seed", key);
	return -ENOENT;
}

int params_from_json(job_params_t *p, const json_t *obj, char *err, size_t errsz)
{
	static const char *const keys[] = { "material", "size", "pits", "lambda", "method", "seed" };
	for (size_t i = 0; i < ARRAY_SIZE(keys); i++) {
		json_t *v = json_object_get(obj, keys[i]);
		if (!v || json_is_null(v))
			continue;
		char text[64];
		if (json_is_string(v))
			snprintf(text, sizeof text, "%s", json_string_value(v));
		else if (json_is_integer(v))
			snprintf(text, sizeof text, "%" JSON_INTEGER_FORMAT, json_integer_value(v));
		else if (json_is_real(v) && !strcmp(keys[i], "lambda"))
			snprintf(text, sizeof text, "%.17g", json_real_value(v));
		else {
			snprintf(err, errsz, "\"%s\" has the wrong type", keys[i]);
			return -EINVAL;
		}
		int r = params_set(p, keys[i], text, err, errsz);
		if (r < 0)
			return -EINVAL;
	}
	json_t *options = json_object_get(obj, "options");
	return options ? plan_options_from_json(&p->options, options, err, errsz) : 0;
}

json_t *params_to_json(const job_params_t *p)
{
	char size[64];
	snprintf(size, sizeof size, "%gx%g", p->width, p->height);
	char seed[32];
	snprintf(seed, sizeof seed, "%llu", (unsigned long long)p->seed);
	return json_pack("{s:s,s:s,s:f,s:f,s:i,s:f,s:s,s:s,s:o}", "material", p->material, "size", size, "width",
			 p->width, "height", p->height, "pits", (json_int_t)p->pits, "lambda", p->lambda, "method",
			 p->method, "seed", seed, "options", plan_options_to_json(&p->options));
}
