/*
 * session_config.c — [machine] read into what the mill driver takes
 * (mill_config_set: driver, device, baud, ...) and the keys that are
 * pitmilld's own: the profile and the program's options (program.c), and
 * the session's policy (auto_resume, homing_timeout, a usb: device).
 *
 * The same parse serves the check before a configuration is taken (start,
 * reload: session_check_config) and the session that applies it, so a bad
 * value is refused before it reaches an accepted job.
 */
#include "daemon/session_internal.h"
#include "daemon/program.h"
#include "common/parse.h"

#include <stddef.h>
#include <string.h>

#define HOMING_TIMEOUT_DEFAULT_USEC (120 * 1000000ull)

/* The numbers among them: name, where, range, what it is. */
static const struct number_key {
	const char *key;
	size_t offset;
	double lo, hi;
	const char *what;
} number_keys[] = {
	{ "probe_thickness", offsetof(machine_policy_t, probe.thickness), 0.01, 100, "the touch plate's thickness, mm" },
	{ "probe_feed", offsetof(machine_policy_t, probe.feed), 1, 2000, "the touch-off's feed, mm/min" },
	{ "probe_travel", offsetof(machine_policy_t, probe.travel), 0.1, 500, "how far down the touch-off looks, mm" },
	{ "probe_retract", offsetof(machine_policy_t, probe.retract), 0, 100, "the rise after contact, mm" },
	{ "jog_feed", offsetof(machine_policy_t, jog_feed), 1, 50000, "a jog's feed when it names none, mm/min" },
};

static int policy_set(machine_policy_t *pol, const char *key, const char *value, char *msg, size_t msgsz)
{
	if (!strcmp(key, "auto_resume")) {
		if (parse_boolean(value, &pol->auto_resume) == 0)
			return 0;
		snprintf(msg, msgsz, "auto_resume = \"%s\" is not valid; allowed: yes (a job stopped by a lost "
			 "controller resumes by itself when it comes back with its position) or no", value);
		return -EINVAL;
	}
	if (!strcmp(key, "homing_timeout")) {
		uint64_t usec;
		if (parse_duration(value, &usec) == 0 && usec >= 1000000 && usec <= 3600 * 1000000ull) {
			pol->homing_timeout_usec = usec;
			return 0;
		}
		snprintf(msg, msgsz, "homing_timeout = \"%s\" is not valid; allowed: a duration 1s..1h (e.g. 120s, 5m)",
			 value);
		return -EINVAL;
	}
	for (size_t i = 0; i < ARRAY_SIZE(number_keys); i++) {
		const struct number_key *k = &number_keys[i];
		if (strcmp(key, k->key))
			continue;
		if (parse_real(value, k->lo, k->hi, (double *)((char *)pol + k->offset)) == 0)
			return 0;
		snprintf(msg, msgsz, "%s = \"%s\" is not valid; allowed: %s from %g to %g", key, value, k->what, k->lo,
			 k->hi);
		return -EINVAL;
	}
	return -ENOENT;
}

int machine_config(const daemon_config_t *cfg, mill_config_t *mc, bool *enabled, machine_policy_t *pol, char *err,
		   size_t errsz)
{
	mill_config_defaults(mc);
	*enabled = false;
	*pol = (machine_policy_t){ .homing_timeout_usec = HOMING_TIMEOUT_DEFAULT_USEC,
				   .probe = { .feed = 50, .travel = 25, .retract = 2 },
				   .jog_feed = 1000 };
	gcode_options_t program;
	int r = daemon_gcode_options(cfg, &program, err, errsz);
	if (r < 0)
		return r;
	for (size_t i = 0; i < cfg->machine.n; i++) {
		const config_pair_t *p = &cfg->machine.pairs[i];
		char msg[384];
		if (!strcmp(p->key, "profile") || daemon_gcode_key(&program, p->key, p->value, msg, sizeof msg) == 0)
			continue;
		if (!strcmp(p->key, "driver") && !strcmp(p->value, "none")) {
			*enabled = false;
			continue;
		}
		r = policy_set(pol, p->key, p->value, msg, sizeof msg);
		if (r == -ENOENT && (r = mill_config_set(mc, p->key, p->value, msg, sizeof msg)) == -ENOENT)
			snprintf(msg + strlen(msg), sizeof msg - strlen(msg),
				 "; pitmilld's own: profile, dialect, auto_resume, homing_timeout, probe_thickness, "
				 "probe_feed, probe_travel, probe_retract, jog_feed, and the program's "
				 "retract, safe_height, long_move, peck, dwell, plunge_feed, spindle_rpm");
		if (r < 0) {
			snprintf(err, errsz, "line %u: [machine] %s", p->line, msg);
			return -EINVAL;
		}
		if (!strcmp(p->key, "driver"))
			*enabled = true;
	}
	if (!strncmp(mc->device_buf, "usb:", 4)) {
		char why[160];
		if (usb_match_parse(mc->device_buf + 4, &pol->usb, why, sizeof why) < 0) {
			snprintf(err, errsz, "[machine] device = %s: %s; allowed: a tty path or usb:VID:PID[:SERIAL] "
				 "(hex, as `pitmill devices` prints them)", mc->device_buf, why);
			return -EINVAL;
		}
		pol->via_usb = true;
	}
	if (*enabled && !mc->device && !mc->device_buf[0]) {
		snprintf(err, errsz, "[machine] driver = %s needs a device", mc->driver);
		return -EINVAL;
	}
	return 0;
}

int session_check_config(const daemon_config_t *cfg, char *err, size_t errsz)
{
	mill_config_t mc;
	bool enabled;
	machine_policy_t pol;
	machine_t profile;
	int r = machine_config(cfg, &mc, &enabled, &pol, err, errsz);
	return r < 0 ? r : daemon_machine_profile(cfg, &profile, err, errsz);
}
