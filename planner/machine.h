/*
 * machine.h — a machine profile: what a mill can do, as the planner needs it.
 *
 * The order, the G-code generator and the time estimate all ask the same
 * questions of a machine: how fast may each axis go, how hard may it
 * accelerate, how sharply may the path turn without stopping, where may the
 * tool go, and what spindle speeds exist. The answers use GRBL's own settings
 * and units ($110–$112 max rate in mm/min, $120–$122 acceleration in mm/s²,
 * $11 junction deviation in mm, $130–$132 travel in mm), so a profile can be
 * read from a controller's `$$` dump as well as from a .machine file
 * (docs/machine-format.md).
 *
 * Coordinates. The envelope is the box [0, travel] on each axis. The plate
 * sits in it with its lower-left surface corner at `plate_at`; a program's
 * coordinates (plate corner or centre as origin, z = 0 on the surface) are
 * mapped into the envelope through that point, which is how the generator
 * refuses programs that would leave it. `start` is where the tool is when a
 * job begins (after homing), also in envelope coordinates.
 */
#ifndef PITMILL_PLANNER_MACHINE_H
#define PITMILL_PLANNER_MACHINE_H

#include <stddef.h>

typedef struct machine {
	char name[64];
	char description[128];
	double max_rate[3];          /* mm/min per axis ($110-$112) */
	double accel[3];             /* mm/s^2 per axis ($120-$122) */
	double junction_deviation;   /* mm ($11) */
	double travel[3];            /* envelope size, mm ($130-$132) */
	double plate_at[3];          /* plate's lower-left surface corner in the envelope, mm */
	double start[3];             /* tool position when a job starts, in the envelope, mm */
	double spindle_min, spindle_max; /* rpm; both 0 if the machine has no controlled spindle */
	double spindle_spinup;       /* s to reach speed after M3 */
} machine_t;

/* Where a job starts, in plate coordinates (the plate's lower-left surface
 * corner is the origin): `start` seen from `plate_at`. */
void machine_start_on_plate(const machine_t *m, double ret[3]);

/* GRBL 1.1's compiled-in defaults: the profile when nothing else is known. */
void machine_init_grbl_default(machine_t *m);

/* Parses a profile from text. `origin` names the text in errors
 * ("file:line: key: problem"). Keys not given keep GRBL's defaults. */
int machine_parse(machine_t *m, const char *text, const char *origin, char *err, size_t errsz);
/* Loads a profile by path (anything with a '/' or ending in .machine) or by
 * name from the search path: $PITMILL_MACHINES (colon-separated), the source
 * tree's etc/machines, then PITMILL_DATADIR/machines. */
int machine_load(machine_t *m, const char *name_or_path, char *err, size_t errsz);
/* Applies a GRBL `$$` dump ("$110=500.000" lines, anything else ignored
 * except malformed $ lines) on top of a profile. */
int machine_apply_grbl_settings(machine_t *m, const char *text, const char *origin, char *err, size_t errsz);
int machine_load_grbl_settings(machine_t *m, const char *path, char *err, size_t errsz);

#endif
