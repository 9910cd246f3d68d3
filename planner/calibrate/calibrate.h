/*
 * calibrate.h — from a drilled pattern to a material table (paper §4.1).
 *
 * Every material answers pits differently, so pitmill measures it. The
 * operator drills a calibration pattern, photographs it from above under
 * uniform light beside a reference of known albedo, and pitmill turns the
 * photo into the albedo(depth) table (planner/material.h) the planner
 * inverts. docs/calibration.md is the procedure and the maths.
 *
 * The pattern. Pits lie on a hexagonal lattice of pitch P, in rows along x:
 * K rows per depth, the depths in ascending order from y = 0 up, N pits a
 * row. Every pit's Voronoi cell is then a regular hexagon of area
 * (sqrt 3 / 2) P^2 — the calibration cell the material records — and it
 * contains its own pit and nothing else, at every pit, including those on
 * the array's edge (their cells reach into bare surface, as an interior
 * cell's would). Outside the array, one at each corner, are four fiducials:
 * rosettes of pits at the deepest depth, a centre pit and one ring (seven
 * pits) — except fiducial 0, at the plate's lower-left, which has two rings
 * (nineteen) so that a photo's orientation can be told. Around everything
 * lies bare, unpitted surface, which the measurement uses to see the light.
 *
 * The layout (layout.json, `calib_layout_save`) records the plate, the pit,
 * every pit's centre and depth, the fiducials and their pits, so that the
 * photo can be read without the program that drilled it.
 */
#ifndef PITMILL_PLANNER_CALIBRATE_H
#define PITMILL_PLANNER_CALIBRATE_H

#include "planner/calibrate/homography.h"
#include "planner/material.h"
#include "planner/plan.h"
#include "planner/image/raster.h"

#include <stdbool.h>
#include <stddef.h>

#define CALIB_LAYOUT_VERSION 1
#define CALIB_MAX_DEPTHS MATERIAL_MAX_SAMPLES
#define CALIB_FIDUCIALS 4

typedef struct calib_pattern_options {
	char material[64];
	size_t n_depths;
	double depths[CALIB_MAX_DEPTHS];  /* ascending, depths[0] = 0 */
	size_t rows_per_depth;            /* K */
	size_t pits_per_row;              /* N */
	double diameter, pitch;           /* mm; pitch > diameter */
	double plunge_feed, spindle_rpm;  /* recorded for the material file */
} calib_pattern_options_t;

/* Defaults: K = 3, N = 12, 0.8 mm pits at 1.0 mm pitch, 150 mm/min, 12000 rpm. */
void calib_pattern_options_init(calib_pattern_options_t *o);

typedef struct calib_pit {
	double x, y;      /* centre on the plate, mm */
	size_t depth_index;
} calib_pit_t;

typedef struct calib_fiducial {
	double x, y;      /* centre on the plate, mm */
	unsigned rings;   /* 1 or 2 */
} calib_fiducial_t;

typedef struct calib_layout {
	char material[64];
	double width, height, margin;     /* plate and its clamping margin, mm */
	double diameter, pitch;           /* mm */
	double plunge_feed, spindle_rpm;
	size_t rows_per_depth, pits_per_row;
	size_t n_depths;
	double depths[CALIB_MAX_DEPTHS];
	size_t n_pits;
	calib_pit_t *pits;                /* the pattern, row by row, depth ascending */
	calib_fiducial_t fiducials[CALIB_FIDUCIALS]; /* lower-left, lower-right, upper-right, upper-left */
} calib_layout_t;

void calib_layout_free(calib_layout_t *l);
static inline void calib_layout_freep(calib_layout_t *l) { calib_layout_free(l); }
#define _cleanup_calib_layout_ __attribute__((cleanup(calib_layout_freep)))

/* The calibration cell: the hexagon's area, (sqrt 3 / 2) P^2. */
double calib_cell_area(const calib_layout_t *l);
/* The pits of fiducial f, centres into `xy` (at most 19); returns the count. */
size_t calib_fiducial_pits(const calib_layout_t *l, size_t f, double xy[][2]);

/* Lays the pattern out. -EINVAL with a message naming the option at fault. */
int calib_layout_make(const calib_pattern_options_t *o, calib_layout_t *ret, char *err, size_t errsz);
/* The pattern as a plan (its drilled pits row by row, then the fiducials),
 * ready for the G-code generator; it passes plan_check_manufacturable(). */
int calib_layout_plan(const calib_layout_t *l, plan_t *ret);

/* layout.json. Loading checks every field and the geometry it describes. */
int calib_layout_save(const calib_layout_t *l, const char *path, char *err, size_t errsz);
int calib_layout_load(calib_layout_t *l, const char *path, char *err, size_t errsz);
int calib_layout_from_json(calib_layout_t *l, const char *text, size_t len, const char *origin, char *err,
			   size_t errsz);

/* The sheet: a picture of the layout to print and keep with the sample —
 * plate outline and margin, pits shaded by depth (the undrilled depth-0
 * cells as rings), the fiducials black, each depth group labelled in mm
 * on the left. */
int calib_write_sheet(const calib_layout_t *l, const char *path, char *err, size_t errsz);

/* ---------------------------------------------------------------- measurement */

typedef enum calib_vignette { CALIB_VIGNETTE_RADIAL, CALIB_VIGNETTE_NONE } calib_vignette_t;

typedef struct calib_measure_options {
	bool auto_locate;                     /* find the fiducials in the photo */
	double corners[CALIB_FIDUCIALS][2];   /* else: the fiducials' centres in photo pixels */
	double reference[4];                  /* x, y, w, h of the reference patch, photo pixels */
	double reference_albedo;              /* its known albedo, (0, 1] */
	calib_vignette_t vignette;
	const raster_t *clipped;              /* per photo pixel, the fraction clipped in any colour
					       * channel (image_load_luminance_clipped); NULL: luminance only */
} calib_measure_options_t;

#define CALIB_SPRITE_PIXELS 32

typedef struct calib_result {
	size_t n_depths;
	double depth[CALIB_MAX_DEPTHS];
	double mean[CALIB_MAX_DEPTHS];     /* measured albedo, averaged over the depth's cells */
	double stddev[CALIB_MAX_DEPTHS];   /* spread of the cells' albedo */
	double fit[CALIB_MAX_DEPTHS];      /* monotone non-increasing fit (PAV) */
	size_t n_cells;
	double *cell_albedo;               /* per pattern pit (layout order) */
	double *cell_depth;                /* and its depth */
	double usable_depth;               /* shallowest depth reaching the fit's minimum */
	homography_t plate_to_photo;
	double residual_mm;                /* RMS of the pit positions against the homography */
	double vignette[2];                /* k1, k2: light falls as 1 + k1 r^2 + k2 r^4 */
	double reference_level;            /* the reference patch's mean (vignette-corrected) */
	raster_t sprites[CALIB_MAX_DEPTHS]; /* one cell at each depth, in albedo */
} calib_result_t;

void calib_result_free(calib_result_t *r);
static inline void calib_result_freep(calib_result_t *r) { calib_result_free(r); }
#define _cleanup_calib_result_ __attribute__((cleanup(calib_result_freep)))

/* Measures `photo` (linear luminance, pixel units as image_load_luminance
 * returns it). It accepts only a photo that proves the pattern, and refuses
 * the rest with the first test failed (docs/calibration.md lists them):
 * -EINVAL (an option that cannot apply to this photo: corners crossed, in
 * the wrong order or not starting at the large fiducial), -ENOENT
 * (fiducials not found), -EDOM (degenerate homography, the plate too few
 * pixels a millimetre, pattern outside the photo or not where the layout
 * says, pits no darker than their surround, no fall with depth), -ERANGE
 * (bare surface or reference clipped in any channel, reference dark,
 * uneven or darker than its albedo allows); each with a message. */
int calib_measure(const calib_layout_t *l, const raster_t *photo, const calib_measure_options_t *o,
		  calib_result_t *ret, char *err, size_t errsz);

/* Pool-adjacent-violators: replaces y[0..n) by its weighted least-squares
 * non-increasing fit (w may be NULL for equal weights). */
void calib_pav_decreasing(double *y, const double *w, size_t n);

/* Finds the four fiducials' centres (photo pixels) in `photo`. -ENOENT. */
int calib_locate_fiducials(const calib_layout_t *l, const raster_t *photo, double corners[CALIB_FIDUCIALS][2],
			   char *err, size_t errsz);

/* Writes NAME.material at `path` (and its sprites beside it, as
 * PATH-without-.material.sprite-I.png), then reads it back with
 * material_load() into `written` (may be NULL) to prove the planner can. */
int calib_write_material(const calib_layout_t *l, const calib_result_t *r, const char *name, const char *path,
			 material_t *written, char *err, size_t errsz);

/* The plot: every cell's albedo (grey), per-depth means with their spread
 * (red), the fit (blue) and the usable range (green band), like Fig. 2. */
int calib_write_plot(const calib_result_t *r, const char *path, char *err, size_t errsz);

#endif
