/*
 * mill.c — the public face of the mill drivers: configuration, dispatch to
 * the driver named by cfg->driver, and the event plumbing they share.
 *
 * Everything that differs between a GRBL board on a serial port and a file
 * written for offline milling lives behind `struct mill_ops`
 * (drivers/mill_driver.h); this file only picks the ops, keeps the status
 * and progress every event carries, and turns the daemon's [machine] keys
 * into a mill_config_t with an error message a person can act on.
 */
#include "drivers/mill_driver.h"
#include "drivers/serial.h"

#include "common/macro.h"
#include "common/parse.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <poll.h>
#include <stdarg.h>
#include <string.h>
#include <time.h>

static const struct mill_ops *const drivers[] = { &mill_grbl_ops, &mill_file_ops, &mill_linuxcnc_ops };

const char *mill_state_name(mill_state_t s)
{
	static const char *const names[] = {
		[MILL_OFFLINE] = "offline", [MILL_CONNECTING] = "connecting", [MILL_IDLE] = "idle",
		[MILL_RUN] = "run", [MILL_HOLD] = "hold", [MILL_ALARM] = "alarm",
		[MILL_HOMING] = "homing", [MILL_CHECK] = "check", [MILL_DOOR] = "door",
		[MILL_JOG] = "jog", [MILL_SLEEP] = "sleep",
	};
	return (unsigned)s < ARRAY_SIZE(names) && names[s] ? names[s] : "unknown";
}

void mill_config_defaults(mill_config_t *cfg)
{
	*cfg = (mill_config_t){
		.driver = "grbl",
		.device = NULL,
		.fd = -1,
		.baud = 115200,
		.dtr = MILL_DTR_KEEP,
		.protocol = MILL_STREAM_COUNTING,
		.check_first = true,
		.status_hz = 5,
		.stall_timeout_ms = 2000,
		.connect_timeout_ms = 2500,
		.soft_reset_on_connect = true,
	};
}

_printf_(3, 4) static int config_error(char *err, size_t errsz, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	if (err && errsz)
		vsnprintf(err, errsz, fmt, ap);
	va_end(ap);
	return -EINVAL;
}

/* A key that takes one of two words: 0 for `a`, 1 for `b`, else -EINVAL
 * with a message saying what each word does. */
static int either(const char *key, const char *value, const char *a, const char *a_does, const char *b,
		  const char *b_does, char *err, size_t errsz)
{
	if (!strcmp(value, a))
		return 0;
	if (!strcmp(value, b))
		return 1;
	return config_error(err, errsz, "%s = '%s': allowed are '%s' (%s) or '%s' (%s)", key, value, a, a_does, b, b_does);
}

/* "2", "2.5", "2s", "1500ms" -> milliseconds. */
static int parse_duration_ms(const char *v, unsigned *ret)
{
	char *end;
	errno = 0;
	double x = strtod(v, &end);
	if (errno || end == v || !isfinite(x) || x <= 0)
		return -EINVAL;
	double scale = 1000;
	if (!strcmp(end, "ms"))
		scale = 1;
	else if (*end && strcmp(end, "s"))
		return -EINVAL;
	double ms = x * scale;
	if (ms < 1 || ms > 3600e3)
		return -EINVAL;
	*ret = (unsigned)lround(ms);
	return 0;
}

int mill_config_set(mill_config_t *cfg, const char *key, const char *value, char *err, size_t errsz)
{
	if (!strcmp(key, "driver")) {
		for (size_t i = 0; i < ARRAY_SIZE(drivers); i++)
			if (!strcmp(value, drivers[i]->name)) {
				cfg->driver = drivers[i]->name;
				return 0;
			}
		return config_error(err, errsz, "driver = '%s': unknown mill driver (allowed: grbl, file, linuxcnc)", value);
	}
	if (!strcmp(key, "device")) {
		size_t n = strlen(value);
		if (n == 0 || n >= sizeof cfg->device_buf)
			return config_error(err, errsz, "device = '%s': expected a path of 1 to %zu characters",
					    value, sizeof cfg->device_buf - 1);
		memcpy(cfg->device_buf, value, n + 1);
		cfg->device = NULL;
		return 0;
	}
	if (!strcmp(key, "baud")) {
		uint64_t b;
		if (parse_unsigned(value, 10, 1, UINT_MAX, &b) < 0 || serial_baud_supported((unsigned)b) < 0)
			return config_error(err, errsz, "baud = '%s': not a supported baud rate (allowed: %s)",
					    value, serial_baud_list());
		cfg->baud = (unsigned)b;
		return 0;
	}
	if (!strcmp(key, "dtr")) {
		int low = either("dtr", value, "keep", "opening may reset the board", "low", "drop DTR/RTS after opening",
				 err, errsz);
		if (low < 0)
			return low;
		cfg->dtr = low ? MILL_DTR_LOW : MILL_DTR_KEEP;
		return 0;
	}
	if (!strcmp(key, "protocol")) {
		int response = either("protocol", value, "counting", "character counting", "response", "send-response",
				      err, errsz);
		if (response < 0)
			return response;
		cfg->protocol = response ? MILL_STREAM_RESPONSE : MILL_STREAM_COUNTING;
		return 0;
	}
	if (!strcmp(key, "check")) {
		if (parse_boolean(value, &cfg->check_first) < 0)
			return config_error(err, errsz, "check = '%s': expected yes or no (dry-run each program in check mode first)", value);
		return 0;
	}
	if (!strcmp(key, "status_hz")) {
		uint64_t hz;
		if (parse_unsigned(value, 10, 1, 5, &hz) < 0)
			return config_error(err, errsz, "status_hz = '%s': expected a whole number from 1 to 5 (GRBL should not be polled faster than 5 Hz)", value);
		cfg->status_hz = (unsigned)hz;
		return 0;
	}
	if (!strcmp(key, "stall_timeout")) {
		if (parse_duration_ms(value, &cfg->stall_timeout_ms) < 0)
			return config_error(err, errsz, "stall_timeout = '%s': expected a duration from 1ms to 3600s, e.g. '2', '2.5s' or '1500ms'", value);
		return 0;
	}
	config_error(err, errsz, "'%s' is not a [machine] setting of the mill (known: driver, device, baud, dtr, protocol, check, status_hz, stall_timeout)", key);
	return -ENOENT;
}

uint64_t mill_now_usec(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

void mill_emit_event(mill_t *m, mill_event_t *ev)
{
	ev->status = m->status;
	ev->lines_executed = m->lines_executed;
	if (!ev->text)
		ev->text = "";
	if (m->on_event)
		m->on_event(m->userdata, ev);
}

void mill_emit(mill_t *m, mill_event_kind_t kind, size_t line, int code, const char *text)
{
	mill_event_t ev = { .kind = kind, .line = line, .code = code, .text = text };
	mill_emit_event(m, &ev);
}

void mill_set_executed(mill_t *m, size_t executed)
{
	if (executed <= m->lines_executed)
		return;
	m->lines_executed = executed;
	mill_emit(m, MILL_EVENT_PROGRESS, 0, 0, NULL);
}

int mill_open(const mill_config_t *cfg, mill_event_fn on_event, void *userdata, mill_t **ret)
{
	const struct mill_ops *ops = NULL;
	const char *name = cfg->driver ? cfg->driver : "grbl";
	for (size_t i = 0; i < ARRAY_SIZE(drivers); i++)
		if (!strcmp(name, drivers[i]->name))
			ops = drivers[i];
	if (!ops)
		return -EINVAL;
	const char *device = cfg->device ? cfg->device : cfg->device_buf;
	if (!device[0] && cfg->fd < 0)
		return -EINVAL;

	mill_t *m = calloc(1, sizeof *m);
	if (!m)
		return -ENOMEM;
	m->device = strdup(device);
	if (!m->device) {
		free(m);
		return -ENOMEM;
	}
	m->ops = ops;
	m->cfg = *cfg;
	m->cfg.device = m->device;
	m->cfg.status_hz = CLAMP(cfg->status_hz, 1u, 5u);
	m->on_event = on_event;
	m->userdata = userdata;
	m->status = (mill_status_t){ .state = MILL_OFFLINE, .planner_blocks_free = -1, .rx_bytes_free = -1 };
	int r = ops->open(m);
	if (r < 0) {
		free(m->device);
		free(m);
		return r;
	}
	*ret = m;
	return 0;
}

void mill_close(mill_t *m)
{
	if (!m)
		return;
	m->ops->close(m);
	free(m->device);
	free(m);
}

int mill_fd(const mill_t *m) { return m->ops->fd(m); }
short mill_poll_events(const mill_t *m) { return m->ops->poll_events(m); }
uint64_t mill_next_deadline(const mill_t *m) { return m->ops->next_deadline(m); }
int mill_dispatch(mill_t *m, uint64_t now_usec) { return m->ops->dispatch(m, now_usec); }
int mill_poll_once(mill_t *m, int extra_fd, int timeout_ms)
{
	uint64_t now = mill_now_usec(), deadline = mill_next_deadline(m);
	if (deadline != UINT64_MAX)
		timeout_ms = deadline <= now ? 0 : (int)MIN((deadline - now + 999) / 1000, (uint64_t)MAX(timeout_ms, 0));
	struct pollfd p[2] = { { .fd = mill_fd(m), .events = mill_poll_events(m) }, { .fd = extra_fd, .events = POLLIN } };
	int n = poll(p, 2, timeout_ms);
	if (n < 0 && errno != EINTR)
		return negative_errno();
	int r = mill_dispatch(m, mill_now_usec());
	if (r < 0)
		return r;
	return n > 0 ? p[1].revents : 0;
}

const mill_status_t *mill_status(const mill_t *m) { return &m->status; }
const mill_info_t *mill_info(const mill_t *m) { return &m->info; }

int mill_start(mill_t *m, const char *const *lines, size_t n_lines)
{
	int r = m->ops->start(m, lines, n_lines);
	if (r >= 0)
		m->lines_executed = 0;
	return r;
}

int mill_hold(mill_t *m) { return m->ops->hold(m); }
int mill_resume(mill_t *m) { return m->ops->resume(m); }
int mill_cancel(mill_t *m) { return m->ops->cancel(m); }
int mill_home(mill_t *m) { return m->ops->command(m, "$H", MILL_REQUEST_HOME); }
int mill_unlock(mill_t *m) { return m->ops->command(m, "$X", MILL_REQUEST_UNLOCK); }
int mill_command(mill_t *m, const char *line) { return m->ops->command(m, line, MILL_REQUEST_COMMAND); }

int mill_jog(mill_t *m, const double target[3], unsigned axes_mask, bool relative, double feed_mm_min)
{
	return m->ops->jog ? m->ops->jog(m, target, axes_mask, relative, feed_mm_min) : -EOPNOTSUPP;
}

int mill_jog_cancel(mill_t *m) { return m->ops->jog_cancel ? m->ops->jog_cancel(m) : -EOPNOTSUPP; }

int mill_probe(mill_t *m, double max_travel_mm, double feed_mm_min, double retract_mm)
{
	return m->ops->probe ? m->ops->probe(m, max_travel_mm, feed_mm_min, retract_mm) : -EOPNOTSUPP;
}

int mill_set_work_zero(mill_t *m, unsigned axes_mask, const double value[3])
{
	return m->ops->set_work_zero ? m->ops->set_work_zero(m, axes_mask, value) : -EOPNOTSUPP;
}

int mill_spindle_stop(mill_t *m) { return m->ops->spindle_stop ? m->ops->spindle_stop(m) : -EOPNOTSUPP; }
