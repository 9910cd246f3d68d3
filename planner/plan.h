/*
 * plan.h — a plan: the pits of one plate, and everything needed to drill
 * them. It is what `pitmill plan` writes (PLAN.json), what `pitmill order`,
 * `gcode`, `estimate` and `stl` read, and what the daemon keeps in a job's
 * spool directory. Every stage of the data path passes this one struct.
 *
 * Coordinates are millimetres with the origin at the plate's lower-left
 * corner, x to the right and y up (the image's top row lies at y = height).
 * Depths are millimetres below the surface. `pits` is in drilling order once
 * an order exists (`order` names how it was made).
 */
#ifndef PITMILL_PLANNER_PLAN_H
#define PITMILL_PLANNER_PLAN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define PLAN_VERSION 1

typedef struct pit {
	double x, y;     /* centre, mm */
	double depth;    /* mm below the surface, 0 <= depth <= max_depth */
	double weight;   /* power weight w of the distance |x - p|^2 - w, mm^2 */
	double area;     /* area of the pit's power cell, mm^2 */
	double albedo;   /* the albedo the pit was chosen to show */
} pit_t;

typedef struct plan {
	int version;
	double width, height, margin;      /* plate, mm */
	double diameter, wall;             /* pit diameter and minimum wall between pits, mm */

	char material[64];                 /* material name */
	size_t n_table;                    /* the material's albedo(depth) table as used */
	double *table_depth, *table_albedo;
	double cell_area;                  /* mm^2 of the calibration cell the table was measured on */
	double max_depth;                  /* the material's maximum pit depth, mm */
	double plunge_feed;                /* the material's plunge feed, mm/min (0: not given) */
	double spindle_rpm;                /* the material's spindle speed, rpm (0: not given) */

	char method[16];                   /* placement: "hex", "paper", "ccpd" */
	double lambda;
	uint64_t seed;
	char order[16];                    /* "none", "serpentine", "tsp" */

	size_t n_pits;
	pit_t *pits;

	char *metrics_json;                /* a JSON object (text) of planner/toolpath metrics, or NULL */
} plan_t;

void plan_init(plan_t *plan);
void plan_free(plan_t *plan);
static inline void plan_freep(plan_t *plan) { plan_free(plan); }
#define _cleanup_plan_ __attribute__((cleanup(plan_freep)))

/* Deep copy. */
int plan_copy(plan_t *dst, const plan_t *src);
/* Replaces the material table (copies the arrays). */
int plan_set_table(plan_t *plan, const double *depth, const double *albedo, size_t n);

/* JSON text <-> plan. Parsing checks every field's type and range; on error it
 * returns -EINVAL (or -ENOMEM) and writes a message naming the field into err. */
int plan_from_json(plan_t *plan, const char *text, size_t len, char *err, size_t errsz);
int plan_to_json(const plan_t *plan, char **ret_text);
/* Files. Saving is atomic (common/fileio.h). */
int plan_load(plan_t *plan, const char *path, char *err, size_t errsz);
int plan_save(const plan_t *plan, const char *path);

/* The manufacturability invariant: every pit inside the plate minus its
 * margin (the whole pit disc, not only its centre), 0 <= depth <= max_depth,
 * and no two centres closer than diameter + wall. O(n) with a grid. Returns
 * 0, or -EDOM with the first violation described in err. */
int plan_check_manufacturable(const plan_t *plan, char *err, size_t errsz);

#endif
