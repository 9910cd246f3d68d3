/*
 * spindle_load.h — telling a broken bit or a jam from the spindle's motor
 * current.
 *
 * The model. A spindle turning in air draws an idle current that depends on
 * its speed and bearings; a bit cutting into the plate draws more, by a rise
 * that depends on the material, the bit and the feed, none of which pitmill
 * knows in amps. So the monitor learns both on the job:
 *
 * - idle current: a running average of the samples taken at speed while no
 *   plunge is in progress, restarted whenever the commanded speed changes;
 * - cutting rise: the mean current over idle during each of the first
 *   `learn_plunges` plunges (the daemon brackets each plunge with
 *   spindle_set_cutting), averaged.
 *
 * Then each later plunge is judged when it ends: a mean rise below
 * `broken_fraction` of the learned rise means the bit met nothing — it has
 * broken off (BROKEN_BIT). While still learning, a plunge that rises less
 * than `min_rise` amps is already reported broken, so a bit that breaks on
 * the first pit is not learned as "normal". A current above the jam limit
 * for `jam_samples` samples in a row — `jam_current` if configured, else
 * idle + `jam_factor` × the learned rise — means the bit is stalling in the
 * material (JAM). A plunge needs at least one sample to be judged: poll_hz
 * must give a sample or more per plunge.
 *
 * Pure state, no I/O: the spindle worker feeds it samples.
 */
#ifndef PITMILL_DRIVERS_SPINDLE_LOAD_H
#define PITMILL_DRIVERS_SPINDLE_LOAD_H

#include <stdbool.h>
#include <stddef.h>

typedef struct spindle_load_config {
	bool enabled;
	unsigned learn_plunges;   /* plunges to learn the cutting rise from */
	double broken_fraction;   /* of the learned rise: below it, the bit is broken */
	double min_rise;          /* A: while learning, less rise than this is a broken bit */
	double jam_factor;        /* jam limit = idle + jam_factor × learned rise */
	double jam_current;       /* A: a fixed jam limit instead (0: learned) */
	unsigned jam_samples;     /* samples in a row over the limit */
} spindle_load_config_t;

void spindle_load_config_defaults(spindle_load_config_t *cfg);

typedef struct spindle_load_state {
	bool idle_known;
	double idle_a;
	unsigned plunges_learned;
	double cut_rise_a;        /* mean rise over idle while plunging */
	double jam_limit_a;       /* 0 while there is none */
} spindle_load_state_t;

typedef enum spindle_load_verdict {
	SPINDLE_LOAD_OK,
	SPINDLE_LOAD_BROKEN_BIT,
	SPINDLE_LOAD_JAM,
} spindle_load_verdict_t;

typedef struct spindle_load {
	spindle_load_config_t cfg;
	spindle_load_state_t state;
	bool cutting;
	double plunge_sum;
	unsigned plunge_samples;
	unsigned over_limit;      /* samples in a row above the jam limit */
} spindle_load_t;

void spindle_load_init(spindle_load_t *l, const spindle_load_config_t *cfg);
/* A new commanded speed: the idle current must be learned again. */
void spindle_load_speed_changed(spindle_load_t *l);
/* One current sample taken at speed. JAM (once per excursion) or OK. */
spindle_load_verdict_t spindle_load_sample(spindle_load_t *l, double current_a, char *why, size_t whysz);
/* A plunge begins (true) or ends (false); the end of a plunge may be
 * judged BROKEN_BIT, with the reason in `why`. */
spindle_load_verdict_t spindle_load_set_cutting(spindle_load_t *l, bool cutting, char *why, size_t whysz);

#endif
