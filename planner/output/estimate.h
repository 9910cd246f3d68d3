/*
 * estimate.h — how long a program takes on a machine.
 *
 * A program is reduced to moves (rapid, feed, dwell) and timed the way
 * GRBL's planner executes them: each move is a trapezoidal velocity profile
 * whose cruise speed and acceleration are limited so that no axis exceeds
 * its own $110–$112 rate or $120–$122 acceleration, successive moves join at
 * the speed GRBL's junction-deviation rule ($11) allows, a reversal stops
 * dead, and a dwell or the end of the program stops the machine. The
 * planner's lookahead is taken as unlimited; on a drilling program every pit
 * ends in a reversal, so GRBL's 15 blocks see all there is to see.
 *
 * Time is split by what it is spent on: cutting (feed moves), retract
 * (vertical rapids), travel (rapids with an XY component) and dwell.
 */
#ifndef PITMILL_PLANNER_ESTIMATE_H
#define PITMILL_PLANNER_ESTIMATE_H

#include "planner/machine.h"

#include <stdbool.h>
#include <stddef.h>

typedef enum move_kind { MOVE_RAPID, MOVE_FEED, MOVE_DWELL } move_kind_t;

typedef struct move {
	move_kind_t kind;
	double to[3];    /* end point, mm (rapid, feed) */
	double feed;     /* mm/min (feed) */
	double dwell;    /* s (dwell) */
} move_t;

typedef struct estimate {
	double total_s, cutting_s, retract_s, travel_s, dwell_s;
	double travel_mm;   /* XY distance covered by rapids */
	size_t n_moves;
} estimate_t;

/* A growing list of moves, with the position the next move starts from. */
typedef struct motion {
	move_t *moves;
	size_t n, cap;
	double pos[3];
} motion_t;

void motion_free(motion_t *mo);
int motion_add(motion_t *mo, move_kind_t kind, double x, double y, double z, double feed, double dwell);

/* Times `moves`, starting at rest at `start`. */
int estimate_moves(const machine_t *m, const double start[3], const move_t *moves, size_t n,
		   estimate_t *ret);

/* Time of one move of length `d` entered at v0 and left at v1 (mm/s), with
 * cruise speed vmax and acceleration a: the trapezoid, or the triangle when
 * the move is too short to reach vmax. */
double estimate_profile_time(double d, double v0, double v1, double vmax, double a);

/* Time of a rapid by `delta` (mm) from rest to rest: the cost of one hop
 * between pits. Short hops are acceleration-bound (2·sqrt(d/a)). */
double estimate_rapid_time(const machine_t *m, const double delta[3]);

/* Interprets G-code text (the words pitmill emits plus plain G0/G1/G4 and
 * G81–G83 with G98/G99, and G38.2 probes timed to their target) into moves, from `start` in program coordinates.
 * An unsupported word or code is an error naming its line. */
int estimate_parse_gcode(const char *text, size_t len, const double start[3], motion_t *ret,
			 char *err, size_t errsz);
/* ...and refuses (-ERANGE) a time that is not one: not finite, negative, or
 * above ESTIMATE_MAX_S (31 years), which only a profile holding values no
 * .machine file may hold can produce, and which would print as inf in JSON
 * or overflow the header's h:m:s. */
#define ESTIMATE_MAX_S 1e9
int estimate_gcode(const machine_t *m, const char *text, size_t len, const double start[3],
		   estimate_t *ret, char *err, size_t errsz);

/* Peck levels of a G83 cycle as LinuxCNC expands it: feed down by `peck` from
 * the R plane, rapid out to R, rapid back to `rapid_back` above the last
 * level, and so on until `bottom`. Fills levels[] (the last one is bottom)
 * and returns how many, at most `max`. */
#define PECK_RAPID_BACK_MM 0.254  /* LinuxCNC's G83_RAPID_DELTA, 0.010 inch */
/* The most pecks one G83 hole may take here (the generator refuses a peck
 * depth that needs more). */
#define ESTIMATE_MAX_PECKS 10000
size_t estimate_peck_levels(double r, double bottom, double peck, double *levels, size_t max);

#endif
