/*
 * spindle_load.c — the broken-bit and jam model of spindle_load.h.
 *
 * Why averages and not peaks: a VFD's current reading is noisy (it is an
 * RMS over its own sampling window, quantised to 0.1 A or 0.01 A), and a
 * single spike at the moment the bit touches the plate says little. The
 * mean over a plunge moves only when the bit really cuts, and the jam rule
 * asks for several samples in a row so one spike never stops a job.
 */
#include "drivers/spindle_load.h"

#include <stdio.h>
#include <string.h>

/* Weight of a new idle sample in the running average: about the last ten
 * samples count, so the idle level follows warm-up drift but not a plunge
 * that was never announced. */
#define IDLE_WEIGHT 0.1

void spindle_load_config_defaults(spindle_load_config_t *cfg)
{
	*cfg = (spindle_load_config_t){
		.enabled = true,
		.learn_plunges = 3,
		.broken_fraction = 0.3,
		.min_rise = 0.1,
		.jam_factor = 4.0,
		.jam_current = 0,
		.jam_samples = 2,
	};
}

void spindle_load_init(spindle_load_t *l, const spindle_load_config_t *cfg)
{
	*l = (spindle_load_t){ .cfg = *cfg };
}

void spindle_load_speed_changed(spindle_load_t *l)
{
	l->state.idle_known = false;
	l->over_limit = 0;
}

static bool learned(const spindle_load_t *l)
{
	return l->state.plunges_learned >= l->cfg.learn_plunges;
}

static double jam_limit(const spindle_load_t *l)
{
	if (l->cfg.jam_current > 0)
		return l->cfg.jam_current;
	if (learned(l) && l->state.idle_known)
		return l->state.idle_a + l->cfg.jam_factor * l->state.cut_rise_a;
	return 0;
}

spindle_load_verdict_t spindle_load_sample(spindle_load_t *l, double current_a, char *why, size_t whysz)
{
	if (!l->cfg.enabled)
		return SPINDLE_LOAD_OK;
	double limit = jam_limit(l);
	bool over = limit > 0 && current_a > limit;
	l->state.jam_limit_a = limit;
	if (l->cutting) {
		l->plunge_sum += current_a;
		l->plunge_samples++;
	} else if (over) {
		/* a spike is no idle level */
	} else if (!l->state.idle_known) {
		l->state.idle_a = current_a;
		l->state.idle_known = true;
	} else
		l->state.idle_a += IDLE_WEIGHT * (current_a - l->state.idle_a);

	if (!over) {
		l->over_limit = 0;
		return SPINDLE_LOAD_OK;
	}
	if (++l->over_limit != l->cfg.jam_samples)
		return SPINDLE_LOAD_OK; /* not yet, or already reported for this excursion */
	snprintf(why, whysz, "motor current %.2f A stayed above the jam limit %.2f A for %u samples",
		 current_a, limit, l->cfg.jam_samples);
	return SPINDLE_LOAD_JAM;
}

/* Judges the plunge that just ended. */
static spindle_load_verdict_t judge_plunge(spindle_load_t *l, char *why, size_t whysz)
{
	if (l->plunge_samples == 0 || !l->state.idle_known)
		return SPINDLE_LOAD_OK; /* nothing measured: no verdict */
	double rise = l->plunge_sum / l->plunge_samples - l->state.idle_a;

	if (!learned(l)) {
		if (rise < l->cfg.min_rise) {
			snprintf(why, whysz, "plunge %u raised the motor current only %.2f A over idle %.2f A "
				 "(a cutting bit raises it at least %.2f A)",
				 l->state.plunges_learned + 1, rise, l->state.idle_a, l->cfg.min_rise);
			return SPINDLE_LOAD_BROKEN_BIT;
		}
		l->state.cut_rise_a = (l->state.cut_rise_a * l->state.plunges_learned + rise) /
				      (l->state.plunges_learned + 1);
		l->state.plunges_learned++;
		return SPINDLE_LOAD_OK;
	}
	if (rise < l->cfg.broken_fraction * l->state.cut_rise_a) {
		snprintf(why, whysz, "the motor current stayed at idle level while plunging: %.2f A over idle "
			 "%.2f A, where the first plunges rose %.2f A",
			 rise, l->state.idle_a, l->state.cut_rise_a);
		return SPINDLE_LOAD_BROKEN_BIT;
	}
	return SPINDLE_LOAD_OK;
}

spindle_load_verdict_t spindle_load_set_cutting(spindle_load_t *l, bool cutting, char *why, size_t whysz)
{
	if (!l->cfg.enabled || cutting == l->cutting)
		return SPINDLE_LOAD_OK;
	l->cutting = cutting;
	if (cutting) {
		l->plunge_sum = 0;
		l->plunge_samples = 0;
		return SPINDLE_LOAD_OK;
	}
	return judge_plunge(l, why, whysz);
}
