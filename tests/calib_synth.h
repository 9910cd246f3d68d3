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
	_cleanup_free_ float *img = malloc(c->width * c->height * sizeof *img);
	if (!img)
		return -ENOMEM;
	uint64_t seed = c->seed;
	const double half_diag = hypot((double)c->width, (double)c->height) / 2;
	for (size_t j = 0; j < c->height; j++)
		for (size_t i = 0; i < c->width; i++) {
			double sum = 0;
			for (int q = 0; q < 9; q++) { /* 3 x 3 samples a pixel */
				double u = (double)i + (q % 3 + 0.5) / 3, v = (double)j + (q / 3 + 0.5) / 3, x, y;
				const double *R = c->reference;
				if (u >= R[0] && u < R[0] + R[2] && v >= R[1] && v < R[1] + R[3])
					sum += c->reference_albedo;
				else if (homography_apply(&Hinv, u, v, &x, &y) == 0 && x >= 0 && y >= 0 && x <= l->width &&
					 y <= l->height)
					sum += raster_sample(&plate, x, y);
				else
					sum += 0.06; /* the table */
			}
			double r_field = hypot((double)i + 0.5 - c->width / 2.0, (double)j + 0.5 - c->height / 2.0) / half_diag;
			double t = r_field * c->falloff, cos4 = 1 / ((1 + t * t) * (1 + t * t));
			double linear = c->gain * cos4 * sum / 9;
			double encoded = linear_to_srgb(CLAMP(linear, 0.0, 1.0)) + c->noise * synth_gaussian(&seed);
			img[j * c->width + i] = (float)srgb_to_linear(CLAMP(encoded, 0.0, 1.0));
		}
	return image_write_png(path, img, c->width, c->height, 1, err, sizeof err);
}

#endif
