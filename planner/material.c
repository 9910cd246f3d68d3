/*
 * material.c — reading .material files and the albedo(depth) curve.
 *
 * The format is line-oriented `key = value` with `#` comments (docs/
 * material-format.md). Scalar keys are described by one table (range,
 * required or not), repeated keys (`sample`, `sprite`) by their own
 * parsers; every complaint names file:line and the key. After the last
 * line the whole is checked: depths start at 0 and increase, albedo never
 * increases with depth (the paper's monotone curve) and does fall overall,
 * the deepest allowed pit lies within the measured samples, and the pit
 * fits in its calibration cell.
 */
#include "planner/material.h"
#include "common/material_path.h"
#include "planner/plan.h"
#include "planner/errmsg.h"
#include "common/parse.h"
#include "common/fileio.h"
#include "common/macro.h"

#include <ctype.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#define MATERIAL_MAX_BYTES (1u << 20)

/* "WHERE: message" into err (WHERE is file:line, or the file); -EINVAL. */
static int fail_at(char *err, size_t errsz, const char *where, const char *fmt, ...) _printf_(4, 5);
static int fail_at(char *err, size_t errsz, const char *where, const char *fmt, ...)
{
	if (!err || !errsz)
		return -EINVAL;
	int n = snprintf(err, errsz, "%s: ", where);
	if (n >= 0 && (size_t)n < errsz) {
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(err + n, errsz - (size_t)n, fmt, ap);
		va_end(ap);
	}
	return -EINVAL;
}

static const struct scalar_key {
	const char *key;
	size_t offset;
	double lo, hi;
	bool zero_ok;   /* 0 (not known) is allowed besides [lo, hi] */
	bool required;
	const char *unit;
} scalar_keys[] = {
	{ "cell_area", offsetof(material_t, cell_area), MATERIAL_CELL_AREA_MIN, MATERIAL_CELL_AREA_MAX, false, true, "mm^2" },
	{ "pit_diameter", offsetof(material_t, pit_diameter), MATERIAL_DIAMETER_MIN, MATERIAL_DIAMETER_MAX, false, true, "mm" },
	{ "max_depth", offsetof(material_t, max_depth), MATERIAL_DEPTH_MIN, MATERIAL_DEPTH_MAX, false, true, "mm" },
	{ "plunge_feed", offsetof(material_t, plunge_feed), MATERIAL_FEED_MIN, MATERIAL_FEED_MAX, false, true, "mm/min" },
	{ "spindle_rpm", offsetof(material_t, spindle_rpm), MATERIAL_RPM_MIN, MATERIAL_RPM_MAX, true, true, "rev/min" },
};

/* 1-63 letters, digits, '_', '-' or '.': what `name =` may be and what the
 * search path is searched for. */
static bool is_material_name(const char *s)
{
	size_t n = strlen(s);
	return n > 0 && n < sizeof ((material_t *)0)->name &&
	       !s[strspn(s, "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.")];
}

static char *trim(char *s)
{
	while (isspace((unsigned char)*s))
		s++;
	char *e = s + strlen(s);
	while (e > s && isspace((unsigned char)e[-1]))
		*--e = '\0';
	return s;
}

/* A finite number that is the whole of `s` once trimmed (which cuts the
 * trailing space off `s` in place). */
static bool parse_number(char *s, double *out)
{
	return parse_real(trim(s), -DBL_MAX, DBL_MAX, out) == 0;
}

/* "DEPTH ALBEDO" */
static int parse_sample(material_t *m, char *value, const char *where, char *err, size_t errsz)
{
	char *sp = value + strcspn(value, " \t");
	if (!*sp)
		return fail_at(err, errsz, where, "sample: expected \"DEPTH_MM ALBEDO\", got \"%s\"", value);
	*sp++ = '\0';
	double d, a;
	if (!parse_number(value, &d) || !parse_number(sp, &a))
		return fail_at(err, errsz, where, "sample: \"%s %s\" is not two numbers (depth in mm, albedo)", value,
			    trim(sp));
	if (m->n_samples == MATERIAL_MAX_SAMPLES)
		return fail_at(err, errsz, where, "sample: more than %d samples", MATERIAL_MAX_SAMPLES);
	if (d < 0 || !(a > 0 && a <= 1))
		return fail_at(err, errsz, where, "sample: depth %g must be >= 0 and albedo %g in (0, 1]", d, a);
	if (m->n_samples > 0) {
		double pd = m->depth[m->n_samples - 1], pa = m->albedo[m->n_samples - 1];
		if (d <= pd)
			return fail_at(err, errsz, where, "sample: depths must increase (%g after %g)", d, pd);
		if (a > pa)
			return fail_at(err, errsz, where, "sample: albedo %g at %g mm is brighter than %g at %g mm; "
				    "a deeper pit never makes its cell brighter", a, d, pa, pd);
	} else if (d != 0)
		return fail_at(err, errsz, where, "sample: the first sample must be at depth 0 (the bare surface), not %g", d);
	m->depth[m->n_samples] = d;
	m->albedo[m->n_samples++] = a;
	return 0;
}

/* "DEPTH PATH", the path relative to the material file's directory */
static int parse_sprite(material_t *m, char *value, const char *filename, const char *where, char *err, size_t errsz)
{
	char *sp = value + strcspn(value, " \t");
	double d;
	if (!*sp)
		return fail_at(err, errsz, where, "sprite: expected \"DEPTH_MM FILE\", got \"%s\"", value);
	*sp++ = '\0';
	char *file = trim(sp);
	if (!parse_number(value, &d) || d < 0 || !*file)
		return fail_at(err, errsz, where, "sprite: expected \"DEPTH_MM FILE\" with depth >= 0");
	if (m->n_sprites == MATERIAL_MAX_SPRITES)
		return fail_at(err, errsz, where, "sprite: more than %d sprites", MATERIAL_MAX_SPRITES);
	const char *slash = filename ? strrchr(filename, '/') : NULL;
	int dir_len = file[0] == '/' || !slash ? 0 : (int)(slash - filename + 1);
	int n = snprintf(m->sprite_path[m->n_sprites], sizeof m->sprite_path[0], "%.*s%s", dir_len, filename ? filename : "",
			 file);
	if (n < 0 || (size_t)n >= sizeof m->sprite_path[0])
		return fail_at(err, errsz, where, "sprite: path too long");
	m->sprite_depth[m->n_sprites++] = d;
	return 0;
}

static int check_whole(const material_t *m, const bool *seen, const char *file, char *err, size_t errsz)
{
	if (!m->name[0])
		return fail_at(err, errsz, file, "name: missing (e.g. \"name = wood\")");
	for (size_t k = 0; k < ARRAY_SIZE(scalar_keys); k++)
		if (scalar_keys[k].required && !seen[k])
			return fail_at(err, errsz, file, "%s: missing (%s)", scalar_keys[k].key, scalar_keys[k].unit);
	if (m->n_samples < 2)
		return fail_at(err, errsz, file, "sample: at least two \"sample = DEPTH ALBEDO\" lines are needed, found %zu",
			       m->n_samples);
	if (m->max_depth > m->depth[m->n_samples - 1] + 1e-12)
		return fail_at(err, errsz, file, "max_depth: %g mm is deeper than the deepest sample (%g mm); "
			    "the curve cannot be extrapolated", m->max_depth, m->depth[m->n_samples - 1]);
	if (!(material_albedo_at(m, m->max_depth) < m->albedo[0]))
		return fail_at(err, errsz, file, "sample: albedo does not fall between depth 0 and max_depth %g mm, "
			    "so no image can be shown", m->max_depth);
	double pit_area = M_PI * m->pit_diameter * m->pit_diameter / 4;
	if (!(pit_area < m->cell_area))
		return fail_at(err, errsz, file, "cell_area: %g mm^2 is smaller than a %g mm pit (%g mm^2)", m->cell_area,
			    m->pit_diameter, pit_area);
	for (size_t s = 0; s < m->n_sprites; s++)
		if (m->sprite_depth[s] > m->max_depth + 1e-12)
			return fail_at(err, errsz, file, "sprite: depth %g is deeper than max_depth %g", m->sprite_depth[s],
				    m->max_depth);
	return 0;
}

int material_parse(material_t *m, const char *text, size_t len, const char *filename, char *err, size_t errsz)
{
	const char *file = filename ? filename : "material";
	bool seen[ARRAY_SIZE(scalar_keys)] = { false }, seen_name = false, seen_estimated = false;
	memset(m, 0, sizeof *m);
	if (filename)
		snprintf(m->path, sizeof m->path, "%s", filename);
	size_t line_no = 0;
	for (size_t pos = 0; pos < len;) {
		size_t eol = pos;
		while (eol < len && text[eol] != '\n')
			eol++;
		char line[1024], where[1100];
		line_no++;
		snprintf(where, sizeof where, "%s:%zu", file, line_no);
		if (eol - pos >= sizeof line)
			return fail_at(err, errsz, where, "line longer than %zu characters", sizeof line - 1);
		if (memchr(text + pos, '\0', eol - pos))
			return fail_at(err, errsz, where, "a NUL byte in the line; is this a text file?");
		memcpy(line, text + pos, eol - pos);
		line[eol - pos] = '\0';
		pos = eol + 1;
		line[strcspn(line, "#")] = '\0';
		char *s = trim(line);
		if (!*s)
			continue;
		char *eq = strchr(s, '=');
		char quoted[160];
		if (!eq)
			return fail_at(err, errsz, where, "expected \"key = value\", got \"%s\"",
				       errmsg_quote(quoted, sizeof quoted, s, strlen(s)));
		*eq = '\0';
		char *key = trim(s), *value = trim(eq + 1);
		if (!*value)
			return fail_at(err, errsz, where, "%s: no value after '='", key);
		if (!strcmp(key, "name")) {
			if (seen_name)
				return fail_at(err, errsz, where, "name: given twice");
			if (!is_material_name(value))
				return fail_at(err, errsz, where, "name: \"%s\" must be 1-63 letters, digits, '_', '-' or '.'", value);
			strcpy(m->name, value);
			seen_name = true;
		} else if (!strcmp(key, "estimated")) {
			if (seen_estimated)
				return fail_at(err, errsz, where, "estimated: given twice");
			if (strcmp(value, "true") && strcmp(value, "false"))
				return fail_at(err, errsz, where, "estimated: \"%s\" must be true or false", value);
			m->estimated = !strcmp(value, "true");
			seen_estimated = true;
		} else if (!strcmp(key, "sample")) {
			int r = parse_sample(m, value, where, err, errsz);
			if (r < 0)
				return r;
		} else if (!strcmp(key, "sprite")) {
			int r = parse_sprite(m, value, filename, where, err, errsz);
			if (r < 0)
				return r;
		} else {
			size_t k = 0;
			while (k < ARRAY_SIZE(scalar_keys) && strcmp(key, scalar_keys[k].key))
				k++;
			if (k == ARRAY_SIZE(scalar_keys))
				return fail_at(err, errsz, where, "unknown key \"%s\" (known: name, estimated, cell_area, pit_diameter, "
					    "max_depth, plunge_feed, spindle_rpm, sample, sprite)",
					    errmsg_quote(quoted, sizeof quoted, key, strlen(key)));
			const struct scalar_key *sk = &scalar_keys[k];
			double v;
			if (seen[k])
				return fail_at(err, errsz, where, "%s: given twice", key);
			if (!parse_number(value, &v) || ((v < sk->lo || v > sk->hi) && !(sk->zero_ok && v == 0)))
				return fail_at(err, errsz, where, "%s: \"%s\" must be %sa number in [%g, %g] %s", key, value,
					    sk->zero_ok ? "0 (not known) or " : "", sk->lo, sk->hi, sk->unit);
			*(double *)((char *)m + sk->offset) = v;
			seen[k] = true;
		}
	}
	return check_whole(m, seen, file, err, errsz);
}

int material_load(material_t *m, const char *path, char *err, size_t errsz)
{
	_cleanup_free_ char *text = NULL;
	size_t len;
	int r = read_file_full(path, MATERIAL_MAX_BYTES, &text, &len);
	if (r < 0)
		return fail_at(err, errsz, path, "cannot read material: %s", strerror(-r)), r;
	return material_parse(m, text, len, path, err, errsz);
}

int material_find(material_t *m, const char *name_or_path, char *err, size_t errsz)
{
	size_t n = strlen(name_or_path);
	if (strchr(name_or_path, '/') || (n > 9 && !strcmp(name_or_path + n - 9, ".material")))
		return material_load(m, name_or_path, err, errsz);
	if (!is_material_name(name_or_path))
		return fail_at(err, errsz, "material", "\"%s\" is not a material name (letters, digits, '_', '-', '.') or a path",
			       name_or_path);

	char dirs[3 * PATH_MAX + 64];
	material_search_path(dirs, sizeof dirs);

	char searched[sizeof dirs];
	memcpy(searched, dirs, sizeof dirs);
	for (char *save = NULL, *dir = strtok_r(dirs, ":", &save); dir; dir = strtok_r(NULL, ":", &save)) {
		char path[PATH_MAX + 128];
		snprintf(path, sizeof path, "%s/%s.material", dir, name_or_path);
		if (access(path, F_OK) == 0)
			return material_load(m, path, err, errsz);
	}
	return fail_at(err, errsz, "material", "\"%s\" not found in %s (give a path to a .material file, or set "
		    "PITMILL_MATERIALS to a directory of them)", name_or_path, searched), -ENOENT;
}

int material_check_plan(const plan_t *plan, char *err, size_t errsz)
{
	if (!is_material_name(plan->material))
		return 0; /* nothing the search path could hold */
	material_t m;
	char why[1536];
	int r = material_find(&m, plan->material, why, sizeof why);
	if (r == -ENOENT)
		return 0;
	if (r < 0)
		return errmsg(err, errsz, r, "the plan's material \"%s\" cannot be checked: %s", plan->material, why);
	if (plan->max_depth > m.max_depth + 1e-9)
		return errmsg(err, errsz, -EDOM, "the plan's material \"%s\" claims max_depth %g mm, but %s allows at most %g mm; "
				"re-plan from the material, or name another material", plan->material, plan->max_depth, m.path,
				m.max_depth);
	if (plan->plunge_feed > m.plunge_feed * (1 + 1e-9))
		return errmsg(err, errsz, -EDOM, "the plan's material \"%s\" claims plunge_feed %g mm/min, but %s gives "
			      "%g mm/min; re-plan from the material, or name another material", plan->material,
			      plan->plunge_feed, m.path, m.plunge_feed);
	return 0;
}

double material_albedo_at(const material_t *m, double depth)
{
	if (depth <= m->depth[0])
		return m->albedo[0];
	for (size_t i = 1; i < m->n_samples; i++)
		if (depth <= m->depth[i]) {
			double t = (depth - m->depth[i - 1]) / (m->depth[i] - m->depth[i - 1]);
			return m->albedo[i - 1] + t * (m->albedo[i] - m->albedo[i - 1]);
		}
	return m->albedo[m->n_samples - 1];
}

double material_depth_for(const material_t *m, double albedo, bool *clamped)
{
	const double a_max = m->albedo[0], a_min = material_albedo_at(m, m->max_depth);
	*clamped = false;
	if (albedo >= a_max) {
		*clamped = albedo > a_max + MATERIAL_ALBEDO_TOLERANCE;
		return 0;
	}
	if (albedo <= a_min) {
		*clamped = albedo < a_min - MATERIAL_ALBEDO_TOLERANCE;
		/* the shallowest depth that reaches a_min (the curve may be flat before max_depth) */
		albedo = a_min;
	}
	/* the first segment that reaches down to `albedo`; flat segments are
	 * passed over, so the shallowest depth is chosen */
	for (size_t i = 1; i < m->n_samples; i++)
		if (m->albedo[i] <= albedo) {
			double a0 = m->albedo[i - 1], a1 = m->albedo[i];
			double t = a0 > a1 ? (a0 - albedo) / (a0 - a1) : 0;
			double d = m->depth[i - 1] + t * (m->depth[i] - m->depth[i - 1]);
			return MIN(d, m->max_depth);
		}
	return m->max_depth;
}
