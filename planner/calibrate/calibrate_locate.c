/*
 * calibrate_locate.c — finding the pattern's fiducials in a photo
 * (calib_locate_fiducials, calibrate.h).
 *
 * A fiducial is a rosette of deep pits on bare surface: a dark disc in a
 * bright surround. That is what a centre-surround detector answers to:
 *   R = 1 - mean(centre box) / mean(surrounding square ring),
 * a contrast ratio, so the light's level and its slow falloff cancel. R is
 * evaluated over the photo at a geometric series of scales (box means in
 * O(1) each from a summed-area table) spanning every size the rosettes can
 * have if the pattern fills between a quarter of the photo and all of it;
 * local maxima, thinned so no two lie within each other's reach, are the
 * candidates.
 *
 * The four fiducials are then a choice among candidates: one large (the
 * two-ring rosette at the plate's origin) and three smaller of similar
 * size, forming a convex quadrilateral. Taking the large one first and
 * the others counter-clockwise as the plate is seen from above fixes their
 * order (a photo is not mirrored). Each such choice gives a homography,
 * and the choice kept is the one under which the layout looks most like
 * itself: the pits it predicts (every fiducial pit, every pit of the
 * deepest rows) darkest against the bare surface it predicts (around the
 * fiducials, the depth-0 cells). A wrong choice predicts pits on bare
 * surface and scores near zero.
 */
#include "planner/calibrate/calibrate.h"
#include "common/macro.h"

#include <math.h>
#include <stdarg.h>
#include <string.h>

#define MAX_CANDIDATES 32
#define MIN_RESPONSE 0.08        /* contrast a rosette must show at least */
#define MIN_TEMPLATE_SCORE 0.3   /* contrast of the predicted pits against bare surface */
#define SCALE_STEP 1.2

typedef struct candidate {
	double u, v;     /* photo pixels */
	double radius;   /* the scale it answered at: half the centre box, pixels */
	double response;
} candidate_t;

typedef struct sat {
	size_t w, h;
	double *s;   /* (w + 1) x (h + 1) */
} sat_t;

static double box_mean(const sat_t *t, long x0, long y0, long x1, long y1)
{
	x0 = CLAMP(x0, 0L, (long)t->w);
	x1 = CLAMP(x1, 0L, (long)t->w);
	y0 = CLAMP(y0, 0L, (long)t->h);
	y1 = CLAMP(y1, 0L, (long)t->h);
	if (x1 <= x0 || y1 <= y0)
		return 0;
	const size_t W = t->w + 1;
	double s = t->s[(size_t)y1 * W + (size_t)x1] - t->s[(size_t)y0 * W + (size_t)x1] - t->s[(size_t)y1 * W + (size_t)x0] +
		   t->s[(size_t)y0 * W + (size_t)x0];
	return s / (double)((x1 - x0) * (y1 - y0));
}

/* R at (x, y) for a rosette of radius r pixels: centre box of half-size
 * 0.75 r against the darkest of the four sides of the ring between
 * half-sizes 1.4 r and 2.2 r — a mark must stand in bright surface all
 * round, so the edge of the plate against a dark table does not answer. */
static double response(const sat_t *t, long x, long y, double r)
{
	long a = MAX(1L, lround(0.75 * r)), b = MAX(a + 1, lround(1.4 * r)), c = MAX(b + 1, lround(2.2 * r));
	double centre = box_mean(t, x - a, y - a, x + a, y + a);
	double sides[4] = {
		box_mean(t, x - c, y - c, x + c, y - b), box_mean(t, x - c, y + b, x + c, y + c),
		box_mean(t, x - c, y - b, x - b, y + b), box_mean(t, x + b, y - b, x + c, y + b),
	};
	double ring = MIN(MIN(sides[0], sides[1]), MIN(sides[2], sides[3]));
	return ring > 0 ? 1 - centre / ring : 0;
}

static void add_candidate(candidate_t *c, size_t *n, candidate_t k)
{
	/* thin: of two candidates within each other's reach keep the stronger */
	for (size_t i = 0; i < *n; i++)
		if (hypot(c[i].u - k.u, c[i].v - k.v) < 1.5 * MAX(c[i].radius, k.radius)) {
			if (k.response > c[i].response)
				c[i] = k;
			return;
		}
	if (*n < MAX_CANDIDATES) {
		c[(*n)++] = k;
		return;
	}
	size_t weakest = 0;
	for (size_t i = 1; i < *n; i++)
		if (c[i].response < c[weakest].response)
			weakest = i;
	if (k.response > c[weakest].response)
		c[weakest] = k;
}

static void scan_scale(const sat_t *t, double r, candidate_t *c, size_t *n)
{
	const long stride = MAX(1L, lround(r / 3)), margin = lround(2.2 * r) + 1;
	const long nx = ((long)t->w - 2 * margin) / stride, ny = ((long)t->h - 2 * margin) / stride;
	if (nx < 3 || ny < 3)
		return;
	double *R = malloc((size_t)(nx * ny) * sizeof *R);
	if (!R)
		return;
	for (long j = 0; j < ny; j++)
		for (long i = 0; i < nx; i++)
			R[j * nx + i] = response(t, margin + i * stride, margin + j * stride, r);
	for (long j = 1; j + 1 < ny; j++)
		for (long i = 1; i + 1 < nx; i++) {
			double v = R[j * nx + i];
			bool peak = v >= MIN_RESPONSE;
			for (long dj = -1; peak && dj <= 1; dj++)
				for (long di = -1; peak && di <= 1; di++)
					if ((di || dj) && R[(j + dj) * nx + i + di] > v)
						peak = false;
			if (peak)
				add_candidate(c, n, (candidate_t){ (double)(margin + i * stride), (double)(margin + j * stride), r, v });
		}
	free(R);
}

static double photo_at(const raster_t *p, double u, double v)
{
	long i = lround(u - 0.5), j = lround(v - 0.5);
	if (i < 0 || j < 0 || (size_t)i >= p->width || (size_t)j >= p->height)
		return NAN;
	return raster_at(p, (size_t)i, (size_t)j);
}

/* A candidate's centre to within a pixel, not a scan stride: the
 * darkness-weighted centroid of the box it answered with (darkness
 * measured down from the box's brightest pixel), twice. */
static void centre_candidate(const raster_t *p, candidate_t *c)
{
	for (int pass = 0; pass < 2; pass++) {
		long h = lround(1.2 * c->radius), i0 = lround(c->u) - h, j0 = lround(c->v) - h;
		double top = 0, sw = 0, su = 0, sv = 0;
		for (long j = MAX(j0, 0L); j <= j0 + 2 * h && j < (long)p->height; j++)
			for (long i = MAX(i0, 0L); i <= i0 + 2 * h && i < (long)p->width; i++)
				top = MAX(top, raster_at(p, (size_t)i, (size_t)j));
		for (long j = MAX(j0, 0L); j <= j0 + 2 * h && j < (long)p->height; j++)
			for (long i = MAX(i0, 0L); i <= i0 + 2 * h && i < (long)p->width; i++) {
				double w = top - raster_at(p, (size_t)i, (size_t)j);
				sw += w;
				su += w * ((double)i + 0.5);
				sv += w * ((double)j + 0.5);
			}
		if (!(sw > 0))
			return;
		c->u = su / sw;
		c->v = sv / sw;
	}
}

/* Mean photo value at the plate points xy[0..n) under H; NAN if any
 * falls outside the photo. */
static double mean_at(const raster_t *photo, const homography_t *H, const double (*xy)[2], size_t n)
{
	double sum = 0, u, v;
	for (size_t i = 0; i < n; i++) {
		if (homography_apply(H, xy[i][0], xy[i][1], &u, &v) < 0 || !isfinite(photo_at(photo, u, v)))
			return NAN;
		sum += photo_at(photo, u, v);
	}
	return sum / (double)n;
}

/* How much darker the layout's pits are than its bare surface under H
 * (0 when nothing matches, towards 1 for black pits): the least such
 * contrast of the four fiducials (their pits against a ring of bare
 * surface around each) and of the pattern (its deepest cells against its
 * depth-0 cells), so that every part has to match. */
static double template_score(const calib_layout_t *l, const raster_t *photo, const homography_t *H)
{
	double score = 1, xy[19][2], ring[8][2];
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		size_t n = calib_fiducial_pits(l, f, xy);
		for (int k = 0; k < 8; k++) {
			double a = k * M_PI / 4, reach = 3.5 * l->pitch;
			ring[k][0] = l->fiducials[f].x + reach * cos(a);
			ring[k][1] = l->fiducials[f].y + reach * sin(a);
		}
		double dark = mean_at(photo, H, (const double(*)[2])xy, n), bright = mean_at(photo, H, (const double(*)[2])ring, 8);
		if (!(bright > 0) || !isfinite(dark))
			return 0;
		score = MIN(score, 1 - dark / bright);
	}
	/* the first and last row of cells: depth 0 and the deepest */
	const size_t N = l->pits_per_row;
	for (size_t i = 0; i < N; i++) {
		memcpy(xy[0], &l->pits[i].x, sizeof(double));
		xy[0][1] = l->pits[i].y;
		xy[1][0] = l->pits[l->n_pits - 1 - i].x;
		xy[1][1] = l->pits[l->n_pits - 1 - i].y;
		double bright = mean_at(photo, H, (const double(*)[2])xy, 1), dark = mean_at(photo, H, (const double(*)[2])xy + 1, 1);
		if (!(bright > 0) || !isfinite(dark))
			return 0;
		score = MIN(score, 1 - dark / bright);
	}
	return score;
}

/* The four in plate order: `big` first, then counter-clockwise as seen
 * (decreasing angle in the photo, whose v axis points down). False if
 * they do not form a convex quadrilateral. */
static bool order_corners(const candidate_t *big, const candidate_t *s[3], double out[CALIB_FIDUCIALS][2])
{
	const candidate_t *q[4] = { big, s[0], s[1], s[2] };
	double cu = 0, cv = 0, ang[4];
	for (int i = 0; i < 4; i++) {
		cu += q[i]->u / 4;
		cv += q[i]->v / 4;
	}
	for (int i = 0; i < 4; i++)
		ang[i] = atan2(q[i]->v - cv, q[i]->u - cu);
	for (int i = 1; i < 4; i++) /* sort 1..3 by how far clockwise-in-pixels from big */
		for (int j = i + 1; j < 4; j++) {
			double di = fmod(ang[0] - ang[i] + 4 * M_PI, 2 * M_PI), dj = fmod(ang[0] - ang[j] + 4 * M_PI, 2 * M_PI);
			if (dj < di) {
				const candidate_t *t = q[i];
				q[i] = q[j];
				q[j] = t;
				double ta = ang[i];
				ang[i] = ang[j];
				ang[j] = ta;
			}
		}
	for (int i = 0; i < 4; i++) {
		const candidate_t *a = q[i], *b = q[(i + 1) % 4], *c = q[(i + 2) % 4];
		double cross = (b->u - a->u) * (c->v - b->v) - (b->v - a->v) * (c->u - b->u);
		if (!(cross < 0))
			return false;
		out[i][0] = q[i]->u;
		out[i][1] = q[i]->v;
	}
	return true;
}

int calib_locate_fiducials(const calib_layout_t *l, const raster_t *photo, double corners[CALIB_FIDUCIALS][2],
			   char *err, size_t errsz)
{
	const size_t w = photo->width, h = photo->height;
	sat_t t = { w, h, calloc((w + 1) * (h + 1), sizeof(double)) };
	if (!t.s)
		return -ENOMEM;
	for (size_t j = 0; j < h; j++) {
		double row = 0;
		for (size_t i = 0; i < w; i++) {
			row += raster_at(photo, i, j);
			t.s[(j + 1) * (w + 1) + i + 1] = t.s[j * (w + 1) + i + 1] + row;
		}
	}
	/* the rosettes' possible sizes: the fiducials' span between a quarter
	 * of the photo's short side and its diagonal */
	const double span_min = MIN(l->fiducials[2].x - l->fiducials[0].x, l->fiducials[2].y - l->fiducials[0].y);
	const double span_max = MAX(l->fiducials[2].x - l->fiducials[0].x, l->fiducials[2].y - l->fiducials[0].y);
	const double reach_mm = l->pitch + l->diameter / 2;
	const double r_lo = MAX(2.0, 0.25 * (double)MIN(w, h) / span_max * reach_mm);
	const double r_hi = hypot((double)w, (double)h) / span_min * reach_mm * 2.0;
	candidate_t cand[MAX_CANDIDATES];
	size_t n = 0;
	for (double r = r_lo; r <= r_hi && r <= (double)MIN(w, h) / 6; r *= SCALE_STEP)
		scan_scale(&t, r, cand, &n);
	free(t.s);
	for (size_t i = 0; i < n; i++)
		centre_candidate(photo, &cand[i]);

	double best = MIN_TEMPLATE_SCORE, plate[CALIB_FIDUCIALS][2];
	bool found = false;
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++) {
		plate[f][0] = l->fiducials[f].x;
		plate[f][1] = l->fiducials[f].y;
	}
	for (size_t b = 0; b < n; b++)
		for (size_t i = 0; i < n; i++)
			for (size_t j = i + 1; j < n; j++)
				for (size_t k = j + 1; k < n; k++) {
					if (i == b || j == b || k == b)
						continue;
					const candidate_t *s[3] = { &cand[i], &cand[j], &cand[k] };
					double lo = MIN(MIN(s[0]->radius, s[1]->radius), s[2]->radius);
					double hi = MAX(MAX(s[0]->radius, s[1]->radius), s[2]->radius);
					if (hi > 1.6 * lo || cand[b].radius < 1.15 * hi || cand[b].radius > 3.5 * lo)
						continue;
					double q[CALIB_FIDUCIALS][2];
					homography_t H;
					if (!order_corners(&cand[b], s, q) ||
					    homography_fit((const double(*)[2])plate, (const double(*)[2])q, CALIB_FIDUCIALS, &H) < 0)
						continue;
					double score = template_score(l, photo, &H);
					if (score > best) {
						best = score;
						memcpy(corners, q, sizeof q);
						found = true;
					}
				}
	if (!found) {
		if (err && errsz)
			snprintf(err, errsz, "the pattern's fiducials were not found in the photo (%zu candidate marks, none "
				 "forming the layout's four corners): is the whole plate in the photo, evenly lit, and this "
				 "its layout? Otherwise give --corners x1,y1,...,x4,y4", n);
		return -ENOENT;
	}
	return 0;
}
