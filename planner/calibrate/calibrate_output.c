/*
 * calibrate_output.c — what a measurement leaves behind: the material file
 * the planner reads (docs/material-format.md), its sprites, and the plot
 * (calibrate.h).
 *
 * The material keeps the fitted (monotone) albedo at every drilled depth
 * as its samples, the measured mean and spread beside each in a comment,
 * and `max_depth` at the usable end of the curve: the shallowest depth
 * whose fit reaches the curve's minimum, since a deeper pit would cost
 * drilling time and show nothing darker. Sprites — one calibration cell at
 * each depth, as the camera saw it, averaged over the depth's cells — are
 * written for depths up to max_depth, at most MATERIAL_MAX_SPRITES of
 * them, evenly spread. The file is read back with material_load(), so a
 * measurement that the planner could not use is never reported done.
 */
#include "planner/calibrate/calibrate.h"
#include "planner/image/canvas.h"
#include "planner/image/image.h"
#include "common/fileio.h"
#include "planner/errmsg.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

/* The sprite file of sprite `k`: "DIR/STEM.sprite-K.png" for PATH = "DIR/STEM.material". */
static void sprite_name(const char *path, size_t k, char *out, size_t outsz, const char **ret_base)
{
	size_t n = strlen(path);
	if (n > 9 && !strcmp(path + n - 9, ".material"))
		n -= 9;
	snprintf(out, outsz, "%.*s.sprite-%zu.png", (int)n, path, k);
	const char *slash = strrchr(out, '/');
	*ret_base = slash ? slash + 1 : out;
}

/* The measured depth sprite k of n shows: spread evenly over 0..usable. */
static size_t sprite_depth_index(size_t k, size_t n, size_t usable)
{
	return n > 1 ? (k * usable + (n - 1) / 2) / (n - 1) : 0;
}

int calib_write_material(const calib_layout_t *l, const calib_result_t *r, const char *name, const char *path,
			 material_t *written, char *err, size_t errsz)
{
	size_t usable = 0;
	while (usable + 1 < r->n_depths && r->depth[usable] < r->usable_depth)
		usable++;

	_cleanup_free_ char *body = NULL;
	size_t len = 0;
	_cleanup_fclose_ FILE *t = open_memstream(&body, &len);
	if (!t)
		return -ENOMEM;
	fprintf(t, "# %s.material — measured by `pitmill calibrate measure` on a pattern of %zu depths x %zu rows x %zu "
	    "pits\n# (pitch %g mm); the homography placed the pits within %.4f mm RMS, the lens falloff\n# was "
	    "1 %+.4f r^2 %+.4f r^4. Format: docs/material-format.md.\n\n", name, l->n_depths, l->rows_per_depth,
	    l->pits_per_row, l->pitch, r->residual_mm, r->vignette[0], r->vignette[1]);
	fprintf(t, "name = %s\nestimated = false\ncell_area = %.6f          # mm^2\npit_diameter = %g\n"
	    "max_depth = %g             # the usable range ends here\nplunge_feed = %g\nspindle_rpm = %g\n\n"
	    "#        depth   albedo    # measured mean, spread\n", name, calib_cell_area(l), l->diameter,
	    r->usable_depth, l->plunge_feed, l->spindle_rpm);
	/* %.6g: depths are never rounded together (a 0.0005 mm step is one). */
	for (size_t d = 0; d < r->n_depths; d++)
		fprintf(t, "sample = %-8.6g %.5f   # %.5f +- %.5f\n", r->depth[d], CLAMP(r->fit[d], 1e-4, 1.0), r->mean[d],
		    r->stddev[d]);
	size_t n_sprites = MIN(usable + 1, (size_t)MATERIAL_MAX_SPRITES);
	if (n_sprites > 0)
		fprintf(t, "\n");
	for (size_t k = 0; k < n_sprites; k++) {
		char file[1100];
		const char *base;
		sprite_name(path, k, file, sizeof file, &base);
		fprintf(t, "sprite = %-8.6g %s\n", r->depth[sprite_depth_index(k, n_sprites, usable)], base);
	}
	if (fclose(TAKE_PTR(t)) != 0)
		return -ENOMEM;
	/* Checked as the planner will read it before anything is written: a
	 * measurement the material format refuses must not replace a good file
	 * (or leave sprites behind). */
	material_t m;
	int rr = material_parse(&m, body, len, path, err, errsz);
	if (rr < 0)
		return rr;
	for (size_t k = 0; k < n_sprites; k++) {
		char file[1100];
		const char *base;
		sprite_name(path, k, file, sizeof file, &base);
		const raster_t *s = &r->sprites[sprite_depth_index(k, n_sprites, usable)];
		if ((rr = image_write_png(file, s->v, s->width, s->height, 1, err, errsz)) < 0)
			return rr;
	}
	rr = write_output_file(path, body, len, 0644);
	if (rr < 0)
		return errmsg(err, errsz, rr, "%s: cannot write the material: %s", path, strerror(-rr));
	if (written)
		*written = m;
	return 0;
}

/* ---------------------------------------------------------------- plot */

#define PLOT_W 720
#define PLOT_H 480
#define PLOT_LEFT 70
#define PLOT_RIGHT 20
#define PLOT_TOP 30
#define PLOT_BOTTOM 50

int calib_write_plot(const calib_result_t *r, const char *path, char *err, size_t errsz)
{
	_cleanup_canvas_ canvas_t c = { 0 };
	const colour_t white = { 1, 1, 1 }, black = { 0, 0, 0 }, light = { 0.8f, 0.8f, 0.8f };
	const colour_t cell = { 0.45f, 0.45f, 0.45f }, red = { 0.8f, 0.05f, 0.02f }, blue = { 0.02f, 0.1f, 0.8f };
	const colour_t band = { 0.75f, 0.95f, 0.72f };
	int rr = canvas_alloc(&c, PLOT_W, PLOT_H, white);
	if (rr < 0)
		return rr;
	double lo = INFINITY, hi = -INFINITY;
	for (size_t i = 0; i < r->n_cells; i++) {
		lo = MIN(lo, r->cell_albedo[i]);
		hi = MAX(hi, r->cell_albedo[i]);
	}
	lo = floor(MAX(0.0, lo - 0.02) * 10) / 10;
	hi = ceil(MIN(1.0, hi + 0.02) * 10) / 10;
	if (!(hi > lo))
		hi = lo + 0.1;
	const double d_max = r->depth[r->n_depths - 1];
	const double x0 = PLOT_LEFT, x1 = PLOT_W - PLOT_RIGHT, y0 = PLOT_TOP, y1 = PLOT_H - PLOT_BOTTOM;
#define PX(d) (x0 + (d) / d_max * (x1 - x0))
#define PY(a) (y1 - ((a) - lo) / (hi - lo) * (y1 - y0))
	/* the usable range: depths 0..usable, albedo between the curve's ends */
	canvas_fill_rect(&c, PX(0), PY(r->fit[0]), PX(r->usable_depth), PY(r->fit[r->n_depths - 1]), band);
	char label[32];
	for (double a = lo; a <= hi + 1e-9; a += 0.1) {
		canvas_line(&c, x0, PY(a), x1, PY(a), 1, light);
		snprintf(label, sizeof label, "%.1f", a);
		canvas_text(&c, x0 - 8 - canvas_text_width(2, label), PY(a) - 5, 2, black, label);
	}
	double tick = d_max > 4 ? 1 : d_max > 1.5 ? 0.5 : 0.25;
	for (double d = 0; d <= d_max + 1e-9; d += tick) {
		canvas_line(&c, PX(d), y0, PX(d), y1, 1, light);
		snprintf(label, sizeof label, "%.2f", d);
		canvas_text(&c, PX(d) - canvas_text_width(2, label) / 2, y1 + 8, 2, black, label);
	}
	canvas_text(&c, (x0 + x1) / 2 - canvas_text_width(2, "depth mm") / 2, y1 + 28, 2, black, "depth mm");
	canvas_text(&c, 8, 8, 2, black, "albedo");
	canvas_line(&c, x0, y0, x0, y1, 1.5, black);
	canvas_line(&c, x0, y1, x1, y1, 1.5, black);
	/* every cell, jittered a little sideways so the rows of a depth can be told apart */
	for (size_t i = 0; i < r->n_cells; i++)
		canvas_disc(&c, PX(r->cell_depth[i]) + ((double)(i % 7) - 3) * 1.2, PY(r->cell_albedo[i]), 1.3, cell);
	for (size_t k = 0; k < r->n_depths; k++) {
		canvas_line(&c, PX(r->depth[k]), PY(r->mean[k] - r->stddev[k]), PX(r->depth[k]),
			    PY(r->mean[k] + r->stddev[k]), 1.5, red);
		canvas_fill_rect(&c, PX(r->depth[k]) - 3.5, PY(r->mean[k]) - 3.5, PX(r->depth[k]) + 3.5, PY(r->mean[k]) + 3.5,
				 red);
		if (k > 0)
			canvas_line(&c, PX(r->depth[k - 1]), PY(r->fit[k - 1]), PX(r->depth[k]), PY(r->fit[k]), 2.5, blue);
	}
#undef PX
#undef PY
	return canvas_write_png(&c, path, err, errsz);
}
