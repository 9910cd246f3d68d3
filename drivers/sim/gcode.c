/*
 * gcode.c — pitmill-sim's G-code parser, after GRBL's gcode.c.
 *
 * A line is first read into words and checked the way GRBL checks it (one
 * command per modal group, no repeated words, required and unused words,
 * the feed rate), then executed in GRBL's order: feed, spindle, coolant,
 * dwell, plane, units, distance mode, coordinate system, the non-modal
 * commands (G10, G28, G30, G92), motion, program flow.
 *
 * What GRBL does not support is refused with GRBL's error: canned cycles
 * (G81–G89) are error:20, as on a real GRBL — emit plain G0/G1 for it. The
 * simulator refuses a few commands GRBL has but pit milling never needs:
 * arcs (G2/G3), probing other than G38.2 (G38.3-G38.5), inverse-time feed
 * (G93), dynamic tool length (G43.1) — error:20 here (docs/design.md lists
 * them).
 *
 * G38.2 probes towards the target at the feed after the planner has run
 * empty, as GRBL's probe cycle does; planner.c stops it where the probe
 * input trips (the touch plate of --probe-z) and protocol.c reports it.
 * `$J=` lines (sim_jog_execute) take only G20/G21, G90/G91, G53, X Y Z, F
 * and N, need F, and leave the modal state as it was.
 *
 * A line that needs the planner waits when the planner is full, and a line
 * that changes the spindle or coolant, dwells, or ends the program waits
 * until the planner has run empty (GRBL's buffer synchronisation): both
 * come back as SIM_BLOCKED, which leaves the line unanswered and unparsed
 * until sim_process_input() tries it again.
 */
#include "drivers/sim/sim.h"
#include "drivers/gcode_line.h"
#include "drivers/grbl.h"

#include <math.h>
#include <string.h>

enum {
	NM_NONE, NM_DWELL, NM_G10, NM_G28, NM_G28_1, NM_G30, NM_G30_1, NM_G92, NM_G92_1,
};

#define MOTION_PROBE 382         /* G38.2 in the motion group */

struct words {
	bool has[26];
	double v[26];
};

void sim_wco(const sim_t *sim, double wco[3])
{
	for (int i = 0; i < 3; i++)
		wco[i] = sim->coord[sim->gc.coord][i] + sim->g92[i];
}

void sim_gcode_reset(sim_t *sim)
{
	sim_gc_t *gc = &sim->gc;
	double pos[3];
	memcpy(pos, sim->mpos, sizeof pos);
	*gc = (sim_gc_t){ .motion = 0, .unit = 1, .plane = 17 };
	memcpy(gc->pos, pos, sizeof pos);
}

static bool near_int(double v, double x) { return fabs(v - x) < 1e-4; }

/* Reads G and M words into their modal groups; the rest into `w`. */
static int read_words(const char *line, struct words *w, int *motion, int *nonmodal, bool *g53,
		      int *dist, int *units, int *coord, int *plane, int *mflow, int *mspindle, int *mcool)
{
	const char *p = line;
	char letter;
	double v;
	int r;
	while ((r = gcode_next_word(&p, &letter, &v)) > 0) {
		double tenths = v * 10;
		if (letter == 'G') {
			if (!near_int(tenths, round(tenths)))
				return GRBL_ERR_GCODE_UNSUPPORTED_COMMAND;
			int code = (int)lround(tenths);
			int *group = NULL, value = 0;
			switch (code) {
			case 0: case 10: group = motion; value = code / 10; break;
			case 382: group = motion; value = MOTION_PROBE; break;
			case 800: group = motion; value = -1; break;
			case 40: group = nonmodal; value = NM_DWELL; break;
			case 100: group = nonmodal; value = NM_G10; break;
			case 280: group = nonmodal; value = NM_G28; break;
			case 281: group = nonmodal; value = NM_G28_1; break;
			case 300: group = nonmodal; value = NM_G30; break;
			case 301: group = nonmodal; value = NM_G30_1; break;
			case 920: group = nonmodal; value = NM_G92; break;
			case 921: group = nonmodal; value = NM_G92_1; break;
			case 530:
				if (*g53)
					return GRBL_ERR_GCODE_MODAL_GROUP_VIOLATION;
				*g53 = true;
				continue;
			case 170: case 180: case 190: group = plane; value = code / 10; break;
			case 900: case 910: group = dist; value = code / 10; break;
			case 200: case 210: group = units; value = code / 10; break;
			case 540: case 550: case 560: case 570: case 580: case 590:
				group = coord; value = code / 10 - 54; break;
			case 591: case 592: case 593:
				return GRBL_ERR_GCODE_UNSUPPORTED_COORD_SYS;
			case 911: case 940: case 400: case 490: case 610:
				continue;  /* arc IJK incremental, units/min, no cutter comp, no TLO, exact path: GRBL's only modes */
			default:
				return GRBL_ERR_GCODE_UNSUPPORTED_COMMAND;
			}
			if (*group != -2)
				return GRBL_ERR_GCODE_MODAL_GROUP_VIOLATION;
			*group = value;
		} else if (letter == 'M') {
			if (!near_int(v, round(v)))
				return GRBL_ERR_GCODE_UNSUPPORTED_COMMAND;
			int code = (int)lround(v), *group;
			switch (code) {
			case 0: case 1: case 2: case 30: group = mflow; break;
			case 3: case 4: case 5: group = mspindle; break;
			case 7: case 8: case 9: group = mcool; break;
			default: return GRBL_ERR_GCODE_UNSUPPORTED_COMMAND;
			}
			if (*group != -2)
				return GRBL_ERR_GCODE_MODAL_GROUP_VIOLATION;
			*group = code;
		} else {
			int i = letter - 'A';
			if (!strchr("FIJKLNPRSTXYZ", letter))
				return GRBL_ERR_GCODE_UNSUPPORTED_COMMAND;
			if (w->has[i])
				return GRBL_ERR_GCODE_WORD_REPEATED;
			if (v < 0 && strchr("FNPST", letter))
				return GRBL_ERR_NEGATIVE_VALUE;
			w->has[i] = true;
			w->v[i] = v;
		}
	}
	return r < 0 ? -r : 0;
}

/* G38.2 from a standstill: ALARM:4 if the probe touches already, else the
 * move, answered when it stops (sim_probe_finished). */
static int start_probe(sim_t *sim, const double target[3])
{
	if (!isnan(sim->probe_z) && sim->mpos[2] <= sim->probe_z + 1e-9) {
		sim_raise_alarm(sim, GRBL_ALARM_PROBE_FAIL_INITIAL, false);
		return 0;  /* GRBL answers the line after the alarm */
	}
	sim->probing = true;
	sim->probe_touched = false;
	sim->answer_after_probe = true;
	sim_plan_line(sim, target, sim->gc.feed, false);
	if (sim->count == 0)
		sim_probe_finished(sim);  /* shorter than a step: no contact */
	return SIM_DEFERRED;
}

#define HAS(c) (w.has[(c) - 'A'])
#define VAL(c) (w.v[(c) - 'A'])

/* The machine target of a line's axis words in coordinate system `cs`. */
static void axis_target(const sim_t *sim, const struct words *w, bool g53, bool incremental, double unit, int cs,
			double target[3])
{
	const double *pos = sim->gc.pos;
	for (int i = 0; i < 3; i++) {
		target[i] = pos[i];
		if (!w->has['X' - 'A' + i])
			continue;
		double v = w->v['X' - 'A' + i] * unit;
		target[i] = g53 ? v : incremental ? pos[i] + v : v + sim->coord[cs][i] + sim->g92[i];
	}
}

int sim_gcode_execute(sim_t *sim, const char *line)
{
	struct words w = { 0 };
	int motion = -2, nonmodal = -2, dist = -2, units = -2, coord = -2, plane = -2;
	int mflow = -2, mspindle = -2, mcool = -2;
	bool g53 = false;
	int r = read_words(line, &w, &motion, &nonmodal, &g53, &dist, &units, &coord, &plane, &mflow, &mspindle, &mcool);
	if (r)
		return r;
	sim_gc_t *gc = &sim->gc;
	bool axes = HAS('X') || HAS('Y') || HAS('Z');
	bool axis_command = nonmodal == NM_G10 || nonmodal == NM_G28 || nonmodal == NM_G30 || nonmodal == NM_G92;
	int eff_motion = motion != -2 ? motion : gc->motion;

	/* GRBL's error checks, in its order */
	if (HAS('N') && (VAL('N') < 1 || VAL('N') > 9999999 || !near_int(VAL('N'), round(VAL('N')))))
		return GRBL_ERR_GCODE_INVALID_LINE_NUMBER;
	if (HAS('T') && VAL('T') > 255)
		return GRBL_ERR_GCODE_MAX_VALUE_EXCEEDED;
	if (axis_command && motion != -2 && axes)
		return GRBL_ERR_GCODE_AXIS_COMMAND_CONFLICT;
	if (nonmodal == NM_DWELL && !HAS('P'))
		return GRBL_ERR_GCODE_VALUE_WORD_MISSING;
	if (nonmodal == NM_G10) {
		if (!HAS('L') || !HAS('P'))
			return GRBL_ERR_GCODE_VALUE_WORD_MISSING;
		if (!near_int(VAL('L'), 2) && !near_int(VAL('L'), 20))
			return GRBL_ERR_GCODE_UNSUPPORTED_COMMAND;
		if (!near_int(VAL('P'), round(VAL('P'))) || VAL('P') > 6)
			return GRBL_ERR_GCODE_UNSUPPORTED_COORD_SYS;
	}
	if (nonmodal == NM_G92 && !axes)
		return GRBL_ERR_GCODE_NO_AXIS_WORDS;
	if (g53 && eff_motion != 0 && eff_motion != 1)
		return GRBL_ERR_GCODE_G53_INVALID_MOTION_MODE;
	if (!axis_command && axes && eff_motion == -1)
		return GRBL_ERR_GCODE_AXIS_WORDS_EXIST;
	bool moves = axes && !axis_command && eff_motion >= 0;
	double unit = units == 20 ? 25.4 : units == 21 ? 1 : gc->unit;
	double feed = HAS('F') ? VAL('F') * unit : gc->feed;
	bool probe = moves && eff_motion == MOTION_PROBE;
	if (moves && (eff_motion == 1 || probe) && feed <= 0)
		return GRBL_ERR_GCODE_UNDEFINED_FEED_RATE;
	if ((HAS('P') && nonmodal != NM_DWELL && nonmodal != NM_G10) || (HAS('L') && nonmodal != NM_G10) ||
	    HAS('R') || HAS('I') || HAS('J') || HAS('K'))
		return GRBL_ERR_GCODE_UNUSED_WORDS;

	/* wait for the planner: room for a move, empty for a synchronised command */
	bool sync = nonmodal == NM_DWELL || nonmodal == NM_G10 || nonmodal == NM_G28 || nonmodal == NM_G30 ||
		    nonmodal == NM_G28_1 || nonmodal == NM_G30_1 || mflow != -2 ||
		    (mspindle != -2 && mspindle != gc->spindle_dir) || (mcool != -2 && mcool != gc->coolant) || probe;
	if (!sim->check_mode) {
		if (sync && (!sim_planner_empty(sim) || sim->state == SIM_HOLD))
			return SIM_BLOCKED;
		if (moves && sim_planner_full(sim))
			return SIM_BLOCKED;
	}

	/* targets */
	int cs = coord != -2 ? coord : gc->coord;
	bool incremental = dist != -2 ? dist == 91 : gc->incremental;
	double target[3];
	axis_target(sim, &w, g53, incremental, unit, cs, target);
	if (probe && !memcmp(target, gc->pos, sizeof target))
		return GRBL_ERR_GCODE_INVALID_TARGET;
	if ((moves || ((nonmodal == NM_G28 || nonmodal == NM_G30) && axes)) && sim->setting[20] != 0 &&
	    sim_outside_travel(sim, target)) {
		sim_raise_alarm(sim, GRBL_ALARM_SOFT_LIMIT, true);
		return SIM_NO_ANSWER;
	}

	/* execute */
	if (HAS('F'))
		gc->feed = feed;
	if (HAS('S'))
		gc->spindle = VAL('S');
	if (HAS('T'))
		gc->tool = (int)VAL('T');
	if (mspindle != -2)
		gc->spindle_dir = mspindle == 5 ? 0 : mspindle;
	if (mcool != -2)
		gc->coolant = mcool == 9 ? 0 : mcool;
	if (plane != -2)
		gc->plane = plane;
	gc->unit = unit;
	gc->incremental = incremental;
	gc->coord = cs;
	int status = 0;
	switch (nonmodal) {
	case NM_DWELL:
		if (!sim->check_mode) {
			sim->dwell_until = sim->time + VAL('P');
			sim->answer_after_dwell = true;
			sim->empty_since = -1;
			status = SIM_DEFERRED;
		}
		break;
	case NM_G10: {
		int p = (int)lround(VAL('P'));
		int idx = p == 0 ? gc->coord : p - 1;
		for (int i = 0; i < 3; i++) {
			if (!w.has['X' - 'A' + i])
				continue;
			double v = w.v['X' - 'A' + i] * unit;
			sim->coord[idx][i] = near_int(VAL('L'), 2) ? v : gc->pos[i] - sim->g92[i] - v;
		}
		sim_settings_save(sim);
		break;
	}
	case NM_G28: case NM_G30: {
		const double *home = nonmodal == NM_G28 ? sim->g28 : sim->g30;
		if (!sim->check_mode) {
			if (axes)
				sim_plan_line(sim, target, 0, true);
			sim_plan_line(sim, home, 0, true);
		}
		memcpy(gc->pos, home, sizeof gc->pos);
		break;
	}
	case NM_G28_1: case NM_G30_1:
		memcpy(nonmodal == NM_G28_1 ? sim->g28 : sim->g30, gc->pos, sizeof gc->pos);
		sim_settings_save(sim);
		break;
	case NM_G92:
		for (int i = 0; i < 3; i++)
			if (w.has['X' - 'A' + i])
				sim->g92[i] = gc->pos[i] - sim->coord[cs][i] - w.v['X' - 'A' + i] * unit;
		break;
	case NM_G92_1:
		memset(sim->g92, 0, sizeof sim->g92);
		break;
	default:
		break;
	}
	if (motion != -2)
		gc->motion = motion;
	if (probe && !sim->check_mode)
		return start_probe(sim, target);
	if (moves) {
		if (!sim->check_mode)
			sim_plan_line(sim, target, gc->feed, eff_motion == 0);
		memcpy(gc->pos, target, sizeof target);
	}
	if (mflow == 0 || mflow == 1) {
		if (!sim->check_mode) {
			sim->state = SIM_HOLD;
			sim->hold = true;
		}
	} else if (mflow == 2 || mflow == 30) {
		gc->motion = 1;
		gc->plane = 17;
		gc->incremental = false;
		gc->coord = 0;
		gc->spindle_dir = 0;
		gc->coolant = 0;
	}
	return status;
}

int sim_jog_execute(sim_t *sim, const char *line)
{
	struct words w = { 0 };
	/* one slot for every group a jog may not name: they all have to stay empty */
	int other = -2, dist = -2, units = -2;
	bool g53 = false;
	int r = read_words(line, &w, &other, &other, &g53, &dist, &units, &other, &other, &other, &other, &other);
	if (r == GRBL_ERR_GCODE_MODAL_GROUP_VIOLATION || (!r && other != -2))
		return GRBL_ERR_INVALID_JOG_COMMAND;
	if (r)
		return r;
	for (const char *c = "IJKLPRST"; *c; c++)
		if (HAS(*c))
			return GRBL_ERR_INVALID_JOG_COMMAND;
	if (!HAS('F'))
		return GRBL_ERR_GCODE_UNDEFINED_FEED_RATE;
	if (!HAS('X') && !HAS('Y') && !HAS('Z'))
		return GRBL_ERR_GCODE_NO_AXIS_WORDS;
	if (sim_planner_full(sim))
		return SIM_BLOCKED;
	sim_gc_t *gc = &sim->gc;
	double unit = units == 20 ? 25.4 : units == 21 ? 1 : gc->unit;
	bool incremental = dist != -2 ? dist == 91 : gc->incremental;
	double target[3];
	axis_target(sim, &w, g53, incremental, unit, gc->coord, target);
	if (sim->setting[20] != 0 && sim_outside_travel(sim, target))
		return GRBL_ERR_TRAVEL_EXCEEDED;  /* a jog is refused, not an alarm */
	sim_plan_line(sim, target, VAL('F') * unit, false);
	if (sim->count)
		sim->state = SIM_JOG;
	memcpy(gc->pos, target, sizeof target);
	return 0;
}
