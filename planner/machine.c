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

#include <ctype.h>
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

#define K(n, field, c, lo, hi, open) { n, offsetof(machine_t, field), c, lo, hi, open }
static const struct key keys[] = {
	K("max_rate_x", max_rate[0], 1, 0, 1e6, true),
	K("max_rate_y", max_rate[1], 1, 0, 1e6, true),
	K("max_rate_z", max_rate[2], 1, 0, 1e6, true),
	K("accel_x", accel[0], 1, 0, 1e6, true),
	K("accel_y", accel[1], 1, 0, 1e6, true),
	K("accel_z", accel[2], 1, 0, 1e6, true),
	K("junction_deviation", junction_deviation, 1, 0, 10, false),
	K("travel", travel[0], 3, 0, 1e5, true),
	K("plate_at", plate_at[0], 3, 0, 1e5, false),
	K("start", start[0], 3, 0, 1e5, false),
	K("spindle_min", spindle_min, 1, 0, 1e6, false),
	K("spindle_max", spindle_max, 1, 0, 1e6, false),
	K("spindle_spinup", spindle_spinup, 1, 0, 600, false),
};
#undef K

static char *strip(char *s)
{
	while (isspace((unsigned char)*s))
		s++;
	char *e = s + strlen(s);
	while (e > s && isspace((unsigned char)e[-1]))
		*--e = 0;
	return s;
}

static int parse_numbers(const struct key *k, const char *value, double *out)
{
	const char *p = value;
	for (int i = 0; i < k->count; i++) {
		char *end;
		errno = 0;
		double v = strtod(p, &end);
		if (end == p || errno || !isfinite(v))
			return -EINVAL;
		if (v < k->lo || v > k->hi || (k->lo_open && v <= k->lo))
			return -ERANGE;
		out[i] = v;
		p = end;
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
	for (size_t i = 0; i < ARRAY_SIZE(keys); i++) {
		const struct key *k = &keys[i];
		if (strcmp(key, k->name))
			continue;
		double v[3];
		int r = parse_numbers(k, value, v);
		if (r == -ERANGE)
			return errmsg(err, errsz, -EINVAL, "%s: %s: '%s' out of range (each value %s %g and <= %g)", where,
				    key, value, k->lo_open ? ">" : ">=", k->lo, k->hi);
		if (r < 0)
			return errmsg(err, errsz, -EINVAL, "%s: %s: '%s' is not %d number%s", where, key, value, k->count,
				    k->count > 1 ? "s" : "");
		memcpy((char *)m + k->offset, v, (size_t)k->count * sizeof(double));
		return 0;
	}
	return errmsg(err, errsz, -EINVAL, "%s: unknown key '%s' (see docs/machine-format.md)", where, key);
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
		if (!eq)
			return errmsg(err, errsz, -EINVAL, "%s: expected 'key = value', got '%s'", where, s);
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

/* `$$` lines look like "$110=500.000" (GRBL 1.1 drops the old "(x max rate)"
 * comments, but older firmware prints them, so anything after the number is
 * allowed). Only the settings the planner uses are read. */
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
		const char *vp = end + 1;
		errno = 0;
		double v = strtod(vp, &end);
		if (end == vp || errno || !isfinite(v))
			return errmsg(err, errsz, -EINVAL, "%s:%d: $%ld: '%.*s' is not a number", origin, lineno + 1, id,
				    (int)strcspn(vp, "\r\n"), vp);
		double *dst = NULL;
		bool positive = true;
		if (id == 11)
			dst = &m->junction_deviation, positive = false;
		else if (id >= 110 && id <= 112)
			dst = &m->max_rate[id - 110];
		else if (id >= 120 && id <= 122)
			dst = &m->accel[id - 120];
		else if (id >= 130 && id <= 132)
			dst = &m->travel[id - 130];
		if (!dst)
			continue;
		if (v < 0 || (positive && v <= 0))
			return errmsg(err, errsz, -EINVAL, "%s:%d: $%ld = %g must be %s", origin, lineno + 1, id, v,
				    positive ? "positive" : "non-negative");
		*dst = v;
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
