/*
 * material.h — a material: how dark a pit of a given depth makes its cell,
 * and how to cut it.
 *
 * Measured once per material on a calibration pattern (pits of known
 * depths, each in a cell of known area `cell_area`): albedo(depth) at
 * sampled depths, monotone non-increasing, interpolated linearly between
 * samples. Also the pit diameter it was measured with, the deepest pit the
 * material allows, the plunge feed and spindle speed, and optional sprites
 * (small images of one calibration cell at a sampled depth) for previews.
 * The file format is docs/material-format.md; etc/materials/ ships wood and
 * polymer, marked `estimated = true` until someone calibrates them.
 */
#ifndef PITMILL_PLANNER_MATERIAL_H
#define PITMILL_PLANNER_MATERIAL_H

#include <stdbool.h>
#include <stddef.h>

#define MATERIAL_MAX_SAMPLES 64
#define MATERIAL_MAX_SPRITES 16
/* Albedos closer than this are the same to a material: its table gives them
 * to 3-5 decimals (a measurement writes 5), and the image they come from is
 * single-precision, so a wish within it of the table's end is at the end,
 * not beyond it (a pure-black cell is not "clamped"). */
#define MATERIAL_ALBEDO_TOLERANCE 1e-4

/* The ranges the format allows. A plan's material block copies these
 * figures, so plan.c holds it to the same ranges. A spindle speed is 0
 * (none known: the G-code asks for one) or at least 1 rpm, the least a
 * controller can be told (`M3 S1`). */
#define MATERIAL_CELL_AREA_MIN 1e-4
#define MATERIAL_CELL_AREA_MAX 1e4
#define MATERIAL_DIAMETER_MIN 1e-3
#define MATERIAL_DIAMETER_MAX 100
#define MATERIAL_DEPTH_MIN 1e-3
#define MATERIAL_DEPTH_MAX 100
#define MATERIAL_FEED_MIN 1e-3
#define MATERIAL_FEED_MAX 1e5
#define MATERIAL_RPM_MIN 1
#define MATERIAL_RPM_MAX 1e6

struct plan;

typedef struct material {
	char name[64];
	char path[1024];            /* the file it was read from ("" when parsed from text) */
	bool estimated;             /* true until measured */
	double cell_area;           /* mm^2 of the calibration cell */
	double pit_diameter;        /* mm, the pit the table was measured with */
	double max_depth;           /* mm, never drill deeper */
	double plunge_feed;         /* mm/min */
	double spindle_rpm;         /* rev/min */
	size_t n_samples;           /* albedo(depth) samples, depth increasing, depth[0] = 0 */
	double depth[MATERIAL_MAX_SAMPLES], albedo[MATERIAL_MAX_SAMPLES];
	size_t n_sprites;           /* sprite images, absolute paths, by depth */
	double sprite_depth[MATERIAL_MAX_SPRITES];
	char sprite_path[MATERIAL_MAX_SPRITES][1024];
} material_t;

/* Parses material text; `filename` is used in messages ("FILE:LINE: key:
 * what is wrong") and to resolve relative sprite paths. -EINVAL on error. */
int material_parse(material_t *m, const char *text, size_t len, const char *filename, char *err, size_t errsz);
int material_load(material_t *m, const char *path, char *err, size_t errsz);
/* By path (contains '/' or ends in ".material") or by name in the search
 * path: each directory of $PITMILL_MATERIALS (colon-separated), then
 * etc/materials next to the running program's source tree (../etc/materials
 * from the binary's directory), then PITMILL_DATADIR/materials. */
int material_find(material_t *m, const char *name_or_path, char *err, size_t errsz);

/* A plan names its material and carries copies of its figures, which a
 * hand-edited plan may have changed. When that material is found by name
 * (material_find), the plan may claim no deeper max_depth and no faster
 * plunge feed than the file allows: -EDOM with both figures and the file in
 * err. A material not found by that name is no error (0): the plan's own
 * figures, held to the format's ranges by plan.c, are then all there is. A
 * material that is found but cannot be read is an error. */
int material_check_plan(const struct plan *plan, char *err, size_t errsz);

/* albedo(depth) at the calibration cell, linear between samples (clamped
 * to the table's ends). */
double material_albedo_at(const material_t *m, double depth);
/* The shallowest depth whose albedo is `albedo`, for the calibration cell;
 * clamps to [0, max_depth] and sets *clamped when it had to. */
double material_depth_for(const material_t *m, double albedo, bool *clamped);

#endif
