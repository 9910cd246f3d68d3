/*
 * calibrate.c — the calibration pattern: its layout, its plan, layout.json
 * and the printed sheet (calibrate.h). The measurement of a photo of it is
 * calibrate_measure.c; finding its fiducials, calibrate_locate.c.
 *
 * Geometry, with pitch P, row spacing r = (sqrt 3 / 2) P, K rows per depth
 * and N pits per row: pit c of row k sits at
 *   x = ax + c P + (k odd ? P / 2 : 0),   y = ay + k r,
 * so rows of the same depth interlock into a hexagonal lattice and each
 * depth occupies K consecutive rows. The fiducials sit FIDUCIAL_GAP pitches
 * out from each corner of the array, diagonally, so that no rosette pit
 * comes near a pattern pit and each rosette is surrounded by bare surface
 * (what lets a centre-surround detector see it). Beyond the outermost
 * rosette edge lie BARE_PITCHES of bare surface and then the clamping
 * margin; the plate is exactly that big.
 */
#include "planner/calibrate/calibrate.h"
#include "planner/image/canvas.h"
#include "planner/output/gcode.h"
#include "planner/image/image.h"
#include "planner/depth/simulate.h"
#include "common/fileio.h"
#include "planner/errmsg.h"
#include "common/macro.h"

#include <jansson.h>
#include <math.h>
#include <string.h>

#define FIDUCIAL_GAP 4.0     /* pitches from the array's corner to a fiducial's centre, along x and y */
#define ROSETTE_REACH 2.0    /* pitches from a rosette's centre to its outermost pit centre */
#define BARE_PITCHES 3.0     /* bare surface beyond the rosettes, pitches */
#define PLATE_MARGIN 2.0     /* mm the clamps may cover */
#define LAYOUT_MAX_BYTES (16u << 20)

void calib_pattern_options_init(calib_pattern_options_t *o)
{
	memset(o, 0, sizeof *o);
	o->rows_per_depth = 3;
	o->pits_per_row = 12;
	o->diameter = 0.8;
	o->pitch = 1.0;
	o->plunge_feed = 150;
	o->spindle_rpm = 10000;
}

void calib_layout_free(calib_layout_t *l)
{
	free(l->pits);
	l->pits = NULL;
	l->n_pits = 0;
}

double calib_cell_area(const calib_layout_t *l)
{
	return sqrt(3) / 2 * l->pitch * l->pitch;
}

size_t calib_fiducial_pits(const calib_layout_t *l, size_t f, double xy[][2])
{
	const calib_fiducial_t *fd = &l->fiducials[f];
	const double P = l->pitch;
	size_t n = 0;
	xy[n][0] = fd->x;
	xy[n++][1] = fd->y;
	for (int k = 0; k < 6; k++) {
		double a = k * M_PI / 3;
		xy[n][0] = fd->x + P * cos(a);
		xy[n++][1] = fd->y + P * sin(a);
	}
	if (fd->rings >= 2)
		for (int k = 0; k < 6; k++) {
			double a = k * M_PI / 3, b = a + M_PI / 6;
			xy[n][0] = fd->x + 2 * P * cos(a);
			xy[n++][1] = fd->y + 2 * P * sin(a);
			xy[n][0] = fd->x + sqrt(3) * P * cos(b);
			xy[n++][1] = fd->y + sqrt(3) * P * sin(b);
		}
	return n;
}

/* Fills in everything that follows from the parameters: pit centres,
 * fiducials, plate size. */
static int lay_out(calib_layout_t *l)
{
	const double P = l->pitch, r = sqrt(3) / 2 * P;
	const size_t rows = l->n_depths * l->rows_per_depth;
	const double edge = l->margin + BARE_PITCHES * P + l->diameter / 2 + ROSETTE_REACH * P + FIDUCIAL_GAP * P;
	const double span_x = (double)(l->pits_per_row - 1) * P + (rows > 1 ? P / 2 : 0), span_y = (double)(rows - 1) * r;
	l->width = 2 * edge + span_x;
	l->height = 2 * edge + span_y;
	free(l->pits);
	l->n_pits = rows * l->pits_per_row;
	l->pits = calloc(l->n_pits, sizeof *l->pits);
	if (!l->pits)
		return -ENOMEM;
	for (size_t k = 0; k < rows; k++)
		for (size_t c = 0; c < l->pits_per_row; c++) {
			calib_pit_t *p = &l->pits[k * l->pits_per_row + c];
			p->x = edge + (double)c * P + (k % 2 ? P / 2 : 0);
			p->y = edge + (double)k * r;
			p->depth_index = k / l->rows_per_depth;
		}
	const double g = FIDUCIAL_GAP * P;
	const double fx[CALIB_FIDUCIALS] = { edge - g, edge + span_x + g, edge + span_x + g, edge - g };
	const double fy[CALIB_FIDUCIALS] = { edge - g, edge - g, edge + span_y + g, edge + span_y + g };
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		l->fiducials[f] = (calib_fiducial_t){ fx[f], fy[f], f == 0 ? 2 : 1 };
	return 0;
}

static int check_parameters(const calib_layout_t *l, char *err, size_t errsz)
{
	if (l->n_depths < 2 || l->n_depths > CALIB_MAX_DEPTHS)
		return errmsg(err, errsz, -EINVAL, "depths: %zu given; between 2 and %d are needed", l->n_depths, CALIB_MAX_DEPTHS);
	if (l->depths[0] != 0)
		return errmsg(err, errsz, -EINVAL, "depths: the first depth must be 0 (the bare surface is the curve's first sample), "
			    "not %g", l->depths[0]);
	for (size_t i = 1; i < l->n_depths; i++)
		if (!(l->depths[i] > l->depths[i - 1]) || l->depths[i] > 100)
			return errmsg(err, errsz, -EINVAL, "depths: must increase and stay within 100 mm (%g after %g)", l->depths[i],
				    l->depths[i - 1]);
	/* The program writes Z to 0.001 mm and drills nothing shallower than
	 * GCODE_MIN_DEPTH: a depth it would round, or leave out, is a row of
	 * the layout the plate never has. */
	for (size_t i = 1; i < l->n_depths; i++)
		if (fabs(l->depths[i] * 1000 - round(l->depths[i] * 1000)) > 1e-6 || l->depths[i] < 2 * GCODE_MIN_DEPTH)
			return errmsg(err, errsz, -EINVAL, "depths: %g mm is not a whole number of the program's 0.001 mm "
				      "steps; give depths (and a step) of 0.001 mm or more, in 0.001 mm", l->depths[i]);
	if (!(l->diameter >= 0.05 && l->diameter <= 20))
		return errmsg(err, errsz, -EINVAL, "diameter: %g mm; allowed 0.05 to 20 mm", l->diameter);
	if (!(l->pitch > l->diameter * 1.05 && l->pitch <= 10 * l->diameter))
		return errmsg(err, errsz, -EINVAL, "pitch: %g mm must exceed the diameter %g mm by at least 5%% (a wall between "
			    "pits) and be at most 10 diameters", l->pitch, l->diameter);
	if (l->rows_per_depth < 1 || l->rows_per_depth > 20)
		return errmsg(err, errsz, -EINVAL, "rows-per-depth: %zu; allowed 1 to 20", l->rows_per_depth);
	if (l->pits_per_row < 3 || l->pits_per_row > 200)
		return errmsg(err, errsz, -EINVAL, "pits-per-row: %zu; allowed 3 to 200", l->pits_per_row);
	if (!(l->plunge_feed > 0 && l->plunge_feed <= 1e5) || !(l->spindle_rpm >= 0 && l->spindle_rpm <= 1e6))
		return errmsg(err, errsz, -EINVAL, "plunge feed %g mm/min or spindle speed %g rpm out of range", l->plunge_feed,
			    l->spindle_rpm);
	return 0;
}

int calib_layout_make(const calib_pattern_options_t *o, calib_layout_t *ret, char *err, size_t errsz)
{
	calib_layout_t l = { 0 };
	snprintf(l.material, sizeof l.material, "%s", o->material);
	l.margin = PLATE_MARGIN;
	l.diameter = o->diameter;
	l.pitch = o->pitch;
	l.plunge_feed = o->plunge_feed;
	l.spindle_rpm = o->spindle_rpm;
	l.rows_per_depth = o->rows_per_depth;
	l.pits_per_row = o->pits_per_row;
	l.n_depths = o->n_depths;
	memcpy(l.depths, o->depths, sizeof l.depths);
	int r = check_parameters(&l, err, errsz);
	if (r < 0)
		return r;
	if ((r = lay_out(&l)) < 0)
		return r;
	*ret = l;
	return 0;
}

int calib_layout_plan(const calib_layout_t *l, plan_t *ret)
{
	_cleanup_plan_ plan_t p;
	plan_init(&p);
	p.width = l->width;
	p.height = l->height;
	p.margin = l->margin;
	p.diameter = l->diameter;
	p.wall = l->pitch - l->diameter;
	snprintf(p.material, sizeof p.material, "%s", l->material);
	p.cell_area = calib_cell_area(l);
	p.max_depth = l->depths[l->n_depths - 1];
	p.plunge_feed = l->plunge_feed;
	p.spindle_rpm = l->spindle_rpm;
	snprintf(p.method, sizeof p.method, "calibration");
	snprintf(p.order, sizeof p.order, "serpentine");
	size_t n_fid = 7 * (CALIB_FIDUCIALS - 1) + 19;
	p.pits = calloc(l->n_pits + n_fid, sizeof *p.pits);
	if (!p.pits)
		return -ENOMEM;
	/* row by row, alternating direction, so the tool never crosses the pattern */
	for (size_t k = 0; k < l->n_pits / l->pits_per_row; k++)
		for (size_t c = 0; c < l->pits_per_row; c++) {
			size_t col = k % 2 ? l->pits_per_row - 1 - c : c;
			const calib_pit_t *q = &l->pits[k * l->pits_per_row + col];
			if (l->depths[q->depth_index] > 0) /* a depth-0 cell is bare surface, not a pit */
				p.pits[p.n_pits++] = (pit_t){ .x = q->x, .y = q->y, .depth = l->depths[q->depth_index],
						       .area = p.cell_area };
		}
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		double xy[19][2];
		size_t n = calib_fiducial_pits(l, f, xy);
		for (size_t i = 0; i < n; i++)
			p.pits[p.n_pits++] = (pit_t){ .x = xy[i][0], .y = xy[i][1], .depth = p.max_depth,
						       .area = p.cell_area };
	}
	*ret = p;
	plan_init(&p);
	return 0;
}

/* ---------------------------------------------------------------- layout.json */

int calib_layout_save(const calib_layout_t *l, const char *path, char *err, size_t errsz)
{
	json_t *root = json_object(), *depths = json_array(), *pits = json_array(), *fids = json_array();
	int r = -ENOMEM;
	_cleanup_free_ char *text = NULL;
	if (!root || !depths || !pits || !fids)
		goto out;
	for (size_t i = 0; i < l->n_depths; i++)
		json_array_append_new(depths, json_real(l->depths[i]));
	for (size_t i = 0; i < l->n_pits; i++)
		json_array_append_new(pits, json_pack("{sfsfsf}", "x", l->pits[i].x, "y", l->pits[i].y, "depth",
						      l->depths[l->pits[i].depth_index]));
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		double xy[19][2];
		size_t n = calib_fiducial_pits(l, f, xy);
		json_t *fp = json_array();
		for (size_t i = 0; fp && i < n; i++)
			json_array_append_new(fp, json_pack("[ff]", xy[i][0], xy[i][1]));
		json_array_append_new(fids, json_pack("{sfsfsisfso}", "x", l->fiducials[f].x, "y", l->fiducials[f].y,
						      "rings", (int)l->fiducials[f].rings, "depth",
						      l->depths[l->n_depths - 1], "pits", fp));
	}
	json_object_set_new(root, "version", json_integer(CALIB_LAYOUT_VERSION));
	json_object_set_new(root, "material", json_string(l->material));
	json_object_set_new(root, "plate", json_pack("{sfsfsf}", "width", l->width, "height", l->height, "margin",
						     l->margin));
	json_object_set_new(root, "pit", json_pack("{sfsfsf}", "diameter", l->diameter, "pitch", l->pitch,
						   "cell_area", calib_cell_area(l)));
	json_object_set_new(root, "cutting", json_pack("{sfsf}", "plunge_feed", l->plunge_feed, "spindle_rpm",
						       l->spindle_rpm));
	json_object_set_new(root, "rows_per_depth", json_integer((json_int_t)l->rows_per_depth));
	json_object_set_new(root, "pits_per_row", json_integer((json_int_t)l->pits_per_row));
	json_object_set(root, "depths", depths);
	json_object_set(root, "pits", pits);
	json_object_set(root, "fiducials", fids);
	/* the reference patch lies beside the plate; its place is given in photo pixels when measuring */
	json_object_set_new(root, "reference", json_null());
	text = json_dumps(root, JSON_INDENT(1) | JSON_REAL_PRECISION(10));
	r = text ? write_output_file(path, text, strlen(text), 0644) : -ENOMEM;
	if (r < 0)
		errmsg(err, errsz, -EINVAL, "%s: cannot write the layout: %s", path, strerror(-r));
out:
	json_decref(depths);
	json_decref(pits);
	json_decref(fids);
	json_decref(root);
	return r;
}

static int get_number(json_t *obj, const char *origin, const char *key, double lo, double hi, double *out,
		      char *err, size_t errsz)
{
	json_t *v = json_object_get(obj, key);
	if (!json_is_number(v))
		return errmsg(err, errsz, -EINVAL, "%s: \"%s\" must be a number", origin, key);
	double x = json_number_value(v);
	if (!isfinite(x) || x < lo || x > hi)
		return errmsg(err, errsz, -EINVAL, "%s: \"%s\" = %g is outside [%g, %g]", origin, key, x, lo, hi);
	*out = x;
	return 0;
}

static int get_count(json_t *obj, const char *origin, const char *key, size_t *out, char *err, size_t errsz)
{
	double v;
	int r = get_number(obj, origin, key, 1, 1e6, &v, err, errsz);
	if (r < 0)
		return r;
	if (v != floor(v))
		return errmsg(err, errsz, -EINVAL, "%s: \"%s\" = %g must be a whole number", origin, key, v);
	*out = (size_t)v;
	return 0;
}

/* The layout is rebuilt from its parameters and must agree with the pits
 * and fiducials it lists: a file edited by hand (or for another pattern)
 * is refused rather than measured wrongly. */
static int check_listed_geometry(const calib_layout_t *l, json_t *root, const char *origin, char *err, size_t errsz)
{
	json_t *pits = json_object_get(root, "pits"), *fids = json_object_get(root, "fiducials");
	if (!json_is_array(pits) || json_array_size(pits) != l->n_pits)
		return errmsg(err, errsz, -EINVAL, "%s: \"pits\" must list the %zu pits of %zu depths x %zu rows x %zu pits", origin,
			    l->n_pits, l->n_depths, l->rows_per_depth, l->pits_per_row);
	const double tol = 1e-4 * l->pitch;
	for (size_t i = 0; i < l->n_pits; i++) {
		json_t *p = json_array_get(pits, i);
		double x = json_number_value(json_object_get(p, "x")), y = json_number_value(json_object_get(p, "y"));
		double d = json_number_value(json_object_get(p, "depth"));
		if (!json_is_object(p) || fabs(x - l->pits[i].x) > tol || fabs(y - l->pits[i].y) > tol ||
		    fabs(d - l->depths[l->pits[i].depth_index]) > 1e-6)
			return errmsg(err, errsz, -EINVAL, "%s: pits[%zu] is not where this pattern puts it ((%.4f, %.4f) at %g mm)",
				    origin, i, l->pits[i].x, l->pits[i].y, l->depths[l->pits[i].depth_index]);
	}
	if (!json_is_array(fids) || json_array_size(fids) != CALIB_FIDUCIALS)
		return errmsg(err, errsz, -EINVAL, "%s: \"fiducials\" must list %d fiducials", origin, CALIB_FIDUCIALS);
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		json_t *fd = json_array_get(fids, f);
		double x = json_number_value(json_object_get(fd, "x")), y = json_number_value(json_object_get(fd, "y"));
		if (fabs(x - l->fiducials[f].x) > tol || fabs(y - l->fiducials[f].y) > tol)
			return errmsg(err, errsz, -EINVAL, "%s: fiducials[%zu] is not at (%.4f, %.4f) where this pattern puts it", origin,
				    f, l->fiducials[f].x, l->fiducials[f].y);
	}
	return 0;
}

int calib_layout_from_json(calib_layout_t *ret, const char *text, size_t len, const char *origin, char *err,
			   size_t errsz)
{
	json_error_t jerr;
	json_t *root = json_loadb(text, len, 0, &jerr);
	if (!root)
		return errmsg(err, errsz, -EINVAL, "%s:%d: not JSON: %s", origin, jerr.line, jerr.text);
	calib_layout_t l = { 0 };
	json_t *plate = json_object_get(root, "plate"), *pit = json_object_get(root, "pit");
	json_t *cut = json_object_get(root, "cutting"), *depths = json_object_get(root, "depths");
	json_t *material = json_object_get(root, "material"), *version = json_object_get(root, "version");
	int r;
	if (!json_is_integer(version) || json_integer_value(version) != CALIB_LAYOUT_VERSION)
		r = errmsg(err, errsz, -EINVAL, "%s: \"version\" must be %d (a layout written by pitmill calibrate pattern)", origin,
			 CALIB_LAYOUT_VERSION);
	else if (!json_is_string(material) || json_string_length(material) >= sizeof l.material)
		r = errmsg(err, errsz, -EINVAL, "%s: \"material\" must be a name of at most 63 characters", origin);
	else if (!json_is_object(plate) || !json_is_object(pit) || !json_is_object(cut))
		r = errmsg(err, errsz, -EINVAL, "%s: \"plate\", \"pit\" and \"cutting\" must be objects", origin);
	else if (!json_is_array(depths) || json_array_size(depths) < 2 || json_array_size(depths) > CALIB_MAX_DEPTHS)
		r = errmsg(err, errsz, -EINVAL, "%s: \"depths\" must be an array of 2 to %d depths", origin, CALIB_MAX_DEPTHS);
	else
		r = 0;
	if (r == 0) {
		snprintf(l.material, sizeof l.material, "%s", json_string_value(material));
		l.n_depths = json_array_size(depths);
		for (size_t i = 0; i < l.n_depths && r == 0; i++) {
			json_t *d = json_array_get(depths, i);
			if (!json_is_number(d))
				r = errmsg(err, errsz, -EINVAL, "%s: depths[%zu] must be a number", origin, i);
			else
				l.depths[i] = json_number_value(d);
		}
	}
	double width = 0, height = 0;
	const struct {
		json_t *obj;
		const char *key;
		double hi, *out;
	} numbers[] = {
		{ plate, "margin", 1000, &l.margin },	   { plate, "width", 1e4, &width },
		{ plate, "height", 1e4, &height },	   { pit, "diameter", 100, &l.diameter },
		{ pit, "pitch", 1000, &l.pitch },	   { cut, "plunge_feed", 1e5, &l.plunge_feed },
		{ cut, "spindle_rpm", 1e6, &l.spindle_rpm },
	};
	for (size_t i = 0; r == 0 && i < ARRAY_SIZE(numbers); i++)
		r = get_number(numbers[i].obj, origin, numbers[i].key, 0, numbers[i].hi, numbers[i].out, err, errsz);
	if (r == 0)
		r = get_count(root, origin, "rows_per_depth", &l.rows_per_depth, err, errsz);
	if (r == 0)
		r = get_count(root, origin, "pits_per_row", &l.pits_per_row, err, errsz);
	if (r == 0) {
		char inner[512];
		if ((r = check_parameters(&l, inner, sizeof inner)) < 0)
			errmsg(err, errsz, -EINVAL, "%s: %s", origin, inner);
	}
	if (r == 0 && (r = lay_out(&l)) == 0) {
		if (fabs(width - l.width) > 1e-6 || fabs(height - l.height) > 1e-6)
			r = errmsg(err, errsz, -EINVAL, "%s: plate %g x %g mm does not match the pattern's %g x %g mm", origin, width,
				 height, l.width, l.height);
		else
			r = check_listed_geometry(&l, root, origin, err, errsz);
	}
	json_decref(root);
	if (r < 0) {
		calib_layout_free(&l);
		return r;
	}
	*ret = l;
	return 0;
}

int calib_layout_load(calib_layout_t *l, const char *path, char *err, size_t errsz)
{
	_cleanup_free_ char *text = NULL;
	size_t len;
	int r = read_file_full(path, LAYOUT_MAX_BYTES, &text, &len);
	if (r < 0)
		return errmsg(err, errsz, -EINVAL, "%s: cannot read the layout: %s", path, strerror(-r)), r;
	return calib_layout_from_json(l, text, len, path, err, errsz);
}

/* ---------------------------------------------------------------- sheet */

#define SHEET_PX_PER_MM 20.0
#define SHEET_LABEL_SCALE 3u

int calib_write_sheet(const calib_layout_t *l, const char *path, char *err, size_t errsz)
{
	_cleanup_plan_ plan_t plan;
	_cleanup_raster_ raster_t pits = { 0 };
	_cleanup_canvas_ canvas_t c = { 0 };
	int r;
	if ((r = calib_layout_plan(l, &plan)) < 0 || (r = simulate_pitmap(&plan, 1 / SHEET_PX_PER_MM, &pits)) < 0)
		return r;
	const double label_w = canvas_text_width(SHEET_LABEL_SCALE, "00.00 mm") + 20, title_h = 40;
	const colour_t white = { 1, 1, 1 }, black = { 0, 0, 0 }, grey = { 0.3f, 0.3f, 0.3f };
	if ((r = canvas_alloc(&c, (size_t)label_w + pits.width + 10, (size_t)title_h + pits.height + 10, white)) < 0)
		return r;
	for (size_t j = 0; j < pits.height; j++)
		for (size_t i = 0; i < pits.width; i++) {
			float v = raster_at(&pits, i, j);
			float *px = &c.rgb[((j + (size_t)title_h) * c.width + i + (size_t)label_w) * 3];
			px[0] = px[1] = px[2] = v;
		}
	/* plate coordinates -> sheet pixels */
#define SX(x) (label_w + (x) / pits.sx)
#define SY(y) (title_h + (l->height - (y)) / pits.sy)
	canvas_line(&c, SX(0), SY(0), SX(l->width), SY(0), 2, black);
	canvas_line(&c, SX(l->width), SY(0), SX(l->width), SY(l->height), 2, black);
	canvas_line(&c, SX(l->width), SY(l->height), SX(0), SY(l->height), 2, black);
	canvas_line(&c, SX(0), SY(l->height), SX(0), SY(0), 2, black);
	const double m = l->margin;
	canvas_line(&c, SX(m), SY(m), SX(l->width - m), SY(m), 1, grey);
	canvas_line(&c, SX(l->width - m), SY(m), SX(l->width - m), SY(l->height - m), 1, grey);
	canvas_line(&c, SX(l->width - m), SY(l->height - m), SX(m), SY(l->height - m), 1, grey);
	canvas_line(&c, SX(m), SY(l->height - m), SX(m), SY(m), 1, grey);
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		double xy[19][2];
		size_t n = calib_fiducial_pits(l, f, xy);
		for (size_t i = 0; i < n; i++)
			canvas_disc(&c, SX(xy[i][0]), SY(xy[i][1]), l->diameter / 2 / pits.sx, black);
	}
	/* depth-0 cells are not drilled: their places as rings */
	for (size_t i = 0; i < l->n_pits && l->pits[i].depth_index == 0; i++) {
		canvas_disc(&c, SX(l->pits[i].x), SY(l->pits[i].y), l->diameter / 2 / pits.sx, grey);
		canvas_disc(&c, SX(l->pits[i].x), SY(l->pits[i].y), l->diameter / 2 / pits.sx - 1.5, white);
	}
	char text[160];
	for (size_t d = 0; d < l->n_depths; d++) {
		const calib_pit_t *first = &l->pits[d * l->rows_per_depth * l->pits_per_row];
		double mid_y = first->y + (double)(l->rows_per_depth - 1) * sqrt(3) / 4 * l->pitch;
		snprintf(text, sizeof text, "%.2f mm", l->depths[d]);
		canvas_text(&c, label_w - 10 - canvas_text_width(SHEET_LABEL_SCALE, text), SY(mid_y) - 7, SHEET_LABEL_SCALE,
			    black, text);
		canvas_line(&c, label_w - 6, SY(mid_y), SX(first->x) - l->pitch / pits.sx, SY(mid_y), 1, grey);
	}
	snprintf(text, sizeof text, "%s  d %.2f  p %.2f  %gx%g mm", l->material, l->diameter, l->pitch, l->width,
		 l->height);
	canvas_text(&c, 10, 10, SHEET_LABEL_SCALE, black, text);
#undef SX
#undef SY
	return canvas_write_png(&c, path, err, errsz);
}
