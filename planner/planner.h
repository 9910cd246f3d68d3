/*
 * planner.h — the whole planning pipeline, image to plan_t, as one call.
 *
 * `pitmill plan` and the daemon's planner child both call planner_run();
 * `pitmill compare` uses the three stages it is made of, so that one
 * prepared target (decoded, tone-mapped, error-mapped) serves several
 * placements and each placement both depth methods:
 *
 *   planner_prepare  image -> linear luminance -> tone map into the albedo
 *                    range of the plan's cells -> fit onto the plate ->
 *                    error map E
 *   planner_place    E -> pits and power cells (planner/placement.h)
 *   planner_finish   cells -> albedos (cell-mean or fit) -> depths -> a
 *                    filled, manufacturability-checked plan_t with metrics,
 *                    and the preview / pit-map PNGs if asked for
 *
 * No globals, no stdout, no exit(): progress goes to the callback, errors
 * into err.
 */
#ifndef PITMILL_PLANNER_PLANNER_H
#define PITMILL_PLANNER_PLANNER_H

#include "planner/depth/depth.h"
#include "planner/image/fit.h"
#include "planner/image/image.h"
#include "planner/material.h"
#include "planner/depth/metrics.h"
#include "planner/place/placement.h"
#include "planner/plan.h"
#include "planner/image/tone.h"

typedef struct planner_options {
	const char *material;      /* a name (material search path) or a path; default "wood" */
	double width, height;      /* plate, mm; default 130 x 130 */
	double margin;             /* mm; default 5 */
	double diameter;           /* pit diameter, mm; 0: the material's */
	double wall;               /* minimum wall between pits, mm; default 0.2 */
	size_t n_pits;             /* 0: from pitch */
	double pitch;              /* hex pitch, mm, when n_pits is 0; 0 too: 1.25 (diameter + wall) */
	fit_mode_t fit;            /* default contain */
	place_method_t method;     /* default ccpd */
	double lambda;             /* default 4 */
	unsigned iterations;       /* Lloyd steps; 0: the method's default */
	uint64_t seed;             /* default 1 */
	tone_operator_t tone;      /* default local */
	depth_method_t depth;      /* default fit */
	double view_sigma;         /* the eye, in pitches; default 0.5 */
	bool pattern_metrics;      /* also measure pattern_visibility (metrics.h; `compare` does) */
	uint64_t max_pixels;       /* image cap (width x height x channels); 0: IMAGE_DEFAULT_MAX_PIXELS */
	const char *max_pixels_hint; /* how the user raises it, for the refusal ("--max-pixels N"); NULL: none */
	const char *preview_path;  /* PNG of the simulated plate, or NULL */
	const char *pitmap_path;   /* PNG of the pits shaded by depth, or NULL */
} planner_options_t;

void planner_options_init(planner_options_t *o);

/* Progress: `stage` is "load", "tone", "errmap", "place", "depth",
 * "metrics" or "preview"; during "place" step/total count Lloyd steps and
 * capacity_error is the current max |A_i N / A - 1|, elsewhere it is 0. */
typedef struct planner_progress {
	void (*fn)(void *ud, const char *stage, unsigned step, unsigned total, double capacity_error);
	void *ud;
} planner_progress_t;

/* What planner_prepare() makes and the later stages read. */
typedef struct planner_target {
	material_t material;
	depth_cell_model_t model;
	double diameter;            /* as drilled */
	double x0, y0, x1, y1;      /* the working rectangle (plate minus margin), mm */
	size_t n_nominal;           /* the pit count planned for (placement may differ slightly) */
	double cell_area, pitch;    /* nominal: working area / n, and its square root */
	double albedo_lo, albedo_hi;/* the range the target was tone-mapped into */
	image_info_t image;
	raster_t target;            /* tone-mapped, over the working rectangle */
	raster_t errmap;            /* E over the same raster */
	double error_scale;         /* errmap_scale(): λ's unit of E; 0 for a flat image */
	double range_used;          /* tone_range_used() of the tone-mapped image, before the plate fit pads it */
} planner_target_t;

void planner_target_free(planner_target_t *t);

int planner_prepare(const planner_options_t *opt, const image_source_t *src, const planner_progress_t *progress,
		    planner_target_t *t, char *err, size_t errsz);
int planner_place(const planner_options_t *opt, const planner_target_t *t, const planner_progress_t *progress,
		  place_result_t *placed, char *err, size_t errsz);
/* Fills `out` (plan_init'ed here) with `depth` albedos and depths for the
 * placed pits; metrics into *m (may be NULL) and out->metrics_json. Writes
 * opt->preview_path / opt->pitmap_path when set. */
int planner_finish(const planner_options_t *opt, const planner_target_t *t, const place_result_t *placed,
		   depth_method_t depth, const planner_progress_t *progress, plan_t *out, metrics_t *m, char *err,
		   size_t errsz);

/* prepare + place + finish with opt->depth. */
int planner_run(const planner_options_t *opt, const image_source_t *src, const planner_progress_t *progress,
		plan_t *out, char *err, size_t errsz);

#endif
