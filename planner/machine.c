/*
 * machine.c — machine profiles: GRBL's defaults, the .machine text format,
 * the search path, and GRBL `$$` dumps.
 *
 * A .machine file is "key = value" lines, `#` comments and optional
 * "[section]" headers that only group keys for the reader
 * (docs/machine-format.md). Every value is checked for range, and an error
 * names file:line and the key, because a wrong acceleration silently makes
 * every estimate wrong and a wrong envelope lets a program crash the tool.
 */
#include "planner/machine.h"
#include "planner/errmsg.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "common/parse.h"

#include <ctype.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdbool.h>
#include <string.h>

#define MACHINE_MAX_BYTES (1024u * 1024u)

/* GRBL 1.1 defaults.h (DEFAULTS_GENERIC): 500 mm/min and 10 mm/s² on every
 * axis, junction deviation 0.010 mm, 200 mm of travel, spindle 0–1000 rpm.
 * GRBL homes to the top of each axis, so a job starts at the far corner. */
void machine_init_grbl_default(machine_t *m)
{
	memset(m, 0, sizeof *m);
	strcpy(m->name, "grbl-default");
	strcpy(m->description, "GRBL 1.1 default settings");
	for (int a = 0; a < 3; a++) {
		m->max_rate[a] = 500;
		m->accel[a] = 10;
		m->travel[a] = 200;
		m->start[a] = 200;
	}
	m->junction_deviation = 0.010;
	m->plate_at[2] = 100;
	m->spindle_min = 0;
	m->spindle_max = 1000;
	m->spindle_spinup = 0;
}

void machine_start_on_plate(const machine_t *m, double ret[3])
{
	for (int a = 0; a < 3; a++)
		ret[a] = m->start[a] - m->plate_at[a];
}

struct key {
	const char *name;
	size_t offset;   /* of the first double in machine_t */
	int count;       /* numbers the value holds */
	double lo, hi;
	bool lo_open;    /* value must be > lo, not >= */
};

/* The physical floor of a rate and an acceleration. Below them a move takes
 * longer than anything worth estimating (a 100 mm hop at 1e-3 mm/min takes
 * 70 days; at 1e-320 mm/s² the time overflows to inf), so such a value is a
 * typo, not a machine. */
#define MACHINE_MIN_RATE 1.0   /* mm/min */
#define MACHINE_MIN_ACCEL 0.1  /* mm/s^2 */

#define K(n, field, c, lo, hi, open) { n, offsetof(machine_t, field), c, lo, hi, open }
static const struct key keys[] = {
	K("max_rate_x", max_rate[0], 1, MACHINE_MIN_RATE, 1e6, false),
	K("max_rate_y", max_rate[1], 1, MACHINE_MIN_RATE, 1e6, false),
	K("max_rate_z", max_rate[2], 1, MACHINE_MIN_RATE, 1e6, false),
	K("accel_x", accel[0], 1, MACHINE_MIN_ACCEL, 1e6, false),
	K("accel_y", accel[1], 1, MACHINE_MIN_ACCEL, 1e6, false),
	K("accel_z", accel[2], 1, MACHINE_MIN_ACCEL, 1e6, false),
	K("junction_deviation", junction_deviation, 1, 0, 10, false),
	K("travel", travel[0], 3, 0, 1e5, true),
	K("plate_at", plate_at[0], 3, 0, 1e5, false),
	K("start", start[0], 3, 0, 1e5, false),
	K("spindle_min", spindle_min, 1, 0, 1e6, false),
	K("spindle_max", spindle_max, 1, 0, 1e6, false),
	K("spindle_spinup", spindle_spinup, 1, 0, 600, false),
};
#undef K

static const struct key *find_key(const char *name)
{
	for (size_t i = 0; i < ARRAY_SIZE(keys); i++)
		if (!strcmp(name, keys[i].name))
			return &keys[i];
	return NULL;
}

/* One number of a key's value, decimal (common/parse.h: no hex, nothing
 * after it), inside the key's range: 0, -EINVAL or -ERANGE. */
static int parse_value(const struct key *k, const char *text, double *out)
{
	double v;
	int r = parse_real(text, -DBL_MAX, DBL_MAX, &v);
	if (r < 0)
		return r;
	if (v < k->lo || v > k->hi || (k->lo_open && v <= k->lo))
		return -ERANGE;
	*out = v;
	return 0;
}

/* "what the value must be", for messages: "> 0 and <= 100000" */
static const char *key_range(const struct key *k, char *buf, size_t sz)
{
	snprintf(buf, sz, "%s %g and <= %g", k->lo_open ? ">" : ">=", k->lo, k->hi);
	return buf;
}

static char *strip(char *s)
{
	while (isspace((unsigned char)*s))
		s++;
	char *e = s + strlen(s);
	while (e > s && isspace((unsigned char)e[-1]))
		*--e = 0;
	return s;
}

/* k->count numbers separated by spaces or commas. */
static int parse_numbers(const struct key *k, const char *value, double *out)
{
	const char *p = value;
	for (int i = 0; i < k->count; i++) {
		char num[64];
		size_t len = strcspn(p, " \t,");
		if (!len || len >= sizeof num)
			return -EINVAL;
		memcpy(num, p, len);
		num[len] = 0;
		int r = parse_value(k, num, &out[i]);
		if (r < 0)
			return r;
		p += len;
		while (isspace((unsigned char)*p) || *p == ',')
			p++;
	}
	return *p ? -EINVAL : 0;
}

static int set_key(machine_t *m, const char *key, const char *value, const char *where,
		   char *err, size_t errsz)
{
	if (!strcmp(key, "name") || !strcmp(key, "description")) {
		char *dst = !strcmp(key, "name") ? m->name : m->description;
		size_t cap = !strcmp(key, "name") ? sizeof m->name : sizeof m->description;
		if (strlen(value) >= cap)
			return errmsg(err, errsz, -EINVAL, "%s: %s: longer than %zu characters", where, key, cap - 1);
		strcpy(dst, value);
		return 0;
	}
	const struct key *k = find_key(key);
	char quoted[160], range[64];
	if (!k)
		return errmsg(err, errsz, -EINVAL, "%s: unknown key '%s' (see docs/machine-format.md)", where,
			      errmsg_quote(quoted, sizeof quoted, key, strlen(key)));
	double v[3];
	int r = parse_numbers(k, value, v);
	errmsg_quote(quoted, sizeof quoted, value, strlen(value));
	if (r == -ERANGE)
		return errmsg(err, errsz, -EINVAL, "%s: %s: '%s' out of range (each value %s)", where, key, quoted,
			      key_range(k, range, sizeof range));
	if (r < 0)
		return errmsg(err, errsz, -EINVAL, "%s: %s: '%s' is not %d decimal number%s", where, key, quoted, k->count,
			      k->count > 1 ? "s" : "");
	memcpy((char *)m + k->offset, v, (size_t)k->count * sizeof(double));
	return 0;
}

/* The envelope must hold the plate corner and the start position, and the
 * spindle range must make sense: checked once after every key is read. */
static int check_profile(const machine_t *m, const char *origin, char *err, size_t errsz)
{
	static const char axis[] = "xyz";
	for (int a = 0; a < 3; a++) {
		if (m->plate_at[a] > m->travel[a])
			return errmsg(err, errsz, -EINVAL, "%s: plate_at: %c = %g lies outside the travel (0..%g)", origin,
				    axis[a], m->plate_at[a], m->travel[a]);
		if (m->start[a] > m->travel[a])
			return errmsg(err, errsz, -EINVAL, "%s: start: %c = %g lies outside the travel (0..%g)", origin,
				    axis[a], m->start[a], m->travel[a]);
	}
	if (m->spindle_max < m->spindle_min)
		return errmsg(err, errsz, -EINVAL, "%s: spindle_max %g is below spindle_min %g", origin, m->spindle_max,
			    m->spindle_min);
	return 0;
}

int machine_parse(machine_t *m, const char *text, const char *origin, char *err, size_t errsz)
{
	machine_init_grbl_default(m);
	m->name[0] = 0;
	m->description[0] = 0;
	/* unless given, the job starts homed at the top corner and the plate
	 * surface sits half-way up the Z travel, whatever the travel is */
	for (int a = 0; a < 3; a++)
		m->start[a] = m->plate_at[a] = NAN;
	_cleanup_free_ char *copy = strdup(text);
	if (!copy)
		return -ENOMEM;
	int lineno = 0;
	for (char *line = copy, *next; line; line = next) {
		next = strchr(line, '\n');
		if (next)
			*next++ = 0;
		lineno++;
		char *hash = strchr(line, '#');
		if (hash)
			*hash = 0;
		char *s = strip(line);
		if (!*s || (*s == '[' && s[strlen(s) - 1] == ']'))
			continue;
		char where[PATH_MAX + 32];
		snprintf(where, sizeof where, "%s:%d", origin, lineno);
		char *eq = strchr(s, '=');
		char quoted[160];
		if (!eq)
			return errmsg(err, errsz, -EINVAL, "%s: expected 'key = value', got '%s'", where,
				      errmsg_quote(quoted, sizeof quoted, s, strlen(s)));
		*eq = 0;
		int r = set_key(m, strip(s), strip(eq + 1), where, err, errsz);
		if (r < 0)
			return r;
	}
	if (!m->name[0])
		snprintf(m->name, sizeof m->name, "%s", origin);
	for (int a = 0; a < 3; a++) {
		if (isnan(m->start[a]))
			m->start[a] = m->travel[a];
		if (isnan(m->plate_at[a]))
			m->plate_at[a] = a == 2 ? m->travel[2] / 2 : 0;
	}
	return check_profile(m, origin, err, errsz);
}

/* The source tree's etc/machines, found from the running program: build/pitmill
 * and build/tests/test_x both live under it. */
static int source_tree_dir(char *out, size_t outsz)
{
	char exe[PATH_MAX];
	ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
	if (n <= 0)
		return -ENOENT;
	exe[n] = 0;
	for (int up = 0; up < 4; up++) {
		char *slash = strrchr(exe, '/');
		if (!slash)
			break;
		*slash = 0;
		if (snprintf(out, outsz, "%s/etc/machines", exe) >= (int)outsz)
			return -ENAMETOOLONG;
		if (access(out, R_OK | X_OK) == 0)
			return 0;
	}
	return -ENOENT;
}

static int load_file(machine_t *m, const char *path, char *err, size_t errsz)
{
	_cleanup_free_ char *text = NULL;
	int r = read_file_full(path, MACHINE_MAX_BYTES, &text, NULL);
	if (r < 0)
		return errmsg(err, errsz, r, "%s: cannot read machine profile: %s", path, strerror(-r));
	return machine_parse(m, text, path, err, errsz);
}

int machine_load(machine_t *m, const char *name, char *err, size_t errsz)
{
	size_t len = strlen(name);
	if (strchr(name, '/') || (len > 8 && !strcmp(name + len - 8, ".machine")))
		return load_file(m, name, err, errsz);
	if (!len || len > 64)
		return errmsg(err, errsz, -EINVAL, "machine profile name '%s' is not a name (give a path or one of etc/machines)", name);

	char dirs[1024] = "", here[PATH_MAX];
	const char *env = getenv("PITMILL_MACHINES");
	if (env && *env)
		snprintf(dirs, sizeof dirs, "%s:", env);
	if (source_tree_dir(here, sizeof here) == 0)
		strncat(dirs, here, sizeof dirs - strlen(dirs) - 2), strcat(dirs, ":");
	strncat(dirs, PITMILL_DATADIR "/machines", sizeof dirs - strlen(dirs) - 1);

	_cleanup_free_ char *list = strdup(dirs);
	if (!list)
		return -ENOMEM;
	for (char *dir = strtok(list, ":"); dir; dir = strtok(NULL, ":")) {
		char path[PATH_MAX];
		snprintf(path, sizeof path, "%s/%s.machine", dir, name);
		if (access(path, F_OK) == 0)
			return load_file(m, path, err, errsz);
	}
	return errmsg(err, errsz, -ENOENT, "no machine profile '%s' in %s (set PITMILL_MACHINES or give a path)", name, dirs);
}

/* The `$$` settings the planner uses and the profile key each one sets
 * (`$130`–`$132` are one axis each of `travel`), held to that key's range. */
static const struct grbl_setting {
	int id;
	const char *key;
	int axis;
} grbl_settings[] = {
	{ 11, "junction_deviation", 0 },
	{ 110, "max_rate_x", 0 }, { 111, "max_rate_y", 0 }, { 112, "max_rate_z", 0 },
	{ 120, "accel_x", 0 },    { 121, "accel_y", 0 },    { 122, "accel_z", 0 },
	{ 130, "travel", 0 },     { 131, "travel", 1 },     { 132, "travel", 2 },
};

/* `$$` lines look like "$110=500.000" (GRBL 1.1 drops the old "(x max rate)"
 * comments, but older firmware prints them, so anything after the number and
 * a space or '(' is allowed). Only the settings the planner uses are read. */
int machine_apply_grbl_settings(machine_t *m, const char *text, const char *origin, char *err, size_t errsz)
{
	int lineno = 0, found = 0;
	for (const char *line = text; line && *line; lineno++) {
		const char *nl = strchr(line, '\n');
		const char *p = line;
		line = nl ? nl + 1 : NULL;
		while (*p == ' ' || *p == '\t')
			p++;
		if (*p != '$')
			continue;
		char *end;
		long id = strtol(p + 1, &end, 10);
		if (end == p + 1 || *end != '=')
			continue; /* "$N0=..." startup lines and the like */
		const struct grbl_setting *g = NULL;
		for (size_t i = 0; i < ARRAY_SIZE(grbl_settings) && !g; i++)
			if (grbl_settings[i].id == id)
				g = &grbl_settings[i];
		if (!g)
			continue;
		const char *vp = end + 1;
		size_t len = strcspn(vp, " \t\r\n(");
		char num[64], range[64];
		snprintf(num, sizeof num, "%.*s", (int)MIN(len, sizeof num - 1), vp);
		const struct key *k = find_key(g->key);
		double v;
		int r = len < sizeof num ? parse_value(k, num, &v) : -EINVAL;
		if (r == -ERANGE)
			return errmsg(err, errsz, -EINVAL, "%s:%d: $%ld = %s is out of range for %s (%s)", origin, lineno + 1,
				      id, num, g->key, key_range(k, range, sizeof range));
		if (r < 0)
			return errmsg(err, errsz, -EINVAL, "%s:%d: $%ld: '%.*s' is not a decimal number", origin, lineno + 1,
				      id, (int)strcspn(vp, "\r\n"), vp);
		((double *)((char *)m + k->offset))[g->axis] = v;
		found++;
	}
	if (!found)
		return errmsg(err, errsz, -EINVAL, "%s: no GRBL settings ($11, $110-$112, $120-$122, $130-$132) found; "
			    "is it the output of '$$'?", origin);
	for (int a = 0; a < 3; a++) {
		m->plate_at[a] = MIN(m->plate_at[a], m->travel[a]);
		m->start[a] = MIN(m->start[a], m->travel[a]);
	}
	return 0;
}

int machine_load_grbl_settings(machine_t *m, const char *path, char *err, size_t errsz)
{
	_cleanup_free_ char *text = NULL;
	int r = read_file_full(path, MACHINE_MAX_BYTES, &text, NULL);
	if (r < 0)
		return errmsg(err, errsz, r, "%s: cannot read GRBL settings: %s", path, strerror(-r));
	return machine_apply_grbl_settings(m, text, path, err, errsz);
}
