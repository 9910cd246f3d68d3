/*
 * material_path.h — where material files (NAME.material) are looked for.
 *
 * One search path for the planner, which loads a material by name, and for
 * pitmilld, which refuses a submit naming a material the planner could not
 * find (and lists those it could) before the job is queued: each directory
 * of $PITMILL_MATERIALS (colon-separated), then ../etc/materials beside the
 * running binary (a source tree's), then PITMILL_DATADIR/materials.
 */
#ifndef PITMILL_COMMON_MATERIAL_PATH_H
#define PITMILL_COMMON_MATERIAL_PATH_H

#include <stddef.h>

/* The search path, colon-separated, into buf. */
void material_search_path(char *buf, size_t size);

#endif
