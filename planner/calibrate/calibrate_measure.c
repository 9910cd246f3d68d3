/*
 * calibrate_measure.c — a photo of the pattern into albedo(depth)
 * (calibrate.h; the procedure and the maths are docs/calibration.md).
 *
 * The photo arrives as linear luminance. In order:
 *
 * 1. Locate. The fiducials' photo positions (given, or found by
 *    calibrate_locate.c) give a first homography H from plate to photo.
 *    It is refined on every clearly visible pit: around each pit's
 *    predicted place the darkness-weighted centroid is taken (in plate
 *    coordinates, through H), and H is re-fit by DLT to all those pairs.
 *    The pits' RMS distance from where the refined H puts them proves the
 *    layout matches the photo; too large, and the measurement is refused.
 *
 * 2. Light. What the camera records is albedo x illumination x lens
 *    falloff. Illumination under a diffuse tent is taken as uniform; the
 *    lens falls off radially about the image centre (vignetting, about
 *    cos^4 of the field angle). The bare, unpitted surface — the margin,
 *    the gaps around the fiducials and the depth-0 cells — has one albedo,
 *    so its luminance L(r) = c0 (1 + k1 r^2 + k2 r^4) is fit by least
 *    squares (r: distance from the image centre over the half-diagonal),
 *    and every value is divided by 1 + k1 r^2 + k2 r^4, the reference
 *    patch's included. The reference patch, of known albedo A, then turns
 *    the corrected values into albedo: a = A x value / mean(reference).
 *
 * 3. Cells. Each pit's cell mean is the integral of the corrected photo
 *    over its Voronoi cell — the hexagon of the lattice, a hexagonal box
 *    filter — sampled on a plate-coordinate grid fine enough to give
 *    every photo pixel at least two samples a side, and mapped into the
 *    photo through H (so perspective needs no Jacobian: the samples are
 *    evenly spread over the plate, not over the photo).
 *
 * 4. Curve. Cell albedos are averaged per depth; the means, weighted by
 *    their cell counts, are made non-increasing by pool-adjacent-
 *    violators (the least-squares monotone fit); the material keeps them
 *    as samples with linear interpolation between.
 */
#include "planner/calibrate/calibrate.h"
#include "planner/errmsg.h"
#include "common/macro.h"

#include <math.h>
#include <string.h>

#define SATURATED_LEVEL 0.99       /* linear luminance a clipped 8-bit pixel decodes to (254, 255) */
#define SATURATED_FRACTION 0.01    /* more saturated reference pixels than this and it is refused */
#define REFINE_ITERATIONS 3
#define REFINE_MAX_RESIDUAL 0.10   /* pitches: the refined fit must place pits this well */
#define VIGNETTE_MIN 0.2           /* a fitted falloff outside [MIN, MAX] is not a lens */
#define VIGNETTE_MAX 2.0
#define MIN_PX_PER_MM 5.0          /* docs/calibration.md asks for at least this on the plate */
#define CENTROID_SAMPLES 48        /* a pit's centroid is sampled at most this finely a side */
#define LARGE_FIDUCIAL_CONTRAST 0.1 /* the two-ring rosette's outer ring: this much darker than bare */
#define PITS_SHOWING 0.75          /* of the landmark pits, at least this fraction must show */
#define NOISE_SIGMAS 3.0           /* a pit shows when darker than its surround by this many sigma */
#define REFERENCE_BLOCKS 3         /* the reference patch, cut into 3 x 3 blocks, must be uniform: */
#define REFERENCE_UNEVEN 0.05      /* no block's mean this fraction away from the patch's */
#define REFERENCE_DARKEST 0.05     /* a reference patch darker than this (linear) is not exposed */
#define BARE_OVER_WHITE 1.02       /* a bare surface brighter than this: the reference reads too dark */
#define FALL_SIGNIFICANCE 5.0      /* the fall with depth: this many standard errors at least */
_Static_assert(REFERENCE_BLOCKS == 3, "the reference's blocks are named top-left .. bottom-right");

typedef struct photo_view {
	const raster_t *photo;
	homography_t H;         /* plate mm -> photo pixels */
	double k1, k2;          /* vignette */
	double cu, cv, r2norm;  /* image centre, 1 / half-diagonal^2 */
} photo_view_t;

/* Bilinear between pixel centres ((i + 0.5, j + 0.5) in pixel units,
 * v down), clamped to the edge. */
static double photo_at(const raster_t *p, double u, double v)
{
	double x = CLAMP(u - 0.5, 0.0, (double)p->width - 1), y = CLAMP(v - 0.5, 0.0, (double)p->height - 1);
	size_t i = MIN((size_t)x, p->width - 1), j = MIN((size_t)y, p->height - 1);
	size_t i1 = MIN(i + 1, p->width - 1), j1 = MIN(j + 1, p->height - 1);
	double fx = x - (double)i, fy = y - (double)j;
	return (1 - fy) * ((1 - fx) * raster_at(p, i, j) + fx * raster_at(p, i1, j)) +
	       fy * ((1 - fx) * raster_at(p, i, j1) + fx * raster_at(p, i1, j1));
}

static double radius2(const photo_view_t *pv, double u, double v)
{
	return ((u - pv->cu) * (u - pv->cu) + (v - pv->cv) * (v - pv->cv)) * pv->r2norm;
}

static double falloff(const photo_view_t *pv, double u, double v)
{
	double r2 = radius2(pv, u, v);
	return 1 + pv->k1 * r2 + pv->k2 * r2 * r2;
}

/* The photo at plate point (x, y): raw, or corrected for the vignette. */
static double plate_raw(const photo_view_t *pv, double x, double y)
{
	double u, v;
	if (homography_apply(&pv->H, x, y, &u, &v) < 0)
		return 0;
	return photo_at(pv->photo, u, v);
}

static double plate_corrected(const photo_view_t *pv, double x, double y)
{
	double u, v;
	if (homography_apply(&pv->H, x, y, &u, &v) < 0)
		return 0;
	return photo_at(pv->photo, u, v) / falloff(pv, u, v);
}

/* Photo pixels per plate mm near (x, y). */
static double pixels_per_mm(const photo_view_t *pv, double x, double y)
{
	double u0, v0, u1, v1, u2, v2;
	if (homography_apply(&pv->H, x, y, &u0, &v0) < 0 || homography_apply(&pv->H, x + 1, y, &u1, &v1) < 0 ||
	    homography_apply(&pv->H, x, y + 1, &u2, &v2) < 0)
		return 1;
	return sqrt(fabs((u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)));
}

static bool is_drilled(const calib_layout_t *l, const calib_pit_t *p)
{
	return l->depths[p->depth_index] > 0;
}

/* ---------------------------------------------------------------- 1. locate */

/* Darkness-weighted centroid of the pit predicted at (x, y), in plate mm
 * through the current H. False if there is no contrast to go by. */
static bool pit_centroid(const photo_view_t *pv, double x, double y, double pitch, double step, double *cx,
			 double *cy)
{
	const double reach = 0.55 * pitch;
	/* however the corners fold the map, the search stays a bounded grid */
	const int n = (int)ceil(reach / MAX(step, reach / CENTROID_SAMPLES));
	step = reach / n;
	double vmax = 0, vmin = INFINITY;
	for (int b = -n; b <= n; b++)
		for (int a = -n; a <= n; a++)
			if (hypot(a * step, b * step) <= reach) {
				double v = plate_raw(pv, x + a * step, y + b * step);
				vmax = MAX(vmax, v);
				vmin = MIN(vmin, v);
			}
	if (!(vmax > 0) || (vmax - vmin) < 0.05 * vmax)
		return false;
	double sw = 0, sx = 0, sy = 0;
	for (int b = -n; b <= n; b++)
		for (int a = -n; a <= n; a++)
			if (hypot(a * step, b * step) <= reach) {
				double w = vmax - plate_raw(pv, x + a * step, y + b * step);
				w *= w;
				sw += w;
				sx += w * a * step;
				sy += w * b * step;
			}
	*cx = x + sx / sw;
	*cy = y + sy / sw;
	return true;
}

/* Every drilled pit deep enough to show, and every fiducial pit. */
static size_t landmarks(const calib_layout_t *l, double (*xy)[2])
{
	size_t n = 0;
	const double visible = l->depths[l->n_depths - 1] / 3;
	for (size_t i = 0; i < l->n_pits; i++)
		if (l->depths[l->pits[i].depth_index] >= visible) {
			xy[n][0] = l->pits[i].x;
			xy[n++][1] = l->pits[i].y;
		}
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		n += calib_fiducial_pits(l, f, xy + n);
	return n;
}

static int refine_homography(const calib_layout_t *l, photo_view_t *pv, double *ret_residual, char *err, size_t errsz)
{
	const size_t cap = l->n_pits + 19 * CALIB_FIDUCIALS;
	_cleanup_free_ double(*plate)[2] = malloc(cap * sizeof *plate);
	_cleanup_free_ double(*seen)[2] = malloc(cap * sizeof *seen);
	_cleanup_free_ double(*found)[2] = malloc(cap * sizeof *found);
	_cleanup_free_ double(*photo)[2] = malloc(cap * sizeof *photo);
	if (!plate || !seen || !found || !photo)
		return -ENOMEM;
	const size_t n = landmarks(l, plate);
	double residual = INFINITY;
	/* each pass finds the pits under the current H, then re-fits H to them;
	 * the last pass only measures how well the final H places them */
	for (int it = 0; it <= REFINE_ITERATIONS; it++) {
		const double step = MIN(l->pitch / 12, 0.5 / pixels_per_mm(pv, l->width / 2, l->height / 2));
		size_t m = 0;
		for (size_t i = 0; i < n; i++) {
			double cx, cy, u, v;
			if (!pit_centroid(pv, plate[i][0], plate[i][1], l->pitch, step, &cx, &cy) ||
			    homography_apply(&pv->H, cx, cy, &u, &v) < 0)
				continue;
			memcpy(seen[m], plate[i], sizeof seen[m]);
			found[m][0] = cx - plate[i][0];
			found[m][1] = cy - plate[i][1];
			photo[m][0] = u;
			photo[m][1] = v;
			m++;
		}
		if (m < n / 2 || m < 8)
			return errmsg(err, errsz, -EDOM, "only %zu of the %zu pits the layout expects show in the photo where the "
				    "fiducials put them: is this the photo of this layout, with the corners in order?", m, n);
		double ss = 0;
		for (size_t i = 0; i < m; i++)
			ss += found[i][0] * found[i][0] + found[i][1] * found[i][1];
		residual = sqrt(ss / (double)m);
		if (it == REFINE_ITERATIONS)
			break;
		homography_t H;
		if (homography_fit((const double(*)[2])seen, (const double(*)[2])photo, m, &H) < 0)
			return errmsg(err, errsz, -EDOM, "the pits found in the photo give a degenerate homography");
		pv->H = H;
	}
	if (residual > REFINE_MAX_RESIDUAL * l->pitch)
		return errmsg(err, errsz, -EDOM, "the pattern is not where the layout says: pits lie %.3f mm (RMS) from "
			    "their places, more than %.3f mm; corners given by hand must each lie within a quarter pitch "
			    "(%.2f mm) of their fiducial's centre pit (or try --corners auto), and the layout must be "
			    "this plate's", residual, REFINE_MAX_RESIDUAL * l->pitch, l->pitch / 4);
	*ret_residual = residual;
	return 0;
}

/* Hand-given corners must go round a convex quadrilateral, the way the
 * fiducials go round the plate: crossed ones fold the homography over on
 * itself (a pixel then spans a micrometre of plate), reversed ones mirror
 * it. Plate y is up and photo v down, so lower-left, lower-right,
 * upper-right, upper-left turns clockwise in the photo. */
static int check_corners(const double (*c)[2], char *err, size_t errsz)
{
	int clockwise = 0, counter = 0;
	for (int k = 0; k < CALIB_FIDUCIALS; k++) {
		const double *a = c[k], *b = c[(k + 1) % 4], *d = c[(k + 2) % 4];
		double turn = (b[0] - a[0]) * (d[1] - b[1]) - (b[1] - a[1]) * (d[0] - b[0]);
		clockwise += turn < 0;
		counter += turn > 0;
	}
	if (clockwise == 4)
		return 0;
	if (counter == 4)
		return errmsg(err, errsz, -EINVAL, "the corners go round the plate the wrong way (as in a mirror): give the "
			    "fiducials in the order lower-left (the large one), lower-right, upper-right, upper-left");
	return errmsg(err, errsz, -EINVAL, "the corners cross: (%.0f, %.0f), (%.0f, %.0f), (%.0f, %.0f), (%.0f, %.0f) do "
		    "not go round a convex quadrilateral; give the fiducials in the order lower-left (the large one), "
		    "lower-right, upper-right, upper-left", c[0][0], c[0][1], c[1][0], c[1][1], c[2][0], c[2][1], c[3][0],
		    c[3][1]);
}

static int too_few_pixels(const calib_layout_t *l, const raster_t *photo, const char *how, double px_per_mm, char *err,
			  size_t errsz)
{
	return errmsg(err, errsz, -EDOM, "the plate is %s %.2f pixels a millimetre in this %zu x %zu photo: far too "
		    "small to see its %g mm pits (at least %g px/mm); photograph it from closer or at a higher "
		    "resolution", how, px_per_mm, photo->width, photo->height, l->diameter, MIN_PX_PER_MM);
}

/* The large fiducial tells the photo's orientation: its outer ring, where
 * the other three rosettes have bare surface, must be the darkest. */
static double outer_ring_level(const calib_layout_t *l, const photo_view_t *pv, size_t f)
{
	double xy[19][2];
	size_t n = calib_fiducial_pits(l, 0, xy);
	double sum = 0;
	for (size_t i = 7; i < n; i++)
		sum += plate_raw(pv, l->fiducials[f].x + xy[i][0] - xy[0][0], l->fiducials[f].y + xy[i][1] - xy[0][1]);
	return sum / (double)(n - 7);
}

static int check_large_fiducial(const calib_layout_t *l, const photo_view_t *pv, char *err, size_t errsz)
{
	static const char *const names[] = { "lower-left", "lower-right", "upper-right", "upper-left" };
	double ring[CALIB_FIDUCIALS];
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		ring[f] = outer_ring_level(l, pv, f);
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		double others = INFINITY;
		for (size_t k = 0; k < CALIB_FIDUCIALS; k++)
			if (k != f)
				others = MIN(others, ring[k]);
		if (!(ring[f] <= (1 - LARGE_FIDUCIAL_CONTRAST) * others))
			continue;
		if (f == 0)
			return 0;
		return errmsg(err, errsz, -EINVAL, "the large fiducial (two rings) is at the corner given %s, not the "
			    "first: the corners must start at the plate's lower-left, the large fiducial, and go "
			    "lower-right, upper-right, upper-left (is the photo rotated?)", names[f]);
	}
	return errmsg(err, errsz, -EDOM, "no large fiducial shows at any corner (its outer ring is no darker than bare "
		    "surface): is this a photo of the drilled pattern, with the corners at the fiducials' centre pits?");
}

/* The photo's own noise: the spread of differences between neighbouring
 * pixels of the reference patch (uniform, so only noise differs). */
static double reference_noise(const calib_measure_options_t *o, const raster_t *p)
{
	const double *R = o->reference;
	size_t x0 = (size_t)R[0], y0 = (size_t)R[1], x1 = MIN((size_t)(R[0] + R[2]), p->width);
	size_t y1 = MIN((size_t)(R[1] + R[3]), p->height);
	double ss = 0;
	size_t n = 0;
	for (size_t j = y0; j < y1; j++)
		for (size_t i = x0; i + 1 < x1; i++) {
			double d = raster_at(p, i + 1, j) - raster_at(p, i, j);
			ss += d * d;
			n++;
		}
	return n ? sqrt(ss / (double)n / 2) : 0;
}

/* The photo proves the pattern: most of the pits deep enough to show are
 * darker at their centre than at the bare corners of their cell, by more
 * than the photo's noise. Noise or blotches fit a homography as well as
 * pits do; they do not make every pit darker than its surround. */
static int check_pits_show(const calib_layout_t *l, const photo_view_t *pv, double noise, char *err, size_t errsz)
{
	_cleanup_free_ double(*xy)[2] = malloc((l->n_pits + 19 * CALIB_FIDUCIALS) * sizeof *xy);
	if (!xy)
		return -ENOMEM;
	const size_t n = landmarks(l, xy);
	const double inner = l->diameter / 4, corner = (l->diameter / 2 + l->pitch / sqrt(3)) / 2;
	const double margin = NOISE_SIGMAS * noise * sqrt(1.0 / 7 + 1.0 / 6); /* 7 samples against 6 */
	size_t showing = 0;
	for (size_t i = 0; i < n; i++) {
		double centre = plate_raw(pv, xy[i][0], xy[i][1]), around = 0;
		for (int k = 0; k < 6; k++) {
			double a = k * M_PI / 3, b = a + M_PI / 6;
			centre += plate_raw(pv, xy[i][0] + inner * cos(a), xy[i][1] + inner * sin(a));
			around += plate_raw(pv, xy[i][0] + corner * cos(b), xy[i][1] + corner * sin(b));
		}
		centre /= 7;
		around /= 6;
		showing += around - centre > MAX(margin, 0.02 * around);
	}
	if ((double)showing < PITS_SHOWING * (double)n)
		return errmsg(err, errsz, -EDOM, "only %zu of the %zu deepest pits and fiducial pits show darker than the "
			    "bare surface around them (by more than the photo's noise, %.4f): the photo does not show the "
			    "drilled pattern where the corners put it", showing, n, noise);
	return 0;
}

/* The whole pattern — every cell and fiducial with a pitch of bare
 * surface around it — must lie inside the photo. */
static int check_inside(const calib_layout_t *l, const photo_view_t *pv, char *err, size_t errsz)
{
	const double reach = (2 + 1.0) * l->pitch;
	double xs[2] = { INFINITY, -INFINITY }, ys[2] = { INFINITY, -INFINITY };
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		xs[0] = MIN(xs[0], l->fiducials[f].x - reach);
		xs[1] = MAX(xs[1], l->fiducials[f].x + reach);
		ys[0] = MIN(ys[0], l->fiducials[f].y - reach);
		ys[1] = MAX(ys[1], l->fiducials[f].y + reach);
	}
	for (int a = 0; a < 2; a++)
		for (int b = 0; b < 2; b++) {
			double u, v;
			if (homography_apply(&pv->H, xs[a], ys[b], &u, &v) < 0 || !(u >= 0 && v >= 0 &&
			    u <= (double)pv->photo->width && v <= (double)pv->photo->height))
				return errmsg(err, errsz, -EDOM, "the pattern reaches outside the photo (its corner (%.1f, %.1f) mm "
					    "maps to pixel (%.0f, %.0f) of %zu x %zu); photograph the whole plate", xs[a], ys[b],
					    u, v, pv->photo->width, pv->photo->height);
		}
	return 0;
}

/* ---------------------------------------------------------------- 2. light */

/* Distance from (x, y) to the nearest drilled pit: the pattern is a
 * lattice, so only the pits of the nearest rows and columns can be it. */
static double nearest_drilled(const calib_layout_t *l, const double (*fid)[2], size_t n_fid, double x, double y)
{
	const double P = l->pitch, r = sqrt(3) / 2 * P;
	const long rows = (long)(l->n_pits / l->pits_per_row), cols = (long)l->pits_per_row;
	const long k0 = lround((y - l->pits[0].y) / r), c0 = lround((x - l->pits[0].x) / P);
	double best = INFINITY;
	for (long k = MAX(k0 - 2, 0L); k <= MIN(k0 + 2, rows - 1); k++)
		for (long c = MAX(c0 - 2, 0L); c <= MIN(c0 + 2, cols - 1); c++) {
			const calib_pit_t *p = &l->pits[k * cols + c];
			if (is_drilled(l, p))
				best = MIN(best, hypot(p->x - x, p->y - y));
		}
	for (size_t i = 0; i < n_fid; i++)
		best = MIN(best, hypot(fid[i][0] - x, fid[i][1] - y));
	return best;
}

static int solve3(double A[3][3], double b[3], size_t n)
{
	for (size_t k = 0; k < n; k++) {
		if (!(fabs(A[k][k]) > 1e-12))
			return -EDOM;
		for (size_t i = k + 1; i < n; i++) {
			double f = A[i][k] / A[k][k];
			for (size_t j = k; j < n; j++)
				A[i][j] -= f * A[k][j];
			b[i] -= f * b[k];
		}
	}
	for (size_t k = n; k-- > 0;) {
		for (size_t j = k + 1; j < n; j++)
			b[k] -= A[k][j] * b[j];
		b[k] /= A[k][k];
	}
	return 0;
}

/* Calls fn at every point of the bare surface (half a pitch apart, clear of
 * every pit and fiducial) with its place in the photo; returns how many. */
static size_t for_each_bare_point(const calib_layout_t *l, const photo_view_t *pv,
				  void (*fn)(void *userdata, double u, double v), void *userdata)
{
	double fid[19 * CALIB_FIDUCIALS][2];
	size_t n_fid = 0;
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		n_fid += calib_fiducial_pits(l, f, fid + n_fid);
	const double step = l->pitch / 2, clear = l->diameter / 2 + 0.4 * l->pitch, edge = l->pitch;
	size_t count = 0;
	for (double y = edge; y <= l->height - edge; y += step)
		for (double x = edge; x <= l->width - edge; x += step) {
			double u, v;
			if (nearest_drilled(l, (const double(*)[2])fid, n_fid, x, y) < clear ||
			    homography_apply(&pv->H, x, y, &u, &v) < 0)
				continue;
			fn(userdata, u, v);
			count++;
		}
	return count;
}

struct falloff_sums {
	const photo_view_t *pv;
	double A[3][3], b[3];
};

static void add_falloff_sample(void *userdata, double u, double v)
{
	struct falloff_sums *s = userdata;
	double r2 = radius2(s->pv, u, v), basis[3] = { 1, r2, r2 * r2 }, L = photo_at(s->pv->photo, u, v);
	for (int i = 0; i < 3; i++) {
		for (int j = 0; j < 3; j++)
			s->A[i][j] += basis[i] * basis[j];
		s->b[i] += basis[i] * L;
	}
}

/* A photo pixel is clipped if its luminance is white, or (the colour
 * photo's record) any one of its channels sits at the top code: red and
 * green clipped on a warm surface leave the luminance well below white
 * and the albedo wrong. */
static bool clipped_at(const raster_t *photo, const raster_t *clipped, double u, double v)
{
	if (photo_at(photo, u, v) >= SATURATED_LEVEL)
		return true;
	if (!clipped || !(u >= 0 && v >= 0))
		return false;
	size_t i = MIN((size_t)u, clipped->width - 1), j = MIN((size_t)v, clipped->height - 1);
	return raster_at(clipped, i, j) > 0.5f;
}

struct clip_count {
	const raster_t *photo, *clipped;
	size_t n;
};

static void count_clipped(void *userdata, double u, double v)
{
	struct clip_count *c = userdata;
	c->n += clipped_at(c->photo, c->clipped, u, v);
}

/* The bare surface is the top of the albedo curve: clipped there, the
 * curve would be flattened from its first sample on. */
static int check_bare_surface_exposure(const calib_layout_t *l, const photo_view_t *pv, const raster_t *clipped,
				       char *err, size_t errsz)
{
	struct clip_count c = { .photo = pv->photo, .clipped = clipped };
	size_t n = for_each_bare_point(l, pv, count_clipped, &c);
	if (n > 0 && (double)c.n > SATURATED_FRACTION * (double)n)
		return errmsg(err, errsz, -ERANGE, "the bare surface is saturated (%zu of %zu samples clipped white in at "
			    "least one colour channel); expose less so the brightest thing in the photo stays below white in "
			    "every channel", c.n, n);
	return 0;
}

static int fit_vignette(const calib_layout_t *l, photo_view_t *pv, char *err, size_t errsz)
{
	struct falloff_sums s = { .pv = pv };
	size_t count = for_each_bare_point(l, pv, add_falloff_sample, &s);
	double (*A)[3] = s.A, *b = s.b;
	if (count < 20)
		return errmsg(err, errsz, -EDOM, "too little bare surface (%zu samples) to see the light by", count);
	double A2[3][3], b2[3];
	memcpy(A2, s.A, sizeof A2);
	memcpy(b2, s.b, sizeof b2);
	/* the r^4 term needs a spread of radii; without one fall back to r^2 alone */
	if (solve3(A, b, 3) < 0 || !isfinite(b[2])) {
		memcpy(s.A, A2, sizeof A2);
		memcpy(s.b, b2, sizeof b2);
		if (solve3(A, b, 2) < 0)
			return errmsg(err, errsz, -EDOM, "cannot fit the light falloff to the bare surface");
		b[2] = 0;
	}
	if (!(b[0] > 0))
		return errmsg(err, errsz, -ERANGE, "the bare surface is black in the photo; expose it properly");
	pv->k1 = b[1] / b[0];
	pv->k2 = b[2] / b[0];
	/* from the centre (r = 0) to the photo's corners (r = 1) it must look like a lens's falloff */
	for (double r2 = 0; r2 <= 1 + 1e-9; r2 += 0.125) {
		double f = 1 + pv->k1 * r2 + pv->k2 * r2 * r2;
		if (f < VIGNETTE_MIN || f > VIGNETTE_MAX)
			return errmsg(err, errsz, -EDOM, "the light across the bare surface varies too much to be lens falloff "
				    "(a factor %.2f at r^2 = %.3f); light the plate evenly, or pass --vignette none if the photo "
				    "is flat-fielded", f, r2);
	}
	return 0;
}

static int reference_level(const calib_measure_options_t *o, const photo_view_t *pv, double *ret, char *err,
			   size_t errsz)
{
	const double *R = o->reference;
	const raster_t *p = pv->photo;
	if (!(R[0] >= 0 && R[1] >= 0 && R[2] >= 1 && R[3] >= 1 && R[0] + R[2] <= (double)p->width &&
	      R[1] + R[3] <= (double)p->height))
		return errmsg(err, errsz, -EINVAL, "--reference %g,%g,%g,%g is not inside the %zu x %zu photo", R[0], R[1], R[2],
			    R[3], p->width, p->height);
	size_t x0 = (size_t)R[0], y0 = (size_t)R[1], x1 = (size_t)(R[0] + R[2]), y1 = (size_t)(R[1] + R[3]);
	double sum = 0, block[REFERENCE_BLOCKS][REFERENCE_BLOCKS] = { { 0 } };
	size_t n = 0, saturated = 0, block_n[REFERENCE_BLOCKS][REFERENCE_BLOCKS] = { { 0 } };
	for (size_t j = y0; j < y1; j++)
		for (size_t i = x0; i < x1; i++) {
			double v = raster_at(p, i, j), corrected = v / falloff(pv, i + 0.5, j + 0.5);
			size_t bi = (i - x0) * REFERENCE_BLOCKS / (x1 - x0), bj = (j - y0) * REFERENCE_BLOCKS / (y1 - y0);
			saturated += clipped_at(p, o->clipped, i + 0.5, j + 0.5);
			sum += corrected;
			block[bj][bi] += corrected;
			block_n[bj][bi]++;
			n++;
		}
	if ((double)saturated > SATURATED_FRACTION * (double)n)
		return errmsg(err, errsz, -ERANGE, "the reference patch is saturated (%zu of %zu pixels clipped white in at "
			    "least one colour channel); expose less so the brightest thing in the photo stays below white in "
			    "every channel", saturated, n);
	*ret = sum / (double)n;
	if (!(*ret > REFERENCE_DARKEST))
		return errmsg(err, errsz, -ERANGE, "the reference patch is dark (mean %.4f, below %.2f): is --reference "
			    "wholly on the reference card, uncovered, and the photo exposed?", *ret, REFERENCE_DARKEST);
	/* a box partly off the card (or partly covered) is a mixture, not the reference */
	for (size_t bj = 0; bj < REFERENCE_BLOCKS; bj++)
		for (size_t bi = 0; bi < REFERENCE_BLOCKS; bi++) {
			double m = block_n[bj][bi] ? block[bj][bi] / (double)block_n[bj][bi] : *ret;
			if (fabs(m - *ret) > REFERENCE_UNEVEN * *ret)
				return errmsg(err, errsz, -ERANGE, "the reference patch is not uniform: its %s part reads %.0f%% "
					    "%s than the whole; the --reference box must lie wholly on a uniform, uncovered "
					    "reference", (const char *[]){ "top-left", "top", "top-right", "left", "middle",
					    "right", "bottom-left", "bottom", "bottom-right" }[bj * REFERENCE_BLOCKS + bi],
					    100 * fabs(m - *ret) / *ret, m < *ret ? "darker" : "brighter");
		}
	return 0;
}

/* ---------------------------------------------------------------- 3. cells */

/* Mean of the corrected photo over the hexagonal Voronoi cell (flat sides
 * facing +-x and +-60 degrees, inradius P / 2) centred at (x, y). */
static double cell_mean(const photo_view_t *pv, double x, double y, double pitch, double step)
{
	const double in = pitch / 2, out = pitch / sqrt(3);
	const int nx = (int)ceil(in / step), ny = (int)ceil(out / step);
	double sum = 0;
	size_t n = 0;
	for (int b = -ny; b <= ny; b++)
		for (int a = -nx; a <= nx; a++) {
			double dx = (a + 0.5 * (b & 1)) * step, dy = b * step;
			if (fabs(dx) > in || fabs(0.5 * dx + sqrt(3) / 2 * dy) > in || fabs(-0.5 * dx + sqrt(3) / 2 * dy) > in)
				continue;
			sum += plate_corrected(pv, x + dx, y + dy);
			n++;
		}
	return n ? sum / (double)n : 0;
}

/* ---------------------------------------------------------------- 4. curve */

void calib_pav_decreasing(double *y, const double *w, size_t n)
{
	if (n == 0)
		return;
	/* blocks: value, weight, length; merged while a later block is brighter */
	double *val = malloc(n * sizeof *val), *wt = malloc(n * sizeof *wt);
	size_t *len = malloc(n * sizeof *len);
	if (!val || !wt || !len) {
		free(val), free(wt), free(len);
		return;
	}
	size_t b = 0;
	for (size_t i = 0; i < n; i++) {
		val[b] = y[i];
		wt[b] = w ? w[i] : 1;
		len[b] = 1;
		while (b > 0 && val[b] > val[b - 1]) {
			double W = wt[b - 1] + wt[b];
			val[b - 1] = W > 0 ? (val[b - 1] * wt[b - 1] + val[b] * wt[b]) / W : (val[b - 1] + val[b]) / 2;
			wt[b - 1] = W;
			len[b - 1] += len[b];
			b--;
		}
		b++;
	}
	for (size_t k = 0, i = 0; k < b; k++)
		for (size_t j = 0; j < len[k]; j++)
			y[i++] = val[k];
	free(val);
	free(wt);
	free(len);
}

static int make_sprites(const calib_layout_t *l, const photo_view_t *pv, double scale, calib_result_t *res)
{
	const size_t S = CALIB_SPRITE_PIXELS;
	const double side = sqrt(calib_cell_area(l)), px = side / (double)S;
	for (size_t d = 0; d < l->n_depths; d++) {
		raster_t *s = &res->sprites[d];
		int r = raster_alloc(s, S, S);
		if (r < 0)
			return r;
		s->x0 = -side / 2;
		s->y1 = side / 2;
		s->sx = s->sy = px;
		memset(s->v, 0, S * S * sizeof *s->v);
		size_t count = 0;
		for (size_t i = 0; i < l->n_pits; i++) {
			if (l->pits[i].depth_index != d)
				continue;
			count++;
			for (size_t j = 0; j < S; j++)
				for (size_t k = 0; k < S; k++) {
					double sum = 0;
					for (int q = 0; q < 4; q++) /* 2 x 2 samples a sprite pixel */
						sum += plate_corrected(pv, l->pits[i].x - side / 2 + ((double)k + 0.25 + 0.5 * (q & 1)) * px,
								       l->pits[i].y + side / 2 - ((double)j + 0.25 + 0.5 * (q >> 1)) * px);
					s->v[j * S + k] += (float)(sum / 4);
				}
		}
		for (size_t p = 0; p < S * S; p++)
			s->v[p] = (float)CLAMP(s->v[p] * scale / (double)MAX(count, (size_t)1), 0.0, 1.0);
	}
	return 0;
}

void calib_result_free(calib_result_t *r)
{
	free(r->cell_albedo);
	free(r->cell_depth);
	r->cell_albedo = r->cell_depth = NULL;
	for (size_t d = 0; d < CALIB_MAX_DEPTHS; d++)
		raster_free(&r->sprites[d]);
}

int calib_measure(const calib_layout_t *l, const raster_t *photo, const calib_measure_options_t *o,
		  calib_result_t *ret, char *err, size_t errsz)
{
	_cleanup_calib_result_ calib_result_t res = { 0 };
	photo_view_t pv = { .photo = photo, .cu = (double)photo->width / 2, .cv = (double)photo->height / 2,
			    .r2norm = 4 / ((double)photo->width * photo->width + (double)photo->height * photo->height) };
	if (!(o->reference_albedo > 0 && o->reference_albedo <= 1))
		return errmsg(err, errsz, -EINVAL, "--reference-albedo %g must be in (0, 1]", o->reference_albedo);

	double corners[CALIB_FIDUCIALS][2], plate[CALIB_FIDUCIALS][2];
	int r;
	/* even filling the whole photo, the plate must get its pixels */
	const double best_ppm = (double)MAX(photo->width, photo->height) / MAX(l->width, l->height);
	if (best_ppm < MIN_PX_PER_MM)
		return too_few_pixels(l, photo, "at most", best_ppm, err, errsz);
	if (o->auto_locate) {
		if ((r = calib_locate_fiducials(l, photo, corners, err, errsz)) < 0)
			return r;
	} else
		memcpy(corners, o->corners, sizeof corners);
	if ((r = check_corners((const double(*)[2])corners, err, errsz)) < 0)
		return r;
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		plate[f][0] = l->fiducials[f].x;
		plate[f][1] = l->fiducials[f].y;
	}
	if (homography_fit((const double(*)[2])plate, (const double(*)[2])corners, CALIB_FIDUCIALS, &pv.H) < 0)
		return errmsg(err, errsz, -EDOM, "the four corners give a degenerate homography (three of them in a line, "
			    "or two the same)");
	const double ppm = pixels_per_mm(&pv, l->width / 2, l->height / 2);
	if (ppm < MIN_PX_PER_MM)
		return too_few_pixels(l, photo, "only", ppm, err, errsz);
	if ((r = check_inside(l, &pv, err, errsz)) < 0 || (r = check_large_fiducial(l, &pv, err, errsz)) < 0 ||
	    (r = refine_homography(l, &pv, &res.residual_mm, err, errsz)) < 0 || (r = check_inside(l, &pv, err, errsz)) < 0 ||
	    (r = check_pits_show(l, &pv, reference_noise(o, photo), err, errsz)) < 0)
		return r;
	if ((r = check_bare_surface_exposure(l, &pv, o->clipped, err, errsz)) < 0)
		return r;
	if (o->vignette == CALIB_VIGNETTE_RADIAL && (r = fit_vignette(l, &pv, err, errsz)) < 0)
		return r;
	if ((r = reference_level(o, &pv, &res.reference_level, err, errsz)) < 0)
		return r;
	const double scale = o->reference_albedo / res.reference_level;

	res.n_cells = l->n_pits;
	res.cell_albedo = calloc(l->n_pits, sizeof *res.cell_albedo);
	res.cell_depth = calloc(l->n_pits, sizeof *res.cell_depth);
	if (!res.cell_albedo || !res.cell_depth)
		return -ENOMEM;
	double count[CALIB_MAX_DEPTHS] = { 0 }, sum2[CALIB_MAX_DEPTHS] = { 0 };
	res.n_depths = l->n_depths;
	for (size_t i = 0; i < l->n_pits; i++) {
		const calib_pit_t *p = &l->pits[i];
		double step = MIN(l->pitch / 16, 0.5 / pixels_per_mm(&pv, p->x, p->y));
		double a = scale * cell_mean(&pv, p->x, p->y, l->pitch, step);
		res.cell_albedo[i] = a;
		res.cell_depth[i] = l->depths[p->depth_index];
		res.mean[p->depth_index] += a;
		sum2[p->depth_index] += a * a;
		count[p->depth_index]++;
	}
	for (size_t d = 0; d < l->n_depths; d++) {
		res.depth[d] = l->depths[d];
		res.mean[d] /= count[d];
		res.stddev[d] = sqrt(MAX(0.0, sum2[d] / count[d] - res.mean[d] * res.mean[d]));
		res.fit[d] = res.mean[d];
	}
	calib_pav_decreasing(res.fit, count, l->n_depths);
	if (res.fit[0] > BARE_OVER_WHITE)
		return errmsg(err, errsz, -ERANGE, "the bare surface measures albedo %.3f by the reference, brighter than "
			    "white: the reference reads too dark for --reference-albedo %g (is the box wholly on the "
			    "reference, uncovered, and is that its albedo?)", res.fit[0], o->reference_albedo);
	/* noise fits a homography and PAV makes any means monotone: the fall
	 * must stand far out of the cells' own spread */
	const size_t last = l->n_depths - 1;
	const double fall = res.mean[0] - res.fit[last];
	const double se = sqrt(res.stddev[0] * res.stddev[0] / count[0] + res.stddev[last] * res.stddev[last] / count[last]);
	if (!(fall > FALL_SIGNIFICANCE * se))
		return errmsg(err, errsz, -EDOM, "the albedo falls by %.4f from depth 0 to %g mm, within the cells' own "
			    "spread (standard error %.4f): the photo does not show the pattern's depths", fall,
			    res.depth[last], se);
	size_t usable = 0;
	while (usable + 1 < l->n_depths && res.fit[usable] > res.fit[l->n_depths - 1])
		usable++;
	if (usable == 0)
		return errmsg(err, errsz, -EDOM, "the albedo does not fall with depth (%.3f at %g mm, %.3f at %g mm): the "
			    "photo shows no contrast between the depths", res.mean[0], res.depth[0],
			    res.mean[l->n_depths - 1], res.depth[l->n_depths - 1]);
	res.usable_depth = res.depth[usable];
	res.vignette[0] = pv.k1;
	res.vignette[1] = pv.k2;
	res.plate_to_photo = pv.H;
	if ((r = make_sprites(l, &pv, scale, &res)) < 0)
		return r;
	*ret = res;
	memset(&res, 0, sizeof res);
	return 0;
}
