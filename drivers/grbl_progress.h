/*
 * grbl_progress.h — which program lines a GRBL controller has executed,
 * derived from acknowledgements and the planner fill in status reports.
 * The reasoning is in grbl_progress.c and docs/design.md ("Progress").
 */
#ifndef PITMILL_DRIVERS_GRBL_PROGRESS_H
#define PITMILL_DRIVERS_GRBL_PROGRESS_H

#include <stdbool.h>
#include <stddef.h>

/* Follows the modal state of a program as it is prepared, to tell which
 * lines certainly add a planner block. */
typedef struct gcode_tracker {
	double pos[3];           /* work coordinates, mm */
	bool known[3];
	double step_mm[3];       /* 1 / steps-per-mm: a smaller move may add no block */
	int motion;              /* 0, 1, 2, 3 (G0..G3), -1 for G80 / none */
	bool incremental;        /* G91 */
	double unit;             /* 1 (G21) or 25.4 (G20) */
} gcode_tracker_t;

void gcode_tracker_init(gcode_tracker_t *t, const double wpos[3], bool wpos_known, const double steps_per_mm[3]);
/* True if the compacted line certainly adds at least one planner block. */
bool gcode_tracker_adds_block(gcode_tracker_t *t, const char *compact);

#define PROGRESS_RING 64

/* Program indices of the acknowledged lines that added a planner block,
 * newest last (the last PROGRESS_RING of them). */
typedef struct block_ring {
	size_t index[PROGRESS_RING];
	size_t count;            /* total pushed */
} block_ring_t;

void block_ring_push(block_ring_t *r, size_t program_index);
/* Lines [0, result) are executed when `in_use` planner blocks are busy and
 * lines [0, acked) are acknowledged; returns `floor` if it cannot tell. */
size_t progress_executed(const block_ring_t *r, int in_use, size_t acked, size_t floor);

#endif
