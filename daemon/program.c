/*
 * program.c — see program.h.
 */
#include "daemon/program.h"
#include "daemon/session.h"
#include "daemon/spool.h"
#include "common/macro.h"

#include <limits.h>
#include <string.h>

int daemon_machine_profile(const daemon_config_t *cfg, machine_t *ret, char *err, size_t errsz)
{
	machine_init_grbl_default(ret);
	for (size_t i = 0; i < cfg->machine.n; i++)
		if (!strcmp(cfg->machine.pairs[i].key, "profile"))
			return machine_load(ret, cfg->machine.pairs[i].value, err, errsz);
	return 0;
}

static int dialect(const daemon_config_t *cfg, gcode_dialect_t *ret, char *err, size_t errsz)
{
	*ret = GCODE_GRBL;
	for (size_t i = 0; i < cfg->machine.n; i++)
		if (!strcmp(cfg->machine.pairs[i].key, "dialect") &&
		    gcode_dialect_from_string(cfg->machine.pairs[i].value, ret) < 0) {
			snprintf(err, errsz, "[machine] dialect = \"%s\" is not valid; allowed: grbl, linuxcnc, mach3",
				 cfg->machine.pairs[i].value);
			return -EINVAL;
		}
	return 0;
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
	r = plan_check_manufacturable(&plan, err, errsz);
	if (r < 0)
		return r;
	machine_t machine;
	r = daemon_machine_profile(&d->cfg, &machine, err, errsz);
	if (r < 0)
		return r;
	gcode_options_t o;
	gcode_options_init(&o);
	r = dialect(&d->cfg, &o.dialect, err, errsz);
	if (r < 0)
		return r;
	o.first_pit = MIN(first_pit, plan.n_pits);
	/* A Modbus VFD is the daemon's to start and stop (session.c), so the
	 * program carries no M3/M5. */
	o.spindle = !session_drives_spindle(d);
	snprintf(o.job, sizeof o.job, "pitmill job %u", job->id);
	r = gcode_generate(&plan, &machine, &o, ret, err, errsz);
	if (r < 0)
		return r;
	job->pits_total = plan.n_pits;
	return 0;
}
