/*
 * program.c — see program.h.
 */
#include "daemon/program.h"
#include "daemon/session.h"
#include "daemon/spool.h"
#include "planner/material.h"
#include "common/macro.h"

#include <limits.h>
#include <string.h>

const char *daemon_machine_profile_name(const daemon_config_t *cfg)
{
	for (size_t i = 0; i < cfg->machine.n; i++)
		if (!strcmp(cfg->machine.pairs[i].key, "profile"))
			return cfg->machine.pairs[i].value;
	return NULL;
}

int daemon_machine_profile(const daemon_config_t *cfg, machine_t *ret, char *err, size_t errsz)
{
	const char *name = daemon_machine_profile_name(cfg);
	machine_init_grbl_default(ret);
	return name ? machine_load(ret, name, err, errsz) : 0;
}

int daemon_gcode_key(gcode_options_t *o, const char *key, const char *value, char *msg, size_t msgsz)
{
	if (!strcmp(key, "dialect")) {
		if (gcode_dialect_from_string(value, &o->dialect) == 0)
			return 0;
		snprintf(msg, msgsz, "dialect = \"%s\" is not valid; allowed: grbl, linuxcnc, mach3", value);
		return -EINVAL;
	}
	char why[256];
	int r = gcode_option_set(o, key, value, why, sizeof why);
	if (r == -EINVAL)
		snprintf(msg, msgsz, "%s = %s", key, why);
	return r;
}

int daemon_gcode_options(const daemon_config_t *cfg, gcode_options_t *o, char *err, size_t errsz)
{
	gcode_options_init(o);
	for (size_t i = 0; i < cfg->machine.n; i++) {
		const config_pair_t *p = &cfg->machine.pairs[i];
		char msg[384];
		if (daemon_gcode_key(o, p->key, p->value, msg, sizeof msg) == -EINVAL) {
			snprintf(err, errsz, "line %u: [machine] %s", p->line, msg);
			return -EINVAL;
		}
	}
	if (o->safe_height < o->retract) {
		snprintf(err, errsz, "[machine] safe_height = %g mm is below retract = %g mm; the safe height must "
			 "clear everything the R plane does", o->safe_height, o->retract);
		return -EINVAL;
	}
	return 0;
}

/* The plate the job was planned for, laid on the table at the profile's
 * plate_at, lies inside the machine's travel: a plate that overhangs the
 * envelope cannot be the plate the operator loaded for this machine. */
static int check_plate_fits(const plan_t *plan, const machine_t *m, char *err, size_t errsz)
{
	const double size[2] = { plan->width, plan->height };
	for (int a = 0; a < 2; a++)
		if (m->plate_at[a] + size[a] > m->travel[a] + 1e-9) {
			snprintf(err, errsz, "the job's plate is %g x %g mm, but machine '%s' has %g mm of %c travel from "
				 "the plate corner at %c%g: plan it for a smaller plate, or fix the profile's travel and "
				 "plate_at", plan->width, plan->height, m->name, m->travel[a] - m->plate_at[a], "XY"[a],
				 "XY"[a], m->plate_at[a]);
			return -EDOM;
		}
	return 0;
}

/* The generator runs a material's speed the machine cannot reach at the
 * nearest one it can; on the daemon's machine that would cut the plate at
 * a speed nobody chose. The job is refused instead, naming both. */
static int check_spindle_reaches(const plan_t *plan, const machine_t *m, const gcode_options_t *o, char *err,
				 size_t errsz)
{
	double rpm = o->spindle_rpm > 0 ? o->spindle_rpm : plan->spindle_rpm;
	if (!(rpm > 0) || !(m->spindle_max > 0) || (rpm >= m->spindle_min && rpm <= m->spindle_max))
		return 0;
	snprintf(err, errsz, "the job's spindle speed is %.0f rpm (%s), but machine '%s' reaches %.0f-%.0f rpm: set "
		 "[machine] profile to this machine's profile (the default is a controller at GRBL's defaults), or "
		 "[machine] spindle_rpm to a speed it reaches", rpm, o->spindle_rpm > 0 ? "[machine] spindle_rpm" :
		 plan->material, m->name, m->spindle_min, m->spindle_max);
	return -ERANGE;
}

int job_program_build(daemon_t *d, job_t *job, size_t first_pit, gcode_program_t *ret, char *err, size_t errsz)
{
	char path[PATH_MAX];
	int r = spool_path(d->cfg.spool_dir, job->id, SPOOL_PLAN, path, sizeof path);
	if (r < 0)
		return r;
	_cleanup_plan_ plan_t plan;
	plan_init(&plan);
	r = plan_load(&plan, path, err, errsz);
	if (r < 0)
		return r;
	/* The spool's plan is a file like any other: held to the material it
	 * names, as the command-line tools hold theirs. */
	r = plan_check_manufacturable(&plan, err, errsz);
	if (r >= 0)
		r = material_check_plan(&plan, err, errsz);
	if (r < 0)
		return r;
	machine_t machine;
	r = daemon_machine_profile(&d->cfg, &machine, err, errsz);
	if (r < 0)
		return r;
	r = check_plate_fits(&plan, &machine, err, errsz);
	if (r < 0)
		return r;
	gcode_options_t o;
	r = daemon_gcode_options(&d->cfg, &o, err, errsz);
	if (r < 0)
		return r;
	r = check_spindle_reaches(&plan, &machine, &o, err, errsz);
	if (r < 0)
		return r;
	o.first_pit = MIN(first_pit, plan.n_pits);
	/* A Modbus VFD is the daemon's to start and stop (session.c), so the
	 * program carries no M3/M5. */
	o.spindle = !session_drives_spindle(d);
	snprintf(o.job, sizeof o.job, "%u", job->id);
	r = gcode_generate(&plan, &machine, &o, ret, err, errsz);
	if (r < 0)
		return r;
	job->pits_total = plan.n_pits;
	return 0;
}
