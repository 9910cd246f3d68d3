/*
 * stl.h — the plate as a solid for 3D printing, the paper's second way of
 * making a pitted surface.
 *
 * The plate is a box of the plan's width and height and the given thickness;
 * every pit is a K-sided prism (a cylinder inscribed in the pit's circle) of
 * the pit's depth, open at the top. The top face is the plate minus the pit
 * openings, triangulated exactly (a Delaunay triangulation of the pit
 * polygons' corners and the plate's edge, in integer micrometres with exact
 * predicates, whose pit-polygon edges are all present because the wall keeps
 * them Delaunay). The mesh is closed and consistently oriented: every edge
 * belongs to exactly two triangles, traversed in opposite directions, with
 * normals pointing out of the solid.
 */
#ifndef PITMILL_PLANNER_STL_H
#define PITMILL_PLANNER_STL_H

#include "planner/plan.h"

#include <stddef.h>

typedef struct stl_mesh {
	float (*tri)[3][3];   /* triangles, counter-clockwise seen from outside */
	size_t n_tri;
	size_t n_holes;       /* pits cut (pits shallower than 1 µm are not) */
} stl_mesh_t;

#define STL_DEFAULT_SEGMENTS 24
#define STL_MAX_SEGMENTS 1024

/* Builds the mesh. -EDOM with a message if the plan is not manufacturable,
 * or thinner than its deepest pit; -EINVAL for bad parameters, among them
 * more segments than the pit's size allows on the 1 µm grid (74 for a
 * 0.8 mm pit; the message names the number). */
int stl_build(const plan_t *plan, double thickness, int segments, stl_mesh_t *ret, char *err, size_t errsz);
void stl_mesh_free(stl_mesh_t *m);
/* Binary STL: 80-byte header, count, 50 bytes per triangle. Atomic. */
int stl_write(const stl_mesh_t *m, const char *path);

#endif
