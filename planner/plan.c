/*
 * plan.c — the plan struct, its JSON form (PLAN.json) and the
 * manufacturability check every consumer of a plan relies on.
 *
 * The JSON layout (docs/plan-format.md):
 *   { "version": 1,
 *     "plate": {"width", "height", "margin"}, "pit": {"diameter", "wall"},
 *     "material": {"name", "table": [[depth, albedo], ...], "cell_area", "max_depth",
 *                  "plunge_feed", "spindle_rpm"},
 *     "method", "lambda", "seed", "order",
 *     "pits": [{"x", "y", "depth", "weight", "area", "albedo"}, ...],
 *     "metrics": {...} }
 * A plan is untrusted input as soon as it is a file, so parsing checks every
 * field and names the one that is wrong.
 */
#include "planner/plan.h"
#include "planner/material.h"
#include "common/fileio.h"
#include "common/macro.h"

#include <jansson.h>
#include <math.h>
#include <stdarg.h>
#include <string.h>

#define PLAN_MAX_BYTES (1024u * 1024u * 1024u)
#define PLAN_MAX_PITS 10000000u

void plan_init(plan_t *plan)
{
	memset(plan, 0, sizeof *plan);
	plan->version = PLAN_VERSION;
	strcpy(plan->method, "ccpd");
	strcpy(plan->order, "none");
}

void plan_free(plan_t *plan)
{
	free(plan->table_depth);
	free(plan->table_albedo);
	free(plan->pits);
	free(plan->metrics_json);
	plan_init(plan);
}

int plan_set_table(plan_t *plan, const double *depth, const double *albedo, size_t n)
{
	double *d = malloc((n ? n : 1) * sizeof *d), *a = malloc((n ? n : 1) * sizeof *a);
	if (!d || !a) {
		free(d);
		free(a);
		return -ENOMEM;
	}
	memcpy(d, depth, n * sizeof *d);
	memcpy(a, albedo, n * sizeof *a);
	free(plan->table_depth);
	free(plan->table_albedo);
	plan->table_depth = d;
	plan->table_albedo = a;
	plan->n_table = n;
	return 0;
}

int plan_copy(plan_t *dst, const plan_t *src)
{
	plan_t p = *src;
	p.table_depth = p.table_albedo = NULL;
	p.n_table = 0;
	p.pits = NULL;
	p.metrics_json = NULL;
	int r = plan_set_table(&p, src->table_depth, src->table_albedo, src->n_table);
	if (r < 0)
		return r;
	p.pits = malloc((src->n_pits ? src->n_pits : 1) * sizeof *p.pits);
	if (!p.pits || (src->metrics_json && !(p.metrics_json = strdup(src->metrics_json)))) {
		plan_free(&p);
		return -ENOMEM;
	}
	memcpy(p.pits, src->pits, src->n_pits * sizeof *p.pits);
	*dst = p;
	return 0;
}

/* ------------------------------------------------------------ parsing */

static int fail(char *err, size_t errsz, const char *fmt, ...) _printf_(3, 4);
static int fail(char *err, size_t errsz, const char *fmt, ...)
{
	if (err && errsz) {
		va_list ap;
		va_start(ap, fmt);
		vsnprintf(err, errsz, fmt, ap);
		va_end(ap);
	}
	return -EINVAL;
}

/* A finite number in [lo, hi] at obj[key]; `required` or else left as is. */
static int get_number(json_t *obj, const char *where, const char *key, double lo, double hi,
		      bool required, double *out, char *err, size_t errsz)
{
	json_t *v = json_object_get(obj, key);
	if (!v) {
		if (required)
			return fail(err, errsz, "%s: missing \"%s\"", where, key);
		return 0;
	}
	if (!json_is_number(v))
		return fail(err, errsz, "%s.%s: expected a number", where, key);
	double x = json_number_value(v);
	if (!isfinite(x) || x < lo || x > hi)
		return fail(err, errsz, "%s.%s = %g is outside [%g, %g]", where, key, x, lo, hi);
	*out = x;
	return 0;
}

/* The same, optional, where 0 means "not given" and anything else must lie
 * in [lo, hi]. */
static int get_figure_or_zero(json_t *obj, const char *where, const char *key, double lo, double hi, double *out,
			      char *err, size_t errsz)
{
	double x = 0;
	int r = get_number(obj, where, key, 0, hi, false, &x, err, errsz);
	if (r < 0)
		return r;
	if (x != 0 && x < lo)
		return fail(err, errsz, "%s.%s = %g must be 0 (not given) or from %g to %g", where, key, x, lo, hi);
	*out = x;
	return 0;
}

static int get_string(json_t *obj, const char *where, const char *key, char *out, size_t outsz,
		      bool required, char *err, size_t errsz)
{
	json_t *v = json_object_get(obj, key);
	if (!v)
		return required ? fail(err, errsz, "%s: missing \"%s\"", where, key) : 0;
	if (!json_is_string(v))
		return fail(err, errsz, "%s.%s: expected a string", where, key);
	if (json_string_length(v) >= outsz)
		return fail(err, errsz, "%s.%s: longer than %zu characters", where, key, outsz - 1);
	strcpy(out, json_string_value(v));
	return 0;
}

static json_t *get_object(json_t *obj, const char *key, char *err, size_t errsz)
{
	json_t *v = json_object_get(obj, key);
	if (!json_is_object(v))
		fail(err, errsz, "plan: \"%s\" must be an object", key);
	return json_is_object(v) ? v : NULL;
}

static int parse_table(plan_t *plan, json_t *mat, char *err, size_t errsz)
{
	json_t *table = json_object_get(mat, "table");
	if (!json_is_array(table) || json_array_size(table) < 2)
		return fail(err, errsz, "material.table: expected an array of at least two [depth, albedo] pairs");
	size_t n = json_array_size(table);
	_cleanup_free_ double *d = malloc(n * sizeof *d);
	_cleanup_free_ double *a = malloc(n * sizeof *a);
	if (!d || !a)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++) {
		json_t *row = json_array_get(table, i);
		json_t *dv = json_array_get(row, 0), *av = json_array_get(row, 1);
		if (!json_is_array(row) || json_array_size(row) != 2 || !json_is_number(dv) || !json_is_number(av))
			return fail(err, errsz, "material.table[%zu]: expected [depth_mm, albedo]", i);
		d[i] = json_number_value(dv);
		a[i] = json_number_value(av);
		if (!isfinite(d[i]) || d[i] < 0 || !isfinite(a[i]) || a[i] < 0 || a[i] > 1)
			return fail(err, errsz, "material.table[%zu] = [%g, %g]: depth must be >= 0 and albedo in [0, 1]",
				    i, d[i], a[i]);
		if (i > 0 && d[i] <= d[i - 1])
			return fail(err, errsz, "material.table[%zu]: depths must increase (%g after %g)", i, d[i], d[i - 1]);
	}
	return plan_set_table(plan, d, a, n);
}

static int parse_pits(plan_t *plan, json_t *pits, char *err, size_t errsz)
{
	if (!json_is_array(pits))
		return fail(err, errsz, "plan: \"pits\" must be an array");
	size_t n = json_array_size(pits);
	if (n > PLAN_MAX_PITS)
		return fail(err, errsz, "plan: %zu pits is more than the %u a plan may hold", n, PLAN_MAX_PITS);
	plan->pits = calloc(n ? n : 1, sizeof *plan->pits);
	if (!plan->pits)
		return -ENOMEM;
	for (size_t i = 0; i < n; i++) {
		json_t *o = json_array_get(pits, i);
		char where[32];
		snprintf(where, sizeof where, "pits[%zu]", i);
		if (!json_is_object(o))
			return fail(err, errsz, "%s: expected an object", where);
		pit_t *p = &plan->pits[i];
		int r;
		if ((r = get_number(o, where, "x", -1e6, 1e6, true, &p->x, err, errsz)) < 0 ||
		    (r = get_number(o, where, "y", -1e6, 1e6, true, &p->y, err, errsz)) < 0 ||
		    (r = get_number(o, where, "depth", 0, 1e3, true, &p->depth, err, errsz)) < 0 ||
		    (r = get_number(o, where, "weight", -1e12, 1e12, false, &p->weight, err, errsz)) < 0 ||
		    (r = get_number(o, where, "area", 0, 1e12, false, &p->area, err, errsz)) < 0 ||
		    (r = get_number(o, where, "albedo", 0, 1, false, &p->albedo, err, errsz)) < 0)
			return r;
	}
	plan->n_pits = n;
	return 0;
}

static int plan_from_root(plan_t *plan, json_t *root, char *err, size_t errsz)
{
	double version = 0, seed = 0;
	json_t *plate, *pit, *mat;
	int r;
	if (!json_is_object(root))
		return fail(err, errsz, "plan: the top level must be a JSON object");
	if ((r = get_number(root, "plan", "version", 1, 1e9, true, &version, err, errsz)) < 0)
		return r;
	if (version != PLAN_VERSION)
		return fail(err, errsz, "plan: version %g is not supported (this pitmill reads version %d)",
			    version, PLAN_VERSION);
	if (!(plate = get_object(root, "plate", err, errsz)) || !(pit = get_object(root, "pit", err, errsz)) ||
	    !(mat = get_object(root, "material", err, errsz)))
		return -EINVAL;
	if ((r = get_number(plate, "plate", "width", 1e-3, 1e5, true, &plan->width, err, errsz)) < 0 ||
	    (r = get_number(plate, "plate", "height", 1e-3, 1e5, true, &plan->height, err, errsz)) < 0 ||
	    (r = get_number(plate, "plate", "margin", 0, 1e5, true, &plan->margin, err, errsz)) < 0 ||
	    (r = get_number(pit, "pit", "diameter", MATERIAL_DIAMETER_MIN, MATERIAL_DIAMETER_MAX, true, &plan->diameter,
			    err, errsz)) < 0 ||
	    (r = get_number(pit, "pit", "wall", 0, 1e3, true, &plan->wall, err, errsz)) < 0 ||
	    (r = get_string(mat, "material", "name", plan->material, sizeof plan->material, true, err, errsz)) < 0 ||
	    (r = get_number(mat, "material", "cell_area", MATERIAL_CELL_AREA_MIN, MATERIAL_CELL_AREA_MAX, true,
			    &plan->cell_area, err, errsz)) < 0 ||
	    (r = get_number(mat, "material", "max_depth", MATERIAL_DEPTH_MIN, MATERIAL_DEPTH_MAX, true, &plan->max_depth,
			    err, errsz)) < 0 ||
	    (r = get_figure_or_zero(mat, "material", "plunge_feed", MATERIAL_FEED_MIN, MATERIAL_FEED_MAX,
				    &plan->plunge_feed, err, errsz)) < 0 ||
	    (r = get_figure_or_zero(mat, "material", "spindle_rpm", MATERIAL_RPM_MIN, MATERIAL_RPM_MAX,
				    &plan->spindle_rpm, err, errsz)) < 0 ||
	    (r = get_string(root, "plan", "method", plan->method, sizeof plan->method, true, err, errsz)) < 0 ||
	    (r = get_string(root, "plan", "order", plan->order, sizeof plan->order, false, err, errsz)) < 0 ||
	    (r = get_number(root, "plan", "lambda", 0, 1e9, false, &plan->lambda, err, errsz)) < 0 ||
	    (r = get_number(root, "plan", "seed", 0, 9007199254740992.0, false, &seed, err, errsz)) < 0)
		return r;
	plan->seed = (uint64_t)seed;
	if (2 * plan->margin >= plan->width || 2 * plan->margin >= plan->height)
		return fail(err, errsz, "plate: margin %g leaves no room on a %g x %g plate", plan->margin,
			    plan->width, plan->height);
	if ((r = parse_table(plan, mat, err, errsz)) < 0 ||
	    (r = parse_pits(plan, json_object_get(root, "pits"), err, errsz)) < 0)
		return r;
	json_t *metrics = json_object_get(root, "metrics");
	if (json_is_object(metrics) && !(plan->metrics_json = json_dumps(metrics, JSON_COMPACT)))
		return -ENOMEM;
	return 0;
}

int plan_from_json(plan_t *plan, const char *text, size_t len, char *err, size_t errsz)
{
	json_error_t jerr;
	json_t *root = json_loadb(text, len, JSON_REJECT_DUPLICATES, &jerr);
	if (!root)
		return fail(err, errsz, "plan: not valid JSON at line %d column %d: %s", jerr.line, jerr.column,
			    jerr.text);
	plan_init(plan);
	int r = plan_from_root(plan, root, err, errsz);
	json_decref(root);
	if (r < 0)
		plan_free(plan);
	return r;
}

int plan_load(plan_t *plan, const char *path, char *err, size_t errsz)
{
	_cleanup_free_ char *text = NULL;
	size_t len;
	int r = read_file_full(path, PLAN_MAX_BYTES, &text, &len);
	if (r < 0) {
		fail(err, errsz, "%s: %s", path, strerror(-r));
		return r;
	}
	r = plan_from_json(plan, text, len, err, errsz);
	if (r < 0 && err && errsz) {
		char inner[512];
		snprintf(inner, sizeof inner, "%s", err);
		snprintf(err, errsz, "%s: %s", path, inner);
	}
	return r;
}

/* ------------------------------------------------------------ writing */

int plan_to_json(const plan_t *plan, char **ret_text)
{
	json_t *root = json_object(), *table = json_array(), *pits = json_array();
	int r = -ENOMEM;
	if (!root || !table || !pits)
		goto out;
	for (size_t i = 0; i < plan->n_table; i++)
		json_array_append_new(table, json_pack("[ff]", plan->table_depth[i], plan->table_albedo[i]));
	for (size_t i = 0; i < plan->n_pits; i++) {
		const pit_t *p = &plan->pits[i];
		json_array_append_new(pits, json_pack("{sfsfsfsfsfsf}", "x", p->x, "y", p->y, "depth", p->depth,
						      "weight", p->weight, "area", p->area, "albedo", p->albedo));
	}
	json_object_set_new(root, "version", json_integer(plan->version));
	json_object_set_new(root, "plate", json_pack("{sfsfsf}", "width", plan->width, "height", plan->height,
						     "margin", plan->margin));
	json_object_set_new(root, "pit", json_pack("{sfsf}", "diameter", plan->diameter, "wall", plan->wall));
	json_object_set_new(root, "material", json_pack("{sssOsfsfsfsf}", "name", plan->material, "table", table,
							"cell_area", plan->cell_area, "max_depth", plan->max_depth,
							"plunge_feed", plan->plunge_feed, "spindle_rpm", plan->spindle_rpm));
	json_object_set_new(root, "method", json_string(plan->method));
	json_object_set_new(root, "lambda", json_real(plan->lambda));
	json_object_set_new(root, "seed", json_integer((json_int_t)plan->seed));
	json_object_set_new(root, "order", json_string(plan->order));
	json_object_set(root, "pits", pits);
	if (plan->metrics_json) {
		json_t *m = json_loads(plan->metrics_json, 0, NULL);
		if (m)
			json_object_set_new(root, "metrics", m);
	}
	/* 15 significant digits: a position read back is within 1e-12 mm of the
	 * one written, so two pits placed exactly diameter + wall apart are
	 * still that far apart in the file (10 digits rounded them up to 1e-8
	 * mm closer, and the plan was refused as unmanufacturable). */
	*ret_text = json_dumps(root, JSON_INDENT(1) | JSON_REAL_PRECISION(15));
	r = *ret_text ? 0 : -ENOMEM;
out:
	json_decref(table);
	json_decref(pits);
	json_decref(root);
	return r;
}

int plan_save(const plan_t *plan, const char *path)
{
	_cleanup_free_ char *text = NULL;
	int r = plan_to_json(plan, &text);
	if (r < 0)
		return r;
	return write_output_file(path, text, strlen(text), 0644);
}

/* ------------------------------------------------------------ invariant */

/* Neighbours closer than diameter + wall can only be in the same or an
 * adjacent grid cell when the cell side is at least that distance, so a
 * bucket grid makes the all-pairs check linear. The grid therefore has
 * floor(side / spacing) cells a side (at least one): one more would make
 * the cells narrower than the spacing, and two pits two cells apart could
 * then be too close without ever being compared. */
int plan_check_manufacturable(const plan_t *plan, char *err, size_t errsz)
{
	const double r = plan->diameter / 2, spacing = plan->diameter + plan->wall;
	const double lo_x = plan->margin + r, hi_x = plan->width - plan->margin - r;
	const double lo_y = plan->margin + r, hi_y = plan->height - plan->margin - r;
	const double eps = 1e-9;

	for (size_t i = 0; i < plan->n_pits; i++) {
		const pit_t *p = &plan->pits[i];
		if (p->x < lo_x - eps || p->x > hi_x + eps || p->y < lo_y - eps || p->y > hi_y + eps) {
			fail(err, errsz, "pit %zu at (%.4f, %.4f) is outside the plate minus its margin "
				"(centres must lie in [%.4f, %.4f] x [%.4f, %.4f])", i, p->x, p->y, lo_x, hi_x, lo_y, hi_y);
			return -EDOM;
		}
		if (!(p->depth >= 0) || p->depth > plan->max_depth + eps) {
			fail(err, errsz, "pit %zu is %.4f mm deep; the material allows 0 to %.4f mm", i, p->depth,
			     plan->max_depth);
			return -EDOM;
		}
	}
	if (plan->n_pits < 2)
		return 0;

	const double cell = spacing > 0 ? spacing : 1;
	size_t nx = MAX((size_t)(plan->width / cell), (size_t)1), ny = MAX((size_t)(plan->height / cell), (size_t)1);
	while (nx * ny > 4 * plan->n_pits + 16) { /* keep the grid no larger than the plan */
		nx = (nx + 1) / 2;
		ny = (ny + 1) / 2;
	}
	const double cw = plan->width / (double)nx, ch = plan->height / (double)ny;
	_cleanup_free_ size_t *head = malloc(nx * ny * sizeof *head);
	_cleanup_free_ size_t *next = malloc(plan->n_pits * sizeof *next);
	if (!head || !next)
		return -ENOMEM;
	for (size_t c = 0; c < nx * ny; c++)
		head[c] = SIZE_MAX;
#define CELL_OF(v, w, n) ((size_t)CLAMP((long)((v) / (w)), 0L, (long)(n) - 1))
	for (size_t i = 0; i < plan->n_pits; i++) {
		size_t c = CELL_OF(plan->pits[i].y, ch, ny) * nx + CELL_OF(plan->pits[i].x, cw, nx);
		next[i] = head[c];
		head[c] = i;
	}
	/* With cells at least `spacing` wide a 3x3 neighbourhood suffices; when the
	 * grid was coarsened cells are wider still, which only adds candidates. */
	for (size_t i = 0; i < plan->n_pits; i++) {
		const pit_t *p = &plan->pits[i];
		long cx = (long)CELL_OF(p->x, cw, nx), cy = (long)CELL_OF(p->y, ch, ny);
		for (long y = MAX(cy - 1, 0L); y <= MIN(cy + 1, (long)ny - 1); y++)
			for (long x = MAX(cx - 1, 0L); x <= MIN(cx + 1, (long)nx - 1); x++)
				for (size_t j = head[(size_t)y * nx + (size_t)x]; j != SIZE_MAX; j = next[j]) {
					if (j <= i)
						continue;
					double d = hypot(p->x - plan->pits[j].x, p->y - plan->pits[j].y);
					if (d < spacing - eps) {
						fail(err, errsz, "pits %zu and %zu are %.4f mm apart; diameter + wall "
							"requires at least %.4f mm", i, j, d, spacing);
						return -EDOM;
					}
				}
	}
#undef CELL_OF
	return 0;
}
