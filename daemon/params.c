/*
 * params.c — see params.h.
 */
#include "daemon/params.h"
#include "common/macro.h"
#include "common/material_path.h"
#include "common/parse.h"

#include <ctype.h>
#include <dirent.h>
#include <limits.h>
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

/* The JSON type each member must have: numbers as numbers, names and the
 * size as strings. `seed` may also be a string of digits, the form job
 * objects and params.json give it in, since a 64-bit unsigned number does
 * not fit every JSON reader's integers. */
static const struct json_param {
	const char *key;
	json_type type;       /* JSON_REAL: any number */
	const char *want;
} json_params[] = {
	{ "material", JSON_STRING, "a string (a material name)" },
	{ "size", JSON_STRING, "a string \"WIDTHxHEIGHT\" in mm" },
	{ "pits", JSON_INTEGER, "an integer" },
	{ "lambda", JSON_REAL, "a number" },
	{ "method", JSON_STRING, "a string (hex, paper or ccpd)" },
	{ "seed", JSON_INTEGER, "an integer" },
};

static bool json_param_typed_right(const struct json_param *k, const json_t *v)
{
	if (k->type == JSON_REAL)
		return json_is_number(v);
	if (!strcmp(k->key, "seed") && json_is_string(v))
		return true;
	return json_typeof(v) == k->type;
}

int params_from_json(job_params_t *p, const json_t *obj, char *err, size_t errsz)
{
	for (size_t i = 0; i < ARRAY_SIZE(json_params); i++) {
		const struct json_param *k = &json_params[i];
		json_t *v = json_object_get(obj, k->key);
		if (!v || json_is_null(v))
			continue;
		if (!json_param_typed_right(k, v)) {
			snprintf(err, errsz, "\"%s\" must be %s", k->key, k->want);
			return -EINVAL;
		}
		char text[64];
		if (json_is_string(v))
			snprintf(text, sizeof text, "%s", json_string_value(v));
		else if (json_is_integer(v))
			snprintf(text, sizeof text, "%" JSON_INTEGER_FORMAT, json_integer_value(v));
		else
			snprintf(text, sizeof text, "%.17g", json_real_value(v));
		int r = params_set(p, k->key, text, err, errsz);
		if (r < 0)
			return -ERANGE;
	}
	json_t *options = json_object_get(obj, "options");
	return options ? plan_options_from_json(&p->options, options, err, errsz) : 0;
}

json_t *params_member_json(const job_params_t *p, const char *key)
{
	if (!strcmp(key, "pits"))
		return json_integer((json_int_t)p->pits);
	if (!strcmp(key, "lambda"))
		return json_real(p->lambda);
	if (!strcmp(key, "seed") && p->seed <= INT64_MAX)
		return json_integer((json_int_t)p->seed);
	json_t *all = params_to_json(p);
	json_t *v = json_incref(json_object_get(all, key));
	json_decref(all);
	return v;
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

#define MAX_LISTED_MATERIALS 64

typedef struct material_names {
	char name[MAX_LISTED_MATERIALS][64];
	size_t n;
} material_names_t;

static void closedirp(DIR **d)
{
	if (*d)
		closedir(*d);
}

/* Adds NAME of each DIR/NAME.material to `names`, once each. */
static void find_materials(const char *dir, material_names_t *names)
{
	_cleanup_(closedirp) DIR *d = opendir(dir);
	if (!d)
		return;
	for (struct dirent *de; (de = readdir(d)) && names->n < MAX_LISTED_MATERIALS;) {
		size_t n = strlen(de->d_name);
		if (n <= 9 || n - 9 >= sizeof names->name[0] || strcmp(de->d_name + n - 9, ".material"))
			continue;
		char name[sizeof names->name[0]];
		snprintf(name, sizeof name, "%.*s", (int)(n - 9), de->d_name);
		bool seen = false;
		for (size_t i = 0; i < names->n && !seen; i++)
			seen = !strcmp(names->name[i], name);
		if (!seen)
			memcpy(names->name[names->n++], name, sizeof name);
	}
}

static int compare_names(const void *a, const void *b)
{
	return strcmp(a, b);
}

int params_check_material(const char *name, char *err, size_t errsz)
{
	char dirs[3 * PATH_MAX + 64];
	material_search_path(dirs, sizeof dirs);
	material_names_t known = { .n = 0 };
	for (char *save = NULL, *dir = strtok_r(dirs, ":", &save); dir; dir = strtok_r(NULL, ":", &save)) {
		char path[PATH_MAX + 128];
		snprintf(path, sizeof path, "%s/%s.material", dir, name);
		if (access(path, R_OK) == 0)
			return 0;
		find_materials(dir, &known);
	}
	qsort(known.name, known.n, sizeof known.name[0], compare_names);
	char list[MAX_LISTED_MATERIALS * 66] = "";
	for (size_t i = 0, used = 0; i < known.n && used < sizeof list; i++)
		used += (size_t)snprintf(list + used, sizeof list - used, "%s%s", i ? ", " : "", known.name[i]);
	snprintf(err, errsz, "material = \"%s\" is not one this pitmilld knows; known: %s", name,
		 known.n ? list : "none (the operator has installed no material files)");
	return -ENOENT;
}
