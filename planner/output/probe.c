/*
 * probe.c — the surface-probing program (see probe.h).
 */
#include "planner/output/probe.h"
#include "planner/output/gcode.h"
#include "planner/errmsg.h"
#include "common/cli_options.h"
#include "common/macro.h"

#include <math.h>
#include <stddef.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void probe_options_init(probe_options_t *o)
{
	*o = (probe_options_t){ .probe_height = 2.0, .probe_depth = 1.0, .probe_feed = 100, .safe_height = 5.0,
				.work_offset = 54 };
}

int probe_option_set(probe_options_t *o, const char *command, int c, const char *value)
{
	static const struct { const char *name; size_t offset; double lo, hi; const char *what; } rows[] = {
		{ "--probe-height", offsetof(probe_options_t, probe_height), 0.1, 100, "a height in mm" },
		{ "--probe-depth", offsetof(probe_options_t, probe_depth), 0.1, 20, "a depth in mm" },
		{ "--probe-feed", offsetof(probe_options_t, probe_feed), 1, 5000, "a feed in mm/min" },
	};
	if (!PROBE_OPTION(c))
		return -ENOENT;
	const size_t k = (size_t)(c - PROBE_OPTION_BASE);
	return cli_real(command, rows[k].name, value, rows[k].lo, rows[k].hi, rows[k].what,
			(double *)((char *)o + rows[k].offset));
}

int probe_grid_for_area(heightmap_t *ret, double x0, double y0, double x1, double y1, double step)
{
	if (!(step > 0) || !(x1 > x0) || !(y1 > y0))
		return -EINVAL;
	size_t nx = (size_t)MAX(2.0, ceil((x1 - x0) / step) + 1), ny = (size_t)MAX(2.0, ceil((y1 - y0) / step) + 1);
	return heightmap_init_grid(ret, x0, y0, x1, y1, nx, ny);
}

int probe_grid_for_plan(heightmap_t *ret, const plan_t *plan, double step)
{
	double box[4] = { INFINITY, INFINITY, -INFINITY, -INFINITY };
	for (size_t i = 0; i < plan->n_pits; i++) {
		const pit_t *p = &plan->pits[i];
		if (p->depth < GCODE_MIN_DEPTH)
			continue;
		box[0] = MIN(box[0], p->x), box[1] = MIN(box[1], p->y);
		box[2] = MAX(box[2], p->x), box[3] = MAX(box[3], p->y);
	}
	if (!(box[2] >= box[0]))
		return -ENOENT;
	/* a single row or column still needs a 2 x 2 grid of some size */
	if (box[2] - box[0] < 1)
		box[0] -= 0.5, box[2] += 0.5;
	if (box[3] - box[1] < 1)
		box[1] -= 0.5, box[3] += 0.5;
	return probe_grid_for_area(ret, box[0], box[1], box[2], box[3], step);
}

struct text {
	char *buf;
	size_t len, cap;
	int r;
};

_printf_(2, 3) static void line(struct text *t, const char *fmt, ...)
{
	if (t->r < 0)
		return;
	char one[96];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(one, sizeof one, fmt, ap);
	va_end(ap);
	if (n < 0 || (size_t)n >= sizeof one - 1) {
		t->r = -E2BIG;
		return;
	}
	if (t->len + (size_t)n + 2 > t->cap) {
		size_t cap = MAX(t->cap * 2, t->len + (size_t)n + 4096);
		char *b = realloc(t->buf, cap);
		if (!b) {
			t->r = -ENOMEM;
			return;
		}
		t->buf = b, t->cap = cap;
	}
	memcpy(t->buf + t->len, one, (size_t)n);
	t->len += (size_t)n;
	t->buf[t->len++] = '\n';
	t->buf[t->len] = 0;
}

int probe_program(const heightmap_t *grid, const machine_t *m, const probe_options_t *o, char **ret_text,
		  size_t *ret_len, estimate_t *ret_estimate, char *err, size_t errsz)
{
	if (!(o->probe_height > 0) || !(o->probe_depth > 0) || !(o->probe_feed > 0) ||
	    !(o->safe_height >= o->probe_height))
		return errmsg(err, errsz, -EINVAL, "probing needs a height above and a depth below the surface, a feed, "
			      "and a safe height at least the probing height");
	struct text t = { 0 };
	line(&t, "(pitmill surface probe: %zu x %zu nodes)", grid->nx, grid->ny);
	line(&t, "G21 G90 G17 G94");
	line(&t, "G%d", o->work_offset);
	line(&t, "G0 Z%.3f", o->safe_height);
	for (size_t j = 0; j < grid->ny; j++)
		for (size_t k = 0; k < grid->nx; k++) {
			size_t i = j % 2 ? grid->nx - 1 - k : k; /* serpentine */
			line(&t, "G0 X%.3f Y%.3f", grid->origin[0] + grid->step[0] * (double)i,
			     grid->origin[1] + grid->step[1] * (double)j);
			line(&t, "G38.2 Z%.3f F%.1f", -o->probe_depth, o->probe_feed);
			line(&t, "G0 Z%.3f", o->probe_height);
		}
	line(&t, "G0 Z%.3f", o->safe_height);
	line(&t, "M30");
	if (t.r < 0) {
		free(t.buf);
		return errmsg(err, errsz, t.r, "cannot build the probing program: %s", strerror(-t.r));
	}
	double start[3];
	machine_start_on_plate(m, start);
	int r = estimate_gcode(m, t.buf, t.len, start, ret_estimate, err, errsz);
	if (r < 0) {
		free(t.buf);
		return r;
	}
	*ret_text = t.buf;
	*ret_len = t.len;
	return 0;
}
