/*
 * heightmap.c — the probed surface of a plate (see heightmap.h).
 */
#include "planner/output/heightmap.h"
#include "planner/errmsg.h"
#include "common/fileio.h"
#include "common/macro.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define HEIGHTMAP_MAX_BYTES (16u << 20)

void heightmap_free(heightmap_t *h)
{
	free(h->z);
	*h = (heightmap_t){ 0 };
}

int heightmap_init_grid(heightmap_t *h, double x0, double y0, double x1, double y1, size_t nx, size_t ny)
{
	*h = (heightmap_t){ 0 };
	if (nx < 2 || ny < 2 || nx > HEIGHTMAP_MAX_NODES / ny || !(x1 > x0) || !(y1 > y0))
		return -EINVAL;
	h->z = calloc(nx * ny, sizeof *h->z);
	if (!h->z)
		return -ENOMEM;
	*h = (heightmap_t){ .origin = { x0, y0 }, .step = { (x1 - x0) / (double)(nx - 1), (y1 - y0) / (double)(ny - 1) },
			    .nx = nx, .ny = ny, .z = h->z };
	return 0;
}

/* Continuous grid coordinate of x along an axis of n nodes. */
static double grid_coordinate(double v, double origin, double step) { return (v - origin) / step; }

/* A hair of tolerance, so that a pit placed exactly on the grid's far edge
 * (the plate's margin, probed at its corner) counts as covered. */
#define COVER_EPS 1e-6

int heightmap_covers(const heightmap_t *h, double x, double y)
{
	double u = grid_coordinate(x, h->origin[0], h->step[0]), v = grid_coordinate(y, h->origin[1], h->step[1]);
	return u >= -COVER_EPS && v >= -COVER_EPS && u <= (double)(h->nx - 1) + COVER_EPS &&
	       v <= (double)(h->ny - 1) + COVER_EPS;
}

static double node(const heightmap_t *h, size_t i, size_t j) { return h->z[j * h->nx + i]; }

/* The cell index holding grid coordinate u (the last cell for u on the far edge). */
static size_t cell_of(double u, size_t n)
{
	if (!(u > 0))
		return 0;
	size_t i = (size_t)floor(u);
	return MIN(i, n - 2);
}

double heightmap_at(const heightmap_t *h, double x, double y)
{
	double u = grid_coordinate(x, h->origin[0], h->step[0]), v = grid_coordinate(y, h->origin[1], h->step[1]);
	size_t i = cell_of(u, h->nx), j = cell_of(v, h->ny);
	double fu = CLAMP(u - (double)i, 0.0, 1.0), fv = CLAMP(v - (double)j, 0.0, 1.0);
	return (1 - fu) * (1 - fv) * node(h, i, j) + fu * (1 - fv) * node(h, i + 1, j) + (1 - fu) * fv * node(h, i, j + 1) +
	       fu * fv * node(h, i + 1, j + 1);
}

double heightmap_max_over(const heightmap_t *h, double ax, double ay, double bx, double by)
{
	double u0 = grid_coordinate(MIN(ax, bx), h->origin[0], h->step[0]);
	double u1 = grid_coordinate(MAX(ax, bx), h->origin[0], h->step[0]);
	double v0 = grid_coordinate(MIN(ay, by), h->origin[1], h->step[1]);
	double v1 = grid_coordinate(MAX(ay, by), h->origin[1], h->step[1]);
	size_t i0 = cell_of(u0, h->nx), i1 = cell_of(u1, h->nx), j0 = cell_of(v0, h->ny), j1 = cell_of(v1, h->ny);
	double top = -INFINITY;
	for (size_t j = j0; j <= j1 + 1; j++)
		for (size_t i = i0; i <= i1 + 1; i++)
			top = MAX(top, node(h, i, j));
	return top;
}

double heightmap_max(const heightmap_t *h)
{
	double top = -INFINITY;
	for (size_t k = 0; k < h->nx * h->ny; k++)
		top = MAX(top, h->z[k]);
	return top;
}

double heightmap_min(const heightmap_t *h)
{
	double low = INFINITY;
	for (size_t k = 0; k < h->nx * h->ny; k++)
		low = MIN(low, h->z[k]);
	return low;
}

/* Two finite numbers of a member array. */
static int number_pair(const json_t *root, const char *key, double ret[2])
{
	const json_t *a = json_object_get(root, key);
	if (!json_is_array(a) || json_array_size(a) != 2)
		return -EINVAL;
	for (size_t i = 0; i < 2; i++) {
		const json_t *v = json_array_get(a, i);
		if (!json_is_number(v) || !isfinite(json_number_value(v)))
			return -EINVAL;
		ret[i] = json_number_value(v);
	}
	return 0;
}

int heightmap_parse(heightmap_t *h, const char *text, size_t len, const char *origin, char *err, size_t errsz)
{
	*h = (heightmap_t){ 0 };
	json_error_t je;
	json_t *root = json_loadb(text, len, JSON_REJECT_DUPLICATES, &je);
	if (!root)
		return errmsg(err, errsz, -EINVAL, "%s:%d: not JSON: %s", origin, je.line, je.text);
	int r = 0;
	double o[2], step[2], size[2];
	const json_t *zs = json_object_get(root, "z");
	if (json_integer_value(json_object_get(root, "version")) != 1)
		r = errmsg(err, errsz, -EINVAL, "%s: \"version\" must be 1", origin);
	else if (number_pair(root, "origin", o) < 0 || number_pair(root, "step", step) < 0 ||
		 number_pair(root, "size", size) < 0)
		r = errmsg(err, errsz, -EINVAL, "%s: \"origin\", \"step\" and \"size\" must each be two numbers", origin);
	else if (!(step[0] > 0 && step[1] > 0) || size[0] != floor(size[0]) || size[1] != floor(size[1]) ||
		 size[0] < 2 || size[1] < 2 || size[0] * size[1] > HEIGHTMAP_MAX_NODES)
		r = errmsg(err, errsz, -EINVAL, "%s: the grid must be at least 2 x 2 nodes, at most %d in all, with "
			   "positive steps", origin, HEIGHTMAP_MAX_NODES);
	else if (!json_is_array(zs) || json_array_size(zs) != (size_t)(size[0] * size[1]))
		r = errmsg(err, errsz, -EINVAL, "%s: \"z\" must hold %.0f x %.0f heights", origin, size[0], size[1]);
	if (r >= 0)
		r = heightmap_init_grid(h, o[0], o[1], o[0] + step[0] * (size[0] - 1), o[1] + step[1] * (size[1] - 1),
					(size_t)size[0], (size_t)size[1]);
	for (size_t k = 0; r >= 0 && k < h->nx * h->ny; k++) {
		const json_t *v = json_array_get(zs, k);
		double z = json_number_value(v);
		if (!json_is_number(v) || !isfinite(z) || fabs(z) > HEIGHTMAP_MAX_DEVIATION)
			r = errmsg(err, errsz, -EINVAL, "%s: height %zu is not a surface within %g mm of the nominal one",
				   origin, k, HEIGHTMAP_MAX_DEVIATION);
		else
			h->z[k] = z;
	}
	json_decref(root);
	if (r < 0)
		heightmap_free(h);
	return r;
}

int heightmap_load(heightmap_t *h, const char *path, char *err, size_t errsz)
{
	_cleanup_free_ char *text = NULL;
	size_t len;
	int r = read_file_full(path, HEIGHTMAP_MAX_BYTES, &text, &len);
	if (r < 0)
		return errmsg(err, errsz, r, "%s: cannot read: %s", path, strerror(-r));
	return heightmap_parse(h, text, len, path, err, errsz);
}

int heightmap_save(const heightmap_t *h, const char *path)
{
	json_t *zs = json_array();
	for (size_t k = 0; zs && k < h->nx * h->ny; k++)
		json_array_append_new(zs, json_real(h->z[k]));
	json_t *root = json_pack("{s:i,s:[f,f],s:[f,f],s:[I,I],s:o*}", "version", 1, "origin", h->origin[0],
				 h->origin[1], "step", h->step[0], h->step[1], "size", (json_int_t)h->nx,
				 (json_int_t)h->ny, "z", zs);
	_cleanup_free_ char *text = root ? json_dumps(root, JSON_COMPACT | JSON_REAL_PRECISION(17)) : NULL;
	json_decref(root);
	return text ? write_file_atomic(path, text, strlen(text), 0644) : -ENOMEM;
}
