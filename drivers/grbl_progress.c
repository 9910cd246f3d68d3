/*
 * grbl_progress.c — executed lines from what GRBL tells a streamer.
 *
 * GRBL answers `ok` when a line has been parsed and its motion put into the
 * planner, long before the tool gets there: with 15 planner blocks and short
 * pit moves, the `ok` for a plunge arrives seconds before the plunge. A job
 * journal that trusted `ok` would, after a power cut, skip pits that were
 * never drilled. What is known for certain:
 *
 *   - every motion line that GRBL acknowledged put (at least) one block into
 *     the planner, in program order;
 *   - a status report's Bf field gives the free planner blocks, so the
 *     blocks in use, b, are the planner size minus that; the block being
 *     executed counts as in use until it is finished;
 *   - replies arrive in the order GRBL produced them, so a status report
 *     describes the planner after every `ok` received before it.
 *
 * So when the planner holds b blocks, the last b acknowledged block-adding
 * lines are unfinished and every line before the oldest of them is done.
 * When b is 0, every acknowledged line is done (lines that do not plan a
 * block — M3, G4 — are acknowledged by GRBL only after it synchronised, i.e.
 * executed them).
 *
 * The error must only ever be pessimistic. A line counted as adding a block
 * that adds none (a zero-length move: GRBL drops a move shorter than one
 * step) would shift the window forward and claim an unfinished line done.
 * So the tracker below counts a line only when it *certainly* adds a block:
 * a G0–G3 with a target that differs from the known current position by more
 * than one step on some axis. Lines it is unsure about (unknown position
 * after G92/G10/G28/G53, sub-step moves) are left out; leaving out a real
 * block can only make the result smaller.
 */
#include "drivers/grbl_progress.h"
#include "drivers/gcode_line.h"

#include <math.h>

void gcode_tracker_init(gcode_tracker_t *t, const double wpos[3], bool wpos_known, const double steps_per_mm[3])
{
	*t = (gcode_tracker_t){ .motion = 0, .unit = 1 };
	for (int i = 0; i < 3; i++) {
		t->pos[i] = wpos_known ? wpos[i] : 0;
		t->known[i] = wpos_known;
		double spm = steps_per_mm && steps_per_mm[i] > 0 ? steps_per_mm[i] : 100;
		t->step_mm[i] = 1.0 / spm;
	}
}

static bool g_is(double v, double code) { return fabs(v - code) < 0.01; }

bool gcode_tracker_adds_block(gcode_tracker_t *t, const char *line)
{
	const char *p = line;
	char letter;
	double v, axis[3];
	bool has_axis[3] = { false, false, false }, any_axis = false;
	bool loses_position = false, machine_coords = false, non_motion_axis_use = false;
	int motion = t->motion;
	while (gcode_next_word(&p, &letter, &v) > 0) {
		switch (letter) {
		case 'G':
			if (g_is(v, 0) || g_is(v, 1) || g_is(v, 2) || g_is(v, 3))
				motion = (int)lround(v);
			else if (g_is(v, 80))
				motion = -1;
			else if (g_is(v, 90))
				t->incremental = false;
			else if (g_is(v, 91))
				t->incremental = true;
			else if (g_is(v, 20))
				t->unit = 25.4;
			else if (g_is(v, 21))
				t->unit = 1;
			else if (g_is(v, 53))
				machine_coords = true;
			else if (g_is(v, 4) || g_is(v, 28.1) || g_is(v, 30.1))
				non_motion_axis_use = true;  /* dwell, store a position: no move */
			else if (g_is(v, 10) || g_is(v, 28) || g_is(v, 30) || g_is(v, 92) || g_is(v, 92.1) ||
				 g_is(v, 43.1) || (v >= 38 && v < 39) || (v >= 54 && v < 60)) {
				/* offsets, stored positions, probing, coordinate systems:
				 * the work position afterwards is not followed */
				non_motion_axis_use = true;
				loses_position = true;
			}
			break;
		case 'X': case 'Y': case 'Z': {
			int i = letter - 'X';
			axis[i] = v * t->unit;
			has_axis[i] = any_axis = true;
			break;
		}
		default:
			break;
		}
	}
	t->motion = motion;
	if (loses_position || machine_coords) {
		for (int i = 0; i < 3; i++)
			if (has_axis[i] || loses_position)
				t->known[i] = false;
		return false;
	}
	if (!any_axis || motion < 0 || non_motion_axis_use)
		return false;
	bool certain = false;
	for (int i = 0; i < 3; i++) {
		if (!has_axis[i])
			continue;
		double target = t->incremental ? t->pos[i] + axis[i] : axis[i];
		if (t->known[i] && fabs(target - t->pos[i]) > t->step_mm[i] * 1.01)
			certain = true;
		t->known[i] = t->known[i] || !t->incremental;
		t->pos[i] = target;
	}
	/* an arc always leaves at least one segment in the planner */
	return certain || motion >= 2;
}

void block_ring_push(block_ring_t *r, size_t program_index)
{
	r->index[r->count % PROGRESS_RING] = program_index;
	r->count++;
}

size_t progress_executed(const block_ring_t *r, int in_use, size_t acked, size_t floor)
{
	size_t result;
	if (in_use <= 0)
		result = acked;
	else if ((size_t)in_use <= r->count && in_use <= PROGRESS_RING)
		result = r->index[(r->count - (size_t)in_use) % PROGRESS_RING];
	else
		return floor;
	return result > floor ? result : floor;
}
