/*
 * settings.c — pitmill-sim's EEPROM: the $$ settings and the coordinate data
 * ($# — G54..G59, G28, G30), kept in a state file so they survive restarts
 * like a real board's do.
 *
 * The settings are GRBL 1.1's own list ($0–$6, $10–$13, $20–$27, $30–$32,
 * $100–$102, $110–$112, $120–$122, $130–$132) with GRBL's validation: a
 * negative value is error:4, a step pulse under 3 µs error:6, soft limits
 * without homing error:10, an unknown number error:3. The defaults are those
 * of a small desktop mill rather than GRBL's very slow generic ones, so the
 * simulated times look like a real pit job.
 *
 * The state file is text, one `$N=value` or `G54=x,y,z` per line, written
 * atomically after every change.
 */
#include "drivers/sim/sim.h"
#include "drivers/grbl.h"

#include "common/fileio.h"
#include "common/macro.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static const struct { int id; double value; } defaults[] = {
	{ 0, 10 }, { 1, 25 }, { 2, 0 }, { 3, 0 }, { 4, 0 }, { 5, 0 }, { 6, 0 },
	{ 10, 1 }, { 11, 0.010 }, { 12, 0.002 }, { 13, 0 },
	{ 20, 0 }, { 21, 0 }, { 22, 0 }, { 23, 0 }, { 24, 25 }, { 25, 500 }, { 26, 250 }, { 27, 1 },
	{ 30, 24000 }, { 31, 0 }, { 32, 0 },
	{ 100, 250 }, { 101, 250 }, { 102, 250 },
	{ 110, 3000 }, { 111, 3000 }, { 112, 1000 },
	{ 120, 200 }, { 121, 200 }, { 122, 100 },
	{ 130, 300 }, { 131, 300 }, { 132, 80 },
};

static const char *const coord_names[] = { "G54", "G55", "G56", "G57", "G58", "G59", "G28", "G30" };

bool sim_setting_exists(int id)
{
	for (size_t i = 0; i < ARRAY_SIZE(defaults); i++)
		if (defaults[i].id == id)
			return true;
	return false;
}

void sim_settings_defaults(sim_t *sim)
{
	for (size_t i = 0; i < ARRAY_SIZE(defaults); i++)
		sim->setting[defaults[i].id] = defaults[i].value;
	memset(sim->coord, 0, sizeof sim->coord);
	memset(sim->g28, 0, sizeof sim->g28);
	memset(sim->g30, 0, sizeof sim->g30);
}

static double *coord_slot(sim_t *sim, int i)
{
	return i < 6 ? sim->coord[i] : i == 6 ? sim->g28 : sim->g30;
}

int sim_setting_set(sim_t *sim, int id, double value)
{
	if (!sim_setting_exists(id))
		return GRBL_ERR_INVALID_STATEMENT;
	if (value < 0)
		return GRBL_ERR_NEGATIVE_VALUE;
	if (id == 0 && value < 3)
		return GRBL_ERR_SETTING_STEP_PULSE_MIN;
	if (id == 20 && value != 0 && sim->setting[22] == 0)
		return GRBL_ERR_SOFT_LIMIT_ERROR;
	if (id < 100 && id != 11 && id != 12 && id != 24 && id != 25 && id != 27)
		value = trunc(value);  /* integer settings, as GRBL stores them */
	if (id >= 100 && id <= 122 && value <= 0)
		return GRBL_ERR_NEGATIVE_VALUE;
	sim->setting[id] = value;
	if (id == 22 && value == 0)
		sim->setting[20] = 0;
	return 0;
}

void sim_report_settings(sim_t *sim)
{
	for (size_t i = 0; i < ARRAY_SIZE(defaults); i++) {
		int id = defaults[i].id;
		double v = sim->setting[id];
		if (v == trunc(v) && id < 100 && id != 11 && id != 12)
			sim_printf(sim, "$%d=%d\r\n", id, (int)v);
		else
			sim_printf(sim, "$%d=%.3f\r\n", id, v);
	}
}

void sim_report_offsets(sim_t *sim)
{
	for (int i = 0; i < 8; i++) {
		const double *c = coord_slot(sim, i);
		sim_printf(sim, "[%s:%.3f,%.3f,%.3f]\r\n", coord_names[i], c[0], c[1], c[2]);
	}
	sim_printf(sim, "[G92:%.3f,%.3f,%.3f]\r\n[TLO:0.000]\r\n[PRB:%.3f,%.3f,%.3f:%d]\r\n",
		   sim->g92[0], sim->g92[1], sim->g92[2], sim->probe_pos[0], sim->probe_pos[1], sim->probe_pos[2],
		   sim->probe_ok ? 1 : 0);
}

int sim_settings_save(const sim_t *sim)
{
	if (!sim->state_path)
		return 0;
	char buf[4096];
	size_t n = (size_t)snprintf(buf, sizeof buf, "# pitmill-sim state: GRBL settings and coordinate data\n");
	for (size_t i = 0; i < ARRAY_SIZE(defaults) && n < sizeof buf; i++)
		n += (size_t)snprintf(buf + n, sizeof buf - n, "$%d=%.6g\n", defaults[i].id, sim->setting[defaults[i].id]);
	for (int i = 0; i < 8 && n < sizeof buf; i++) {
		const double *c = coord_slot((sim_t *)sim, i);
		n += (size_t)snprintf(buf + n, sizeof buf - n, "%s=%.4f,%.4f,%.4f\n", coord_names[i], c[0], c[1], c[2]);
	}
	if (n >= sizeof buf)
		return -ENOBUFS;
	return write_file_atomic(sim->state_path, buf, n, 0644);
}

static int parse_state_line(sim_t *sim, char *line)
{
	int id;
	double v, c[3];
	char extra;
	if (line[0] == '$') {
		if (sscanf(line, "$%d=%lf %c", &id, &v, &extra) != 2 || !sim_setting_exists(id) || v < 0)
			return -EINVAL;
		sim->setting[id] = v;
		return 0;
	}
	for (int i = 0; i < 8; i++) {
		size_t n = strlen(coord_names[i]);
		if (strncmp(line, coord_names[i], n) || line[n] != '=')
			continue;
		if (sscanf(line + n + 1, "%lf,%lf,%lf %c", &c[0], &c[1], &c[2], &extra) != 3)
			return -EINVAL;
		memcpy(coord_slot(sim, i), c, sizeof c);
		return 0;
	}
	return -EINVAL;
}

int sim_settings_load(sim_t *sim, const char *path, char *err, size_t errsz)
{
	sim->state_path = path;
	_cleanup_free_ char *text = NULL;
	int r = read_file_full(path, 1 << 16, &text, NULL);
	if (r == -ENOENT)
		return sim_settings_save(sim);
	if (r < 0) {
		snprintf(err, errsz, "cannot read the state file %s: %s", path, strerror(-r));
		return r;
	}
	int lineno = 0;
	for (char *rest = text, *line; (line = strsep(&rest, "\n"));) {
		lineno++;
		if (line[0] == '#' || line[0] == 0)
			continue;
		if (parse_state_line(sim, line) < 0) {
			snprintf(err, errsz, "%s:%d: '%s' is not a setting ($N=value with a known N >= 0) "
				 "nor coordinate data (G54..G59, G28, G30 = x,y,z); fix or delete the file",
				 path, lineno, line);
			return -EINVAL;
		}
	}
	return 0;
}
