/*
 * calib_synth.h — synthetic photographs of a calibration pattern, for the
 * calibration tests and benchmark.
 *
 * The pattern's plan is rendered by the simulator (planner/simulate.h:
 * each pit a disc whose cell averages to the truth's albedo at its depth)
 * and seen by a camera: a homography with rotation and perspective, lens
 * falloff (cos^4 of the field angle), a dark table around the plate, a
 * reference patch beside it, noise in the encoded values and 8-bit sRGB
 * quantisation, written as a PNG that is decoded like any photo.
 *
 * The bad photos a measurement must refuse are the same camera with one
 * thing wrong: the plate replaced by random noise (the fiducials kept) or
 * by large blotches (`scene`), a colour cast that clips one or two channels (`tint`), or a
 * rectangle of dark cloth laid over part of the photo (`cover`).
 */
#ifndef PITMILL_TESTS_CALIB_SYNTH_H
#define PITMILL_TESTS_CALIB_SYNTH_H

#include "common/macro.h"
#include "planner/calibrate/calibrate.h"
#include "planner/image/image.h"
#include "planner/depth/simulate.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* A smooth curve of the paper's Fig. 2 shape (wood-like: 0.50 down to 0.24). */
static inline double synth_truth_smooth(double d)
{
	return 0.24 + 0.26 * exp(-d / 0.6);
}

/* A pattern of depths 0, 0.25, ... (n_depths of them), K rows of N pits. */
static inline int synth_layout(calib_layout_t *l, size_t n_depths, size_t rows_per_depth, size_t pits_per_row)
{
	calib_pattern_options_t o;
	calib_pattern_options_init(&o);
	snprintf(o.material, sizeof o.material, "synthetic");
	o.n_depths = n_depths;
	for (size_t i = 0; i < o.n_depths; i++)
		o.depths[i] = 0.25 * (double)i;
	o.rows_per_depth = rows_per_depth;
	o.pits_per_row = pits_per_row;
	char err[256];
	return calib_layout_make(&o, l, err, sizeof err);
}

/* RMS distance of a measured curve's fit from the truth, over its depths. */
static inline double synth_curve_rms(const calib_result_t *r, double (*truth)(double))
{
	double ss = 0;
	for (size_t d = 0; d < r->n_depths; d++)
		ss += (r->fit[d] - truth(r->depth[d])) * (r->fit[d] - truth(r->depth[d]));
	return sqrt(ss / (double)r->n_depths);
}

typedef struct synth_camera {
	size_t width, height;
	double px_per_mm, rotation_deg, perspective, offset[2];
	double falloff;          /* tan of the half field angle at the corners; 0: no vignetting */
	double gain;             /* exposure: linear value = gain x albedo x falloff */
	double noise;            /* standard deviation, in encoded (sRGB) units */
	double reference[4];     /* x, y, w, h pixels */
	double reference_albedo;
	uint64_t seed;
	enum { SYNTH_PATTERN, SYNTH_NOISE, SYNTH_BLOBS } scene;  /* what lies on the plate */
	double tint[3];          /* per-channel gain of an RGB photo; all 0: a grey photo */
	double cover[4];         /* x, y, w, h pixels of a cloth over everything; w = 0: none */
	double cover_albedo;
} synth_camera_t;

static inline void synth_camera_init(synth_camera_t *c)
{
	*c = (synth_camera_t){ .width = 460, .height = 520, .px_per_mm = 10, .rotation_deg = 2.5, .perspective = 0.0015,
			 .offset = { 40, 470 }, .falloff = 0.35, .gain = 1.0, .noise = 0.01,
			 .reference = { 395, 200, 45, 45 }, .reference_albedo = 0.8, .seed = 7 };
}

static inline homography_t synth_camera_homography(const synth_camera_t *c)
{
	double a = c->rotation_deg * M_PI / 180, s = c->px_per_mm;
	/* u right, v down; plate y up, so its axis is flipped */
	homography_t H = { { s * cos(a), s * sin(a), c->offset[0], s * sin(a), -s * cos(a), c->offset[1],
			     c->perspective, c->perspective / 2, 1 } };
	return H;
}

#define SYNTH_BLOB_COUNT 40

/* Large soft blotches over the plate: albedo 0.4 +- about 0.15. */
static inline double synth_blobs_at(const double (*blob)[4], double x, double y)
{
	double a = 0.4;
	for (int b = 0; b < SYNTH_BLOB_COUNT; b++) {
		double dx = x - blob[b][0], dy = y - blob[b][1];
		a += blob[b][3] * exp(-(dx * dx + dy * dy) / (2 * blob[b][2] * blob[b][2]));
	}
	return CLAMP(a, 0.05, 0.6);
}

/* The noise scene keeps the four rosettes: the corners are real, only the
 * pattern between them is noise. */
static inline bool synth_near_fiducial(const calib_layout_t *l, double x, double y)
{
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		if (hypot(x - l->fiducials[f].x, y - l->fiducials[f].y) < 2.6 * l->pitch)
			return true;
	return false;
}

static inline double synth_gaussian(uint64_t *s)
{
	double u1 = ((double)((*s = *s * 6364136223846793005ull + 1442695040888963407ull) >> 11) + 1) * 0x1.0p-53;
	double u2 = (double)((*s = *s * 6364136223846793005ull + 1442695040888963407ull) >> 11) * 0x1.0p-53;
	return sqrt(-2 * log(u1)) * cos(2 * M_PI * u2);
}

/* Renders the layout's plate with albedo truth(depth) and photographs it. */
static inline int synth_photo(const calib_layout_t *l, double (*truth)(double), const synth_camera_t *c, const char *path,
			    double corners[CALIB_FIDUCIALS][2])
{
	_cleanup_plan_ plan_t plan;
	int r = calib_layout_plan(l, &plan);
	if (r < 0)
		return r;
	for (size_t i = 0; i < plan.n_pits; i++)
		plan.pits[i].albedo = truth(plan.pits[i].depth);
	material_t m = { .n_samples = 1 };
	m.albedo[0] = truth(0);
	_cleanup_raster_ raster_t plate = { 0 };
	char err[256];
	if ((r = simulate_preview(&plan, &m, MIN(l->diameter / 10, 0.5 / c->px_per_mm), &plate, err, sizeof err)) < 0)
		return r;
	homography_t H = synth_camera_homography(c), Hinv;
	if ((r = homography_invert(&H, &Hinv)) < 0)
		return r;
	for (size_t f = 0; f < CALIB_FIDUCIALS; f++)
		homography_apply(&H, l->fiducials[f].x, l->fiducials[f].y, &corners[f][0], &corners[f][1]);
	const bool rgb = c->tint[0] > 0 || c->tint[1] > 0 || c->tint[2] > 0;
	const size_t channels = rgb ? 3 : 1;
	_cleanup_free_ float *img = malloc(c->width * c->height * channels * sizeof *img);
	if (!img)
		return -ENOMEM;
	uint64_t seed = c->seed;
	double blob[SYNTH_BLOB_COUNT][4];
	uint64_t blob_seed = c->seed ^ 0xb10b;
	for (int b = 0; b < SYNTH_BLOB_COUNT; b++) {
		double g[4] = { fabs(synth_gaussian(&blob_seed)), fabs(synth_gaussian(&blob_seed)), synth_gaussian(&blob_seed),
				synth_gaussian(&blob_seed) };
		blob[b][0] = fmod(g[0] * 37.1, l->width);
		blob[b][1] = fmod(g[1] * 41.3, l->height);
		blob[b][2] = 2 + 2 * fabs(g[2]);
		blob[b][3] = 0.12 * g[3];
	}
	const double half_diag = hypot((double)c->width, (double)c->height) / 2;
	for (size_t j = 0; j < c->height; j++)
		for (size_t i = 0; i < c->width; i++) {
			double sum = 0;
			for (int q = 0; q < 9; q++) { /* 3 x 3 samples a pixel */
				double u = (double)i + (q % 3 + 0.5) / 3, v = (double)j + (q / 3 + 0.5) / 3, x, y;
				const double *R = c->reference, *C = c->cover;
				if (C[2] > 0 && u >= C[0] && u < C[0] + C[2] && v >= C[1] && v < C[1] + C[3])
					sum += c->cover_albedo;
				else if (u >= R[0] && u < R[0] + R[2] && v >= R[1] && v < R[1] + R[3])
					sum += c->reference_albedo;
				else if (homography_apply(&Hinv, u, v, &x, &y) == 0 && x >= 0 && y >= 0 && x <= l->width &&
					 y <= l->height)
					sum += c->scene == SYNTH_NOISE && !synth_near_fiducial(l, x, y)
						       ? 0.1 + 0.5 * (synth_gaussian(&seed) * 0.25 + 0.5)
					       : c->scene == SYNTH_BLOBS ? synth_blobs_at((const double(*)[4])blob, x, y)
									 : raster_sample(&plate, x, y);
				else
					sum += 0.06; /* the table */
			}
			double r_field = hypot((double)i + 0.5 - c->width / 2.0, (double)j + 0.5 - c->height / 2.0) / half_diag;
			double t = r_field * c->falloff, cos4 = 1 / ((1 + t * t) * (1 + t * t));
			for (size_t k = 0; k < channels; k++) {
				double linear = c->gain * (rgb ? c->tint[k] : 1) * cos4 * sum / 9;
				double encoded = linear_to_srgb(CLAMP(linear, 0.0, 1.0)) + c->noise * synth_gaussian(&seed);
				img[(j * c->width + i) * channels + k] = (float)srgb_to_linear(CLAMP(encoded, 0.0, 1.0));
			}
		}
	return image_write_png(path, img, c->width, c->height, channels, err, sizeof err);
}

#endif
