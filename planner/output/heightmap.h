/*
 * heightmap.h — the plate's real surface, probed on a grid.
 *
 * A wooden plate is rarely flat to 0.1 mm, and at shallow depths wood's
 * albedo falls about 0.36 per mm: a 0.1 mm error in where the surface is
 * makes a 0.036 albedo error, more than the whole depth fit gains. And
 * without knowing the surface, every hop must clear the worst case, so the
 * tool feeds through a 0.5 mm gap before each pit and retracts as far after
 * it, a third of the job's time each. With the surface probed (G38.2 on a
 * grid, as PCB auto-levelling does), each pit is measured from the surface
 * under it and the tool hops a small clearance over the surface it really
 * crosses.
 *
 * The map is a regular grid of surface heights in plate coordinates (z = 0
 * is the nominal surface the program's work offset was zeroed on, +z up),
 * interpolated bilinearly inside the grid. A bilinear patch never rises
 * above the highest of its four corners, which is what makes
 * heightmap_max_over() a true bound for a hop: "no XY move below the
 * clearance" is kept over the surface as measured, not as hoped.
 *
 * File form (JSON, written by pitmill and read back checked):
 *   { "version": 1, "origin": [x0, y0], "step": [dx, dy], "size": [nx, ny],
 *     "z": [nx*ny heights, row by row from y0, mm] }
 */
#ifndef PITMILL_PLANNER_HEIGHTMAP_H
#define PITMILL_PLANNER_HEIGHTMAP_H

#include <stddef.h>

#define HEIGHTMAP_MAX_NODES 100000
/* The surface may lie this far from the nominal z = 0 and no farther: a map
 * that says more was probed on something else (the table, a clamp). */
#define HEIGHTMAP_MAX_DEVIATION 5.0

typedef struct heightmap {
	double origin[2];  /* plate mm of node (0, 0) */
	double step[2];    /* mm between nodes */
	size_t nx, ny;     /* nodes; each >= 2 */
	double *z;         /* nx * ny, z[j * nx + i] at origin + (i, j) * step */
} heightmap_t;

void heightmap_free(heightmap_t *h);
static inline void heightmap_freep(heightmap_t *h) { heightmap_free(h); }
#define _cleanup_heightmap_ __attribute__((cleanup(heightmap_freep)))

/* An nx x ny grid over [x0, x1] x [y0, y1], every height 0. */
int heightmap_init_grid(heightmap_t *h, double x0, double y0, double x1, double y1, size_t nx, size_t ny);

/* Is (x, y) inside the grid? */
int heightmap_covers(const heightmap_t *h, double x, double y);
/* The surface at (x, y), which must be covered. */
double heightmap_at(const heightmap_t *h, double x, double y);
/* An upper bound of the surface over the box spanned by (ax, ay) and
 * (bx, by): the highest node of every cell the box touches. */
double heightmap_max_over(const heightmap_t *h, double ax, double ay, double bx, double by);
/* The highest and lowest node. */
double heightmap_max(const heightmap_t *h);
double heightmap_min(const heightmap_t *h);

/* JSON text and files; errors name the file and member. */
int heightmap_parse(heightmap_t *h, const char *text, size_t len, const char *origin, char *err, size_t errsz);
int heightmap_load(heightmap_t *h, const char *path, char *err, size_t errsz);
int heightmap_save(const heightmap_t *h, const char *path);

#endif
