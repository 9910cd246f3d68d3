/*
 * spindle_config.c — the [spindle] section of pitmill.conf (docs/spindle.md).
 *
 * One table lists every key with its type, its range and where it lands
 * in spindle_config_t, so the parser, the error messages and the docs say
 * the same thing. spindle_config_set() judges one key on its own;
 * spindle_config_check() judges how they fit together once all are read.
 * Link settings left at 0 take the selected map's factory defaults.
 */
#include "drivers/spindle.h"
#include "drivers/usb.h"
#include "common/parse.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

typedef enum key_kind {
	KEY_UINT,      /* unsigned in [min, max] */
	KEY_DOUBLE,    /* finite double in [min, max] */
	KEY_STRING,    /* char[] of `max` bytes */
	KEY_DEVICE,    /* a tty path, or usb:VID:PID[:SERIAL] */
	KEY_MASK,      /* uint16_t bit mask, 1..0xFFFF */
	KEY_BOOL,      /* on/off, yes/no, true/false, 1/0 */
	KEY_DRIVER, KEY_MAP, KEY_TRANSPORT, KEY_PARITY, KEY_WRITE_MODE,
	KEY_REF,       /* SPACE:ADDRESS */
	KEY_SEQUENCE,  /* SPACE:ADDRESS=VALUE, ... */
} key_kind_t;

typedef struct key_def {
	const char *name;
	key_kind_t kind;
	size_t offset;
	double min, max;
	bool generic;  /* part of the generic map's description */
} key_def_t;

#define F(field) offsetof(spindle_config_t, field)
#define G(field) (offsetof(spindle_config_t, generic) + offsetof(vfd_map_t, field))

static const key_def_t keys[] = {
	{ "driver", KEY_DRIVER, F(driver), 0, 0, false },
	{ "map", KEY_MAP, F(map_name), 0, 0, false },
	{ "transport", KEY_TRANSPORT, F(transport), 0, 0, false },
	{ "device", KEY_DEVICE, F(device), 0, sizeof(((spindle_config_t *)0)->device), false },
	{ "baud", KEY_UINT, F(baud), 300, 1000000, false },
	{ "parity", KEY_PARITY, F(parity), 0, 0, false },
	{ "data_bits", KEY_UINT, F(data_bits), 7, 8, false },
	{ "stop_bits", KEY_UINT, F(stop_bits), 1, 2, false },
	{ "slave", KEY_UINT, F(slave), 1, 247, false },
	{ "host", KEY_STRING, F(host), 0, sizeof(((spindle_config_t *)0)->host), false },
	{ "port", KEY_UINT, F(port), 1, 65535, false },
	{ "rpm_per_hz", KEY_DOUBLE, F(rpm_per_hz), 0.01, 10000, false },
	{ "max_rpm", KEY_DOUBLE, F(max_rpm), 1, 200000, false },
	{ "max_hz", KEY_DOUBLE, F(max_hz), 1, 3000, false },
	{ "rated_current", KEY_DOUBLE, F(rated_current), 0.01, 10000, false },
	{ "at_speed_tolerance", KEY_DOUBLE, F(at_speed_tolerance), 0.1, 50, false },
	{ "settle_ms", KEY_UINT, F(settle_ms), 0, 60000, false },
	{ "at_speed_timeout_ms", KEY_UINT, F(at_speed_timeout_ms), 100, 600000, false },
	{ "poll_hz", KEY_DOUBLE, F(poll_hz), 0.5, 100, false },
	{ "retries", KEY_UINT, F(retries), 1, 20, false },
	{ "timeout_ms", KEY_UINT, F(timeout_ms), 10, 10000, false },
	{ "load_monitor", KEY_BOOL, F(load.enabled), 0, 0, false },
	{ "learn_plunges", KEY_UINT, F(load.learn_plunges), 1, 1000, false },
	{ "broken_fraction", KEY_DOUBLE, F(load.broken_fraction), 0.01, 0.95, false },
	{ "min_cut_rise", KEY_DOUBLE, F(load.min_rise), 0, 1000, false },
	{ "jam_factor", KEY_DOUBLE, F(load.jam_factor), 1.1, 100, false },
	{ "jam_current", KEY_DOUBLE, F(load.jam_current), 0, 10000, false },
	{ "jam_samples", KEY_UINT, F(load.jam_samples), 1, 100, false },
	/* the generic map */
	{ "run_command", KEY_SEQUENCE, G(run_forward), 0, 0, true },
	{ "stop_command", KEY_SEQUENCE, G(stop), 0, 0, true },
	{ "reset_command", KEY_SEQUENCE, G(reset_fault), 0, 0, true },
	{ "frequency_register", KEY_REF, G(frequency), 0, 0, true },
	{ "frequency_scale", KEY_DOUBLE, G(frequency_scale.per_unit), 0.001, 100000, true },
	{ "frequency_full_scale", KEY_DOUBLE, G(frequency_scale.full_scale), 1, 65535, true },
	{ "register_write", KEY_WRITE_MODE, G(write_multiple), 0, 0, true },
	{ "output_hz_register", KEY_REF, G(output_hz), 0, 0, true },
	{ "output_hz_scale", KEY_DOUBLE, G(output_hz_scale.per_unit), 0.001, 100000, true },
	{ "output_hz_full_scale", KEY_DOUBLE, G(output_hz_scale.full_scale), 1, 65535, true },
	{ "current_register", KEY_REF, G(current), 0, 0, true },
	{ "current_scale", KEY_DOUBLE, G(current_scale.per_unit), 0.001, 100000, true },
	{ "current_full_scale", KEY_DOUBLE, G(current_scale.full_scale), 1, 65535, true },
	{ "fault_register", KEY_REF, G(fault), 0, 0, true },
	{ "fault_mask", KEY_MASK, G(fault_mask), 0, 0, true },
	{ "fault_code_register", KEY_REF, G(fault_code), 0, 0, true },
};

void spindle_config_defaults(spindle_config_t *cfg)
{
	*cfg = (spindle_config_t){
		.driver = SPINDLE_DRIVER_NONE,
		.transport = SPINDLE_TRANSPORT_RTU,
		.data_bits = 8,
		.slave = 1,
		.port = 502,
		.at_speed_tolerance = 2.0,
		.settle_ms = 500,
		.at_speed_timeout_ms = 20000,
		.poll_hz = 10,
		.retries = 3,
		.timeout_ms = 250,
		.generic = {
			.name = "generic",
			.description = "generic Modbus drive",
			.fault_mask = 0xFFFF,
			.baud = 9600, .parity = 'N', .stop_bits = 1,
		},
	};
	spindle_load_config_defaults(&cfg->load);
}

static const char *const driver_names[] = { [SPINDLE_DRIVER_NONE] = "none", [SPINDLE_DRIVER_MODBUS] = "modbus" };
static const char *const transport_names[] = { [SPINDLE_TRANSPORT_RTU] = "rtu", [SPINDLE_TRANSPORT_TCP] = "tcp" };

static int choice(const char *value, const char *const *names, size_t n)
{
	for (size_t i = 0; i < n; i++)
		if (!strcasecmp(value, names[i]))
			return (int)i;
	return -1;
}

static int bad(char *err, size_t errsz, const key_def_t *k, const char *value, const char *allowed)
{
	snprintf(err, errsz, "[spindle] %s = '%s': %s", k->name, value, allowed);
	return -EINVAL;
}

static int set_number(const key_def_t *k, void *field, const char *value, char *err, size_t errsz)
{
	char allowed[96];
	double v;
	bool ok = parse_real(value, k->min, k->max, &v) == 0;
	if (k->kind == KEY_UINT) {
		snprintf(allowed, sizeof allowed, "expected a whole number from %.0f to %.0f", k->min, k->max);
		if (!ok || v != floor(v))
			return bad(err, errsz, k, value, allowed);
		*(unsigned *)field = (unsigned)v;
		return 0;
	}
	snprintf(allowed, sizeof allowed, "expected a number from %g to %g", k->min, k->max);
	if (!ok)
		return bad(err, errsz, k, value, allowed);
	*(double *)field = v;
	return 0;
}

int spindle_config_set(spindle_config_t *cfg, const char *key, const char *value, char *err, size_t errsz)
{
	const key_def_t *k = NULL;
	for (size_t i = 0; i < ARRAY_SIZE(keys); i++)
		if (!strcmp(keys[i].name, key))
			k = &keys[i];
	if (!k) {
		snprintf(err, errsz, "[spindle] unknown key '%s' (see docs/spindle.md for the keys)", key);
		return -EINVAL;
	}
	void *field = (char *)cfg + k->offset;
	int c;
	char why[192];

	switch (k->kind) {
	case KEY_UINT:
	case KEY_DOUBLE:
		if (set_number(k, field, value, err, errsz) < 0)
			return -EINVAL;
		break;
	case KEY_DEVICE:
	case KEY_STRING:
		if (k->kind == KEY_DEVICE && !strncmp(value, "usb:", 4) &&
		    usb_match_parse(value + 4, &(usb_match_t){ 0 }, why, sizeof why) < 0)
			return bad(err, errsz, k, value, why);
		if (!*value || strlen(value) >= (size_t)k->max)
			return bad(err, errsz, k, value, "expected a non-empty value shorter than 256 characters");
		strcpy(field, value);
		break;
	case KEY_MASK: {
		uint64_t m;
		if (parse_unsigned(value, 0, 1, 0xFFFF, &m) < 0)
			return bad(err, errsz, k, value, "expected a bit mask from 0x0001 to 0xFFFF");
		*(uint16_t *)field = (uint16_t)m;
		break;
	}
	case KEY_BOOL:
		if (parse_boolean(value, field) < 0)
			return bad(err, errsz, k, value, "expected on or off");
		break;
	case KEY_DRIVER:
		c = choice(value, driver_names, ARRAY_SIZE(driver_names));
		if (c < 0)
			return bad(err, errsz, k, value, "expected none or modbus");
		cfg->driver = (spindle_driver_t)c;
		break;
	case KEY_TRANSPORT:
		c = choice(value, transport_names, ARRAY_SIZE(transport_names));
		if (c < 0)
			return bad(err, errsz, k, value, "expected rtu or tcp");
		cfg->transport = (spindle_transport_t)c;
		break;
	case KEY_MAP: {
		const vfd_map_t *m = vfd_map_builtin(value);
		if (!m && strcasecmp(value, "generic"))
			return bad(err, errsz, k, value, "expected gs2, wj200, vfs11, hy-gt or generic");
		snprintf(cfg->map_name, sizeof cfg->map_name, "%s", m ? m->name : "generic");
		break;
	}
	case KEY_PARITY:
		c = choice(value, (const char *const[]){ "N", "E", "O", "none", "even", "odd" }, 6);
		if (c < 0)
			return bad(err, errsz, k, value, "expected none, even or odd (or N, E, O)");
		cfg->parity = "NEO"[c % 3];
		break;
	case KEY_WRITE_MODE:
		c = choice(value, (const char *const[]){ "single", "multiple" }, 2);
		if (c < 0)
			return bad(err, errsz, k, value, "expected single (FC 6) or multiple (FC 16)");
		cfg->generic.write_multiple = c == 1;
		break;
	case KEY_REF:
		if (vfd_ref_parse(value, field) < 0)
			return bad(err, errsz, k, value,
				   "expected SPACE:ADDRESS with SPACE hr, ir, coil or di and ADDRESS 0..0xFFFF, e.g. hr:0x2103");
		break;
	case KEY_SEQUENCE:
		if (vfd_sequence_parse(value, field, why, sizeof why) < 0)
			return bad(err, errsz, k, value, why);
		break;
	}
	if (k->generic && !cfg->generic_key_set)
		cfg->generic_key_set = k->name;
	return 0;
}

const vfd_map_t *spindle_config_map(const spindle_config_t *cfg)
{
	if (!strcmp(cfg->map_name, "generic"))
		return &cfg->generic;
	return vfd_map_builtin(cfg->map_name);
}

/* Exactly one of a scale's two forms. */
static int check_scale(const char *what, vfd_scale_t s, char *err, size_t errsz)
{
	if ((s.per_unit > 0) == (s.full_scale > 0)) {
		snprintf(err, errsz, "[spindle] map = generic: set exactly one of %s_scale and %s_full_scale", what, what);
		return -EINVAL;
	}
	return 0;
}

static int check_generic(const vfd_map_t *m, char *err, size_t errsz)
{
	static const char *const need = "[spindle] map = generic needs %s (see docs/spindle.md, \"The generic map\")";
	if (m->run_forward.n == 0)
		return snprintf(err, errsz, need, "run_command"), -EINVAL;
	if (m->stop.n == 0)
		return snprintf(err, errsz, need, "stop_command"), -EINVAL;
	if (m->frequency.space != VFD_HOLDING)
		return snprintf(err, errsz, "[spindle] map = generic needs frequency_register, a holding register (hr:...)"), -EINVAL;
	if (m->output_hz.space == VFD_NONE)
		return snprintf(err, errsz, need, "output_hz_register"), -EINVAL;
	if (m->output_hz.space == VFD_COIL || m->output_hz.space == VFD_DISCRETE ||
	    m->current.space == VFD_COIL || m->current.space == VFD_DISCRETE)
		return snprintf(err, errsz, "[spindle] output_hz_register and current_register must be registers (hr: or ir:), not bits"), -EINVAL;
	if (m->fault_code.space == VFD_COIL || m->fault_code.space == VFD_DISCRETE)
		return snprintf(err, errsz, "[spindle] fault_code_register must be a register (hr: or ir:)"), -EINVAL;
	int r = check_scale("frequency", m->frequency_scale, err, errsz);
	if (r == 0)
		r = check_scale("output_hz", m->output_hz_scale, err, errsz);
	if (r == 0 && m->current.space != VFD_NONE)
		r = check_scale("current", m->current_scale, err, errsz);
	return r;
}

double spindle_config_rpm_per_hz(const spindle_config_t *cfg)
{
	if (cfg->rpm_per_hz > 0)
		return cfg->rpm_per_hz;
	return cfg->max_rpm > 0 && cfg->max_hz > 0 ? cfg->max_rpm / cfg->max_hz : 0;
}

double spindle_config_max_hz(const spindle_config_t *cfg)
{
	if (cfg->max_hz > 0)
		return cfg->max_hz;
	return cfg->max_rpm > 0 && cfg->rpm_per_hz > 0 ? cfg->max_rpm / cfg->rpm_per_hz : 0;
}

int spindle_config_check(const spindle_config_t *cfg, char *err, size_t errsz)
{
	if (cfg->driver == SPINDLE_DRIVER_NONE)
		return 0;
	if (!cfg->map_name[0]) {
		snprintf(err, errsz, "[spindle] driver = modbus needs map (gs2, wj200, vfs11, hy-gt or generic)");
		return -EINVAL;
	}
	const vfd_map_t *m = spindle_config_map(cfg);
	if (m != &cfg->generic && cfg->generic_key_set) {
		snprintf(err, errsz, "[spindle] %s describes a generic map, but map = %s (use map = generic, or remove it)",
			 cfg->generic_key_set, cfg->map_name);
		return -EINVAL;
	}
	if (m == &cfg->generic) {
		int r = check_generic(m, err, errsz);
		if (r < 0)
			return r;
	}
	if (cfg->transport == SPINDLE_TRANSPORT_RTU && !cfg->device[0]) {
		snprintf(err, errsz, "[spindle] transport = rtu needs device (the RS-485 adapter's tty, e.g. /dev/ttyUSB0)");
		return -EINVAL;
	}
	if (cfg->transport == SPINDLE_TRANSPORT_TCP && !cfg->host[0]) {
		snprintf(err, errsz, "[spindle] transport = tcp needs host (the drive's or gateway's address)");
		return -EINVAL;
	}
	double rph = spindle_config_rpm_per_hz(cfg);
	if (rph <= 0) {
		snprintf(err, errsz, "[spindle] set rpm_per_hz, or max_rpm and max_hz, so rpm can be turned into Hz");
		return -EINVAL;
	}
	if (cfg->rpm_per_hz > 0 && cfg->max_rpm > 0 && cfg->max_hz > 0 &&
	    fabs(cfg->max_rpm / cfg->max_hz - cfg->rpm_per_hz) > 0.01 * cfg->rpm_per_hz) {
		snprintf(err, errsz, "[spindle] rpm_per_hz = %g disagrees with max_rpm / max_hz = %g / %g = %g (set two of the three)",
			 cfg->rpm_per_hz, cfg->max_rpm, cfg->max_hz, cfg->max_rpm / cfg->max_hz);
		return -EINVAL;
	}
	if ((m->frequency_scale.full_scale > 0 || m->output_hz_scale.full_scale > 0) && spindle_config_max_hz(cfg) <= 0) {
		snprintf(err, errsz, "[spindle] map = %s scales frequency to the drive's maximum: set max_hz (or max_rpm)",
			 m->name);
		return -EINVAL;
	}
	if (m->current.space != VFD_NONE && m->current_scale.full_scale > 0 && cfg->rated_current <= 0) {
		snprintf(err, errsz, "[spindle] map = %s reports current in %% of the drive's rating: set rated_current (A)",
			 m->name);
		return -EINVAL;
	}
	if (cfg->settle_ms >= cfg->at_speed_timeout_ms) {
		snprintf(err, errsz, "[spindle] settle_ms = %u must be shorter than at_speed_timeout_ms = %u",
			 cfg->settle_ms, cfg->at_speed_timeout_ms);
		return -EINVAL;
	}
	return 0;
}
