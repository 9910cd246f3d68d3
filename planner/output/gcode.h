/*
 * gcode.h — RS274 programs from a plan, in the dialect of the controller.
 *
 * `grbl` gets plain G0/G1 (GRBL has no canned cycles), lines of at most 80
 * characters with none of GRBL's real-time bytes (`?` `!` `~`, bytes >= 0x80),
 * and three decimals on every coordinate. `linuxcnc` and `mach3` get canned
 * cycles: G81, G82 with a dwell, G83 when a pit is deeper than the peck
 * depth, with G99 so each hole retracts only to the R plane. A hop longer
 * than `long_move` rises to the safe height first in every dialect.
 *
 * The daemon streams a program and must be able to resume it after a fault,
 * so a program is built in memory as one buffer plus line offsets, with a
 * map from each pit to the line that completes it (the retract after its
 * plunge: once the controller has executed that line the pit is drilled), and
 * can start at any pit (`first_pit`: preamble, safe height, then pits
 * first_pit..n-1). Writing it to a file is a separate step.
 *
 * Every program is checked against the machine's envelope before it is
 * returned; one that would leave it is refused, naming the pit and axis.
 *
 * With a height map (`surface`, heightmap.h) every pit is measured from the
 * probed surface under it, and the tool hops `clearance` over the highest
 * surface each hop crosses instead of a fixed R plane over a surface hoped
 * flat; the approach to each pit is a rapid or a feed, whichever the
 * machine finishes sooner for that distance. Pits are then spelt out with
 * G0/G1 in every dialect (a canned cycle's R is one plane).
 */
#ifndef PITMILL_PLANNER_GCODE_H
#define PITMILL_PLANNER_GCODE_H

#include "planner/output/estimate.h"
#include "planner/output/heightmap.h"
#include "planner/machine.h"
#include "planner/plan.h"

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum gcode_dialect { GCODE_GRBL, GCODE_LINUXCNC, GCODE_MACH3 } gcode_dialect_t;

int gcode_dialect_from_string(const char *s, gcode_dialect_t *ret);
const char *gcode_dialect_to_string(gcode_dialect_t d);

typedef struct gcode_options {
	gcode_dialect_t dialect;
	double retract;       /* R plane, mm above the surface */
	double safe_height;   /* mm above the surface: start, end, long hops, and (retract_to_safe) every hop */
	double long_move;     /* mm: a hop between pits longer than this is made at the safe height; 0 = never */
	double peck;          /* peck depth, mm; 0 = never peck */
	double dwell;         /* s at the bottom of each pit (G82 / G4); 0 = none */
	double plunge_feed;   /* mm/min; 0 = the plan's material feed */
	double spindle_rpm;   /* rpm; 0 = the plan's material speed */
	bool spindle;         /* emit M3/M5 (false when the daemon drives a Modbus VFD) */
	bool centre_origin;   /* program origin at the plate centre instead of its lower-left corner */
	int work_offset;      /* 54..59 for G54..G59 */
	bool line_numbers;    /* N words */
	bool retract_to_safe; /* every hop at safe height (how naive programs drill; for comparisons) */
	size_t first_pit;     /* start the program at this pit (resume) */
	char job[64];         /* job name for the header */
	const heightmap_t *surface; /* probed surface (plate coordinates), or NULL: flat at z = 0 */
	double clearance;     /* mm over the probed surface for hops (with `surface`) */
} gcode_options_t;

void gcode_options_init(gcode_options_t *o);
/* Sets one of the numeric options by the name `pitmill gcode` and pitmilld's
 * [machine] section give it (retract, safe_height, long_move, peck, dwell,
 * plunge_feed, spindle_rpm, clearance; '-' and '_' alike), refusing values outside the
 * option's range. Returns 0, -ENOENT for another name, or -EINVAL with
 * "'VALUE' is not WHAT from LO to HI" in msg. */
int gcode_option_set(gcode_options_t *o, const char *name, const char *value, char *msg, size_t msgsz);

typedef struct gcode_program {
	char *text;            /* the whole program, '\n'-terminated lines */
	size_t len;
	size_t n_lines;
	size_t *line_start;    /* n_lines + 1 offsets into text: line i is [line_start[i], line_start[i+1]) */
	size_t n_pits;         /* = the plan's pit count */
	size_t *pit_line;      /* 0-based line that completes pit i; SIZE_MAX for pits before first_pit */
	size_t first_pit;
	double start[3];       /* where the machine starts, program coordinates */
	double spindle_rpm;    /* the speed it cuts at (its M3 S, or what the daemon commands the VFD); 0: none */
	estimate_t estimate;   /* of this program on the machine */
} gcode_program_t;

#define GCODE_NO_LINE SIZE_MAX
/* Pits shallower than this are not drilled (a white pit is no pit). */
#define GCODE_MIN_DEPTH 0.0005

/* Builds the program. Refuses (-EDOM, with a message) a plan that fails
 * plan_check_manufacturable(), or a program that would leave the envelope;
 * -EINVAL for options that make no sense. */
int gcode_generate(const plan_t *plan, const machine_t *m, const gcode_options_t *o, gcode_program_t *ret,
		   char *err, size_t errsz);
void gcode_program_free(gcode_program_t *p);
static inline void gcode_program_freep(gcode_program_t *p) { gcode_program_free(p); }
#define _cleanup_gcode_program_ __attribute__((cleanup(gcode_program_freep)))

/* Line i without its newline. */
const char *gcode_program_line(const gcode_program_t *p, size_t i, size_t *ret_len);
/* Writes the program atomically. */
int gcode_program_write(const gcode_program_t *p, const char *path);

/* `pitmill estimate --compare`: the same pits on the same machine, drilled
 * as naive tools do (the plan's stored order, safe height between pits), as
 * the paper did (serpentine rows, safe height between pits), as pitmill does
 * (TSP order — the plan's if it has one, else made now with `order` — and
 * the R plane between pits), and the floor: each pit's depth at the plunge
 * feed, the time no program can beat. */
typedef struct gcode_comparison {
	estimate_t naive, paper, pitmill, floor;
	bool reordered;        /* the pitmill row was ordered now, not taken from the plan */
} gcode_comparison_t;

struct order_options;
int gcode_compare(const plan_t *plan, const machine_t *m, const gcode_options_t *o,
		  const struct order_options *order, gcode_comparison_t *ret, char *err, size_t errsz);

/* The machine's start position in the program's coordinates (plate corner or
 * centre origin, z = 0 on the surface). */
void gcode_start_position(const plan_t *plan, const machine_t *m, bool centre_origin, double ret[3]);

#endif
