/*
 * spindle.c — the Modbus VFD driver of spindle.h: one worker thread that
 * owns the libmodbus context, and an eventfd that carries its events back
 * to the caller's loop.
 *
 * Threads. The caller's calls take `lock` only to record a request (run at
 * so many Hz, stop, reset, cutting) and signal `wake`; the worker takes a
 * copy, releases the lock and does the slow Modbus work unlocked, then
 * publishes the status snapshot under the lock and posts events through an
 * event_queue (drivers/event_queue.h), whose eventfd is spindle_fd(). No libmodbus call ever runs in the caller's thread, and the
 * worker never calls back into the caller.
 *
 * The worker's cycle, every 1/poll_hz seconds or as soon as a request
 * arrives:
 *   1. if the link is down, reconnect; while COMM_LOST, the first write on
 *      a new link is a stop, and only its success is COMM_RESTORED;
 *   2. write what is pending (frequency then run, or stop, or fault reset);
 *   3. read the feedback registers (output Hz, current, fault), coalesced
 *      into as few requests as their addresses allow (the GS2's status
 *      block is one read);
 *   4. judge: fault, at speed, stopped, load (spindle_load.c).
 * A failed transaction is retried with exponential backoff (50 ms, doubling,
 * at most 2 s); `retries` failures in a row are COMM_LOST. Writes that
 * failed stay pending and are retried, except that a lost link cancels a
 * pending run: the daemon restarts the spindle itself once it is back.
 */
#include "drivers/spindle.h"

#include "common/log.h"
#include "drivers/event_queue.h"
#include "drivers/usb.h"

#include <math.h>
#include <modbus.h>
#include <poll.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#define BACKOFF_FIRST_MS 50
#define BACKOFF_MAX_MS 2000
/* Below this output frequency the motor counts as stopped. */
#define STOPPED_HZ 0.5
/* Feedback registers closer than this share one read request. */
#define READ_SPAN_MAX 32
#define READ_BLOCKS_MAX 4

typedef struct read_block {
	vfd_space_t space;
	uint16_t start, count;
	uint16_t values[READ_SPAN_MAX];
} read_block_t;

/* What the caller wants, written under the lock. */
typedef struct request {
	bool run;            /* the last command was start (true) or stop */
	double hz;
	bool run_changed;    /* start or stop since the worker last looked */
	bool reset;
	bool cutting;
	bool quit;
} request_t;

struct spindle {
	spindle_config_t cfg;
	vfd_map_t map;
	double rpm_per_hz, max_hz;
	spindle_event_fn on_event;
	void *userdata;
	event_queue_t events;

	pthread_t thread;
	bool thread_started;
	pthread_mutex_t lock;
	pthread_cond_t wake;
	/* under lock */
	request_t req;
	spindle_status_t status;
	bool link_lost;

	/* the worker's own */
	modbus_t *mb;             /* NULL while not connected */
	bool usb_device;          /* device = usb:VID:PID[:SERIAL] */
	usb_match_t usb;
	bool connected;
	bool comm_lost;
	unsigned failures;
	char link_error[160];     /* why the last transaction failed */
	read_block_t blocks[READ_BLOCKS_MAX];
	size_t n_blocks;
	bool want_run;
	double want_hz;
	bool write_run, write_stop, write_reset;
	bool awaiting_speed, at_speed_timed_out, reached_speed, awaiting_stop;
	uint64_t run_since_usec, in_tolerance_since_usec;
	bool fault_active;
	spindle_load_t load;
	bool cutting;
	spindle_status_t snap;   /* the worker's copy, published after each cycle */
};

static uint64_t now_usec(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

const char *spindle_event_name(spindle_event_kind_t kind)
{
	static const char *const names[] = {
		[SPINDLE_EVENT_AT_SPEED] = "at-speed", [SPINDLE_EVENT_AT_SPEED_TIMEOUT] = "at-speed-timeout",
		[SPINDLE_EVENT_FAULT] = "fault", [SPINDLE_EVENT_COMM_LOST] = "comm-lost",
		[SPINDLE_EVENT_COMM_RESTORED] = "comm-restored", [SPINDLE_EVENT_BROKEN_BIT] = "broken-bit",
		[SPINDLE_EVENT_JAM] = "jam", [SPINDLE_EVENT_STOPPED] = "stopped",
	};
	return (unsigned)kind < ARRAY_SIZE(names) ? names[kind] : "unknown";
}

/* ------------------------------------------------------------ events */

static void publish(spindle_t *sp)
{
	pthread_mutex_lock(&sp->lock);
	sp->status = sp->snap;
	sp->link_lost = sp->comm_lost;
	pthread_mutex_unlock(&sp->lock);
}

/* Worker: queues an event carrying the current snapshot and wakes the caller. */
static void post_event(spindle_t *sp, spindle_event_kind_t kind, int code, const char *fmt, ...) _printf_(4, 5);
static void post_event(spindle_t *sp, spindle_event_kind_t kind, int code, const char *fmt, ...)
{
	spindle_event_t ev = { .kind = kind, .code = code, .status = sp->snap };
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(ev.text, sizeof ev.text, fmt, ap);
	va_end(ap);
	log_debug("spindle: %s: %s", spindle_event_name(kind), ev.text);
	/* the caller must never see an event before the state it announces */
	publish(sp);
	int r = event_queue_post(&sp->events, &ev);
	if (r < 0)
		log_error(r, "spindle: event %s lost: %s", spindle_event_name(kind), strerror(-r));
}

int spindle_dispatch(spindle_t *sp)
{
	_cleanup_free_ spindle_event_t *q = NULL;
	int n = event_queue_take(&sp->events, (void **)&q);
	for (int i = 0; i < n; i++)
		sp->on_event(sp->userdata, &q[i]);
	return n;
}

/* ------------------------------------------------------------ link */

/* The context is made anew for every connection, so that a `usb:` device
 * is looked up again after the adapter was unplugged and got a new tty. */
static void disconnect(spindle_t *sp)
{
	if (sp->mb) {
		if (sp->connected)
			modbus_close(sp->mb);
		modbus_free(sp->mb);
	}
	sp->mb = NULL;
	sp->connected = false;
}

/* Counts one failed transaction; the `retries`-th in a row loses the link.
 * `detail` says why (NULL: libmodbus's text for errno). */
static void transaction_failed(spindle_t *sp, const char *what, const char *detail)
{
	int e = errno > 0 ? errno : EIO;
	sp->failures++;
	sp->snap.comm_ok = false;
	snprintf(sp->link_error, sizeof sp->link_error, "%s", detail ? detail : modbus_strerror(e));
	log_debug("spindle: %s failed (%u in a row): %s", what, sp->failures, sp->link_error);
	if (sp->cfg.transport == SPINDLE_TRANSPORT_TCP || e == EIO || e == ENXIO || e == ENODEV || e == EBADF)
		disconnect(sp); /* a TCP peer that failed once is reconnected; a vanished tty reopened */
	else if (sp->connected)
		modbus_flush(sp->mb);
	if (sp->failures < sp->cfg.retries || sp->comm_lost)
		return;
	sp->comm_lost = true;
	disconnect(sp);
	/* Whatever was wanted, the spindle is to be stopped when the link returns. */
	sp->want_run = sp->write_run = false;
	sp->write_stop = true;
	sp->awaiting_speed = sp->reached_speed = sp->awaiting_stop = false;
	sp->snap.running = false;
	sp->snap.at_speed = false;
	post_event(sp, SPINDLE_EVENT_COMM_LOST, e, "no answer from the %s drive after %u tries: %s (%s %s)",
		   sp->map.name, sp->failures, sp->link_error,
		   sp->cfg.transport == SPINDLE_TRANSPORT_TCP ? "tcp" : "rtu",
		   sp->cfg.transport == SPINDLE_TRANSPORT_TCP ? sp->cfg.host : sp->cfg.device);
}

static void transaction_ok(spindle_t *sp)
{
	sp->failures = 0;
	sp->snap.comm_ok = true;
}

static modbus_t *new_context(const spindle_config_t *cfg, const vfd_map_t *map, const char *device)
{
	modbus_t *mb;
	if (cfg->transport == SPINDLE_TRANSPORT_TCP) {
		char port[8];
		snprintf(port, sizeof port, "%u", cfg->port);
		mb = modbus_new_tcp_pi(cfg->host, port);
	} else
		mb = modbus_new_rtu(device, (int)(cfg->baud ? cfg->baud : map->baud),
				    cfg->parity ? cfg->parity : map->parity, (int)cfg->data_bits,
				    (int)(cfg->stop_bits ? cfg->stop_bits : map->stop_bits));
	if (!mb)
		return NULL;
	modbus_set_slave(mb, (int)cfg->slave);
	modbus_set_response_timeout(mb, cfg->timeout_ms / 1000, cfg->timeout_ms % 1000 * 1000);
	modbus_set_byte_timeout(mb, cfg->timeout_ms / 1000, cfg->timeout_ms % 1000 * 1000);
	return mb;
}

static int ensure_connected(spindle_t *sp)
{
	if (sp->connected)
		return 0;
	const char *device = sp->cfg.device;
	char tty[64], err[160];
	if (sp->usb_device) {
		if (usb_find_tty(NULL, false, &sp->usb, tty, sizeof tty, err, sizeof err) < 0) {
			errno = ENODEV;
			transaction_failed(sp, "find the drive's USB adapter", err);
			return -ENODEV;
		}
		device = tty;
	}
	if (!sp->mb)
		sp->mb = new_context(&sp->cfg, &sp->map, device);
	if (!sp->mb || modbus_connect(sp->mb) < 0) {
		transaction_failed(sp, "connect", NULL);
		disconnect(sp);
		return -EIO;
	}
	sp->connected = true;
	return 0;
}

static int write_one(spindle_t *sp, vfd_write_t w)
{
	int r;
	if (w.ref.space == VFD_COIL)
		r = modbus_write_bit(sp->mb, w.ref.addr, w.value);
	else if (sp->map.write_multiple)
		r = modbus_write_registers(sp->mb, w.ref.addr, 1, &w.value);
	else
		r = modbus_write_register(sp->mb, w.ref.addr, w.value);
	if (r < 0) {
		char where[24];
		char what[48];
		snprintf(what, sizeof what, "write %s", vfd_ref_format(w.ref, where, sizeof where));
		transaction_failed(sp, what, NULL);
		return -EIO;
	}
	transaction_ok(sp);
	return 0;
}

static int write_sequence(spindle_t *sp, const vfd_sequence_t *seq)
{
	for (unsigned i = 0; i < seq->n; i++) {
		int r = write_one(sp, seq->writes[i]);
		if (r < 0)
			return r;
	}
	return 0;
}

static int write_frequency(spindle_t *sp, double hz)
{
	double raw = round(vfd_scale_to_raw(sp->map.frequency_scale, hz, sp->max_hz));
	return write_one(sp, (vfd_write_t){ sp->map.frequency, (uint16_t)CLAMP(raw, 0, 65535) });
}

/* ------------------------------------------------------------ feedback */

/* Adds `ref` to the read plan, growing a block of its space when the span allows. */
static void plan_read(spindle_t *sp, vfd_ref_t ref)
{
	if (ref.space == VFD_NONE)
		return;
	for (size_t i = 0; i < sp->n_blocks; i++) {
		read_block_t *b = &sp->blocks[i];
		unsigned lo = MIN(b->start, ref.addr), hi = MAX(b->start + b->count - 1u, ref.addr);
		if (b->space == ref.space && hi - lo < READ_SPAN_MAX) {
			b->start = (uint16_t)lo;
			b->count = (uint16_t)(hi - lo + 1);
			return;
		}
	}
	sp->blocks[sp->n_blocks++] = (read_block_t){ .space = ref.space, .start = ref.addr, .count = 1 };
}

static uint16_t block_value(const spindle_t *sp, vfd_ref_t ref)
{
	for (size_t i = 0; i < sp->n_blocks; i++) {
		const read_block_t *b = &sp->blocks[i];
		if (b->space == ref.space && ref.addr >= b->start && ref.addr < b->start + b->count)
			return b->values[ref.addr - b->start];
	}
	return 0;
}

static int read_block(spindle_t *sp, read_block_t *b)
{
	uint8_t bits[READ_SPAN_MAX];
	int r;
	switch (b->space) {
	case VFD_HOLDING:
		r = modbus_read_registers(sp->mb, b->start, b->count, b->values);
		break;
	case VFD_INPUT:
		r = modbus_read_input_registers(sp->mb, b->start, b->count, b->values);
		break;
	case VFD_COIL:
	case VFD_DISCRETE:
		r = (b->space == VFD_COIL ? modbus_read_bits : modbus_read_input_bits)(sp->mb, b->start, b->count, bits);
		for (int i = 0; r > 0 && i < b->count; i++)
			b->values[i] = bits[i];
		break;
	default:
		return 0;
	}
	if (r < 0) {
		char where[24];
		char what[48];
		snprintf(what, sizeof what, "read %s", vfd_ref_format((vfd_ref_t){ b->space, b->start }, where, sizeof where));
		transaction_failed(sp, what, NULL);
		return -EIO;
	}
	transaction_ok(sp);
	return 0;
}

static int read_feedback(spindle_t *sp)
{
	for (size_t i = 0; i < sp->n_blocks; i++) {
		int r = read_block(sp, &sp->blocks[i]);
		if (r < 0)
			return r;
	}
	const vfd_map_t *m = &sp->map;
	spindle_status_t *s = &sp->snap;
	s->output_hz = vfd_scale_from_raw(m->output_hz_scale, block_value(sp, m->output_hz), sp->max_hz);
	s->output_rpm = s->output_hz * sp->rpm_per_hz;
	if (m->current.space != VFD_NONE)
		s->current_a = vfd_scale_from_raw(m->current_scale, block_value(sp, m->current), sp->cfg.rated_current);
	int fault = 0;
	if (m->fault.space != VFD_NONE && (block_value(sp, m->fault) & m->fault_mask)) {
		fault = m->fault_code.space != VFD_NONE ? block_value(sp, m->fault_code)
							: block_value(sp, m->fault) & m->fault_mask;
		if (fault == 0)
			fault = -1; /* tripped, but the code register says 0 */
	}
	s->fault_code = fault;
	return 0;
}

/* ------------------------------------------------------------ judging */

static void judge_fault(spindle_t *sp)
{
	int code = sp->snap.fault_code;
	if (code == 0) {
		sp->fault_active = false;
		return;
	}
	if (sp->fault_active)
		return;
	sp->fault_active = true;
	/* A tripped drive has already let the motor coast; clear the run
	 * command so that resetting the trip cannot restart it. */
	sp->want_run = sp->write_run = false;
	sp->write_stop = true;
	sp->awaiting_speed = sp->reached_speed = false;
	sp->snap.running = false;
	sp->snap.at_speed = false;
	post_event(sp, SPINDLE_EVENT_FAULT, code, "the %s drive tripped: fault code %d%s", sp->map.name, code,
		   code < 0 ? " (no code reported)" : " (see the drive manual's fault table)");
}

/* At speed: output within tolerance of the command, continuously for settle_ms. */
static void judge_speed(spindle_t *sp, uint64_t now)
{
	spindle_status_t *s = &sp->snap;
	if (sp->awaiting_stop && s->output_hz < STOPPED_HZ) {
		sp->awaiting_stop = false;
		post_event(sp, SPINDLE_EVENT_STOPPED, 0, "the spindle has stopped");
	}
	if (!sp->want_run)
		return;
	double tolerance = MAX(s->commanded_hz * sp->cfg.at_speed_tolerance / 100.0, 0.05);
	bool within = fabs(s->output_hz - s->commanded_hz) <= tolerance;
	if (!within)
		sp->in_tolerance_since_usec = 0;
	else if (!sp->in_tolerance_since_usec)
		sp->in_tolerance_since_usec = now;
	s->at_speed = within && sp->reached_speed;
	if (!sp->awaiting_speed)
		return;
	if (within && now - sp->in_tolerance_since_usec >= sp->cfg.settle_ms * 1000ull) {
		sp->awaiting_speed = false;
		sp->reached_speed = true;
		s->at_speed = true;
		post_event(sp, SPINDLE_EVENT_AT_SPEED, 0, "at speed: %.1f Hz (%.0f rpm) for the commanded %.1f Hz",
			   s->output_hz, s->output_rpm, s->commanded_hz);
	} else if (!sp->at_speed_timed_out && now - sp->run_since_usec >= sp->cfg.at_speed_timeout_ms * 1000ull) {
		sp->at_speed_timed_out = true;
		post_event(sp, SPINDLE_EVENT_AT_SPEED_TIMEOUT, 0,
			   "not at speed after %u ms: output %.1f Hz, commanded %.1f Hz (tolerance %.1f %%)",
			   sp->cfg.at_speed_timeout_ms, s->output_hz, s->commanded_hz, sp->cfg.at_speed_tolerance);
	}
}

static void post_load_verdict(spindle_t *sp, spindle_load_verdict_t v, const char *why)
{
	if (v == SPINDLE_LOAD_BROKEN_BIT)
		post_event(sp, SPINDLE_EVENT_BROKEN_BIT, 0, "broken bit: %s", why);
	else if (v == SPINDLE_LOAD_JAM)
		post_event(sp, SPINDLE_EVENT_JAM, 0, "jam: %s", why);
}

static void judge_load(spindle_t *sp)
{
	char why[160];
	if (sp->want_run && sp->reached_speed && sp->map.current.space != VFD_NONE)
		post_load_verdict(sp, spindle_load_sample(&sp->load, sp->snap.current_a, why, sizeof why), why);
	sp->snap.load = sp->load.state;
}

/* ------------------------------------------------------------ worker */

/* Takes the caller's request into the worker's pending writes. */
static void take_request(spindle_t *sp, const request_t *req)
{
	char why[160];
	if (req->run_changed) {
		sp->want_run = req->run;
		sp->want_hz = req->hz;
		sp->write_run = req->run;
		sp->write_stop = !req->run;
	}
	if (req->reset)
		sp->write_reset = true;
	if (req->cutting != sp->cutting) {
		sp->cutting = req->cutting;
		post_load_verdict(sp, spindle_load_set_cutting(&sp->load, req->cutting, why, sizeof why), why);
	}
}

/* Sends the pending writes; stops at the first failure (they stay pending). */
static int send_pending(spindle_t *sp, uint64_t now)
{
	spindle_status_t *s = &sp->snap;
	if (sp->write_stop) {
		if (write_sequence(sp, &sp->map.stop) < 0)
			return -EIO;
		sp->write_stop = false;
		s->running = false;
		s->at_speed = false;
		s->commanded_hz = s->commanded_rpm = 0;
		sp->awaiting_speed = sp->reached_speed = false;
		sp->awaiting_stop = true;
		if (sp->comm_lost) {
			sp->comm_lost = false;
			post_event(sp, SPINDLE_EVENT_COMM_RESTORED, 0, "the %s drive answers again; spindle stopped",
				   sp->map.name);
		}
	}
	if (sp->comm_lost)
		return 0; /* nothing else goes out before the stop has */
	if (sp->write_reset) {
		if (write_sequence(sp, &sp->map.reset_fault) < 0)
			return -EIO;
		sp->write_reset = false;
		/* A start asked for together with the reset may go out now: if
		 * the trip holds, the drive refuses it and the next feedback
		 * read reports the fault again. */
		sp->fault_active = false;
	}
	if (sp->write_run && sp->fault_active) {
		sp->write_run = sp->want_run = false;
		post_event(sp, SPINDLE_EVENT_FAULT, s->fault_code,
			   "cannot start: the %s drive is tripped (fault code %d); reset the fault first",
			   sp->map.name, s->fault_code);
	}
	if (sp->write_run) {
		if (write_frequency(sp, sp->want_hz) < 0 || write_sequence(sp, &sp->map.run_forward) < 0)
			return -EIO;
		sp->write_run = false;
		if (!s->running || fabs(s->commanded_hz - sp->want_hz) > 1e-9)
			spindle_load_speed_changed(&sp->load);
		s->running = true;
		s->commanded_hz = sp->want_hz;
		s->commanded_rpm = sp->want_hz * sp->rpm_per_hz;
		s->at_speed = false;
		sp->awaiting_speed = true;
		sp->reached_speed = sp->at_speed_timed_out = sp->awaiting_stop = false;
		sp->run_since_usec = now;
		sp->in_tolerance_since_usec = 0;
	}
	return 0;
}

static uint64_t backoff_usec(const spindle_t *sp)
{
	unsigned shift = MIN(sp->failures ? sp->failures - 1 : 0, 10u);
	return MIN((uint64_t)BACKOFF_FIRST_MS << shift, (uint64_t)BACKOFF_MAX_MS) * 1000u;
}

static void *worker(void *arg)
{
	spindle_t *sp = arg;
	uint64_t period = (uint64_t)(1e6 / sp->cfg.poll_hz);
	uint64_t next = 0;

	for (;;) {
		request_t req;
		pthread_mutex_lock(&sp->lock);
		for (;;) {
			bool pending = sp->req.quit || sp->req.run_changed || sp->req.reset || sp->req.cutting != sp->cutting;
			uint64_t now = now_usec();
			if (pending || now >= next)
				break;
			struct timespec ts = { .tv_sec = (time_t)(next / 1000000u), .tv_nsec = (long)(next % 1000000u) * 1000 };
			pthread_cond_timedwait(&sp->wake, &sp->lock, &ts);
		}
		req = sp->req;
		sp->req.run_changed = sp->req.reset = false;
		pthread_mutex_unlock(&sp->lock);
		if (req.quit)
			break;

		uint64_t now = now_usec();
		take_request(sp, &req);
		bool ok = ensure_connected(sp) == 0 && send_pending(sp, now) == 0 && !sp->comm_lost &&
			  read_feedback(sp) == 0;
		if (ok) {
			judge_fault(sp);
			judge_speed(sp, now);
			judge_load(sp);
			if (sp->write_stop)
				send_pending(sp, now); /* a fault's stop goes out at once */
		}
		publish(sp);
		next = now + (sp->failures ? backoff_usec(sp) : period);
	}

	/* Closing: the spindle is stopped, retried like any write. */
	for (unsigned i = 0; i < sp->cfg.retries; i++) {
		if (ensure_connected(sp) == 0 && write_sequence(sp, &sp->map.stop) == 0)
			break;
		struct timespec ts = { 0, (long)backoff_usec(sp) * 1000 };
		nanosleep(&ts, NULL);
	}
	disconnect(sp);
	return NULL;
}

/* ------------------------------------------------------------ API */

int spindle_open(const spindle_config_t *cfg, spindle_event_fn on_event, void *userdata, spindle_t **ret)
{
	char err[256];
	if (cfg->driver != SPINDLE_DRIVER_MODBUS)
		return log_error(-EINVAL, "spindle: driver = none has nothing to open");
	if (spindle_config_check(cfg, err, sizeof err) < 0)
		return log_error(-EINVAL, "%s", err);

	spindle_t *sp = calloc(1, sizeof *sp);
	if (!sp)
		return -ENOMEM;
	sp->cfg = *cfg;
	sp->cfg.generic_key_set = NULL;
	sp->map = *spindle_config_map(cfg);
	sp->rpm_per_hz = spindle_config_rpm_per_hz(cfg);
	sp->max_hz = spindle_config_max_hz(cfg);
	sp->on_event = on_event;
	sp->userdata = userdata;
	pthread_mutex_init(&sp->lock, NULL);
	pthread_condattr_t attr;
	pthread_condattr_init(&attr);
	pthread_condattr_setclock(&attr, CLOCK_MONOTONIC);
	pthread_cond_init(&sp->wake, &attr);
	pthread_condattr_destroy(&attr);
	_cleanup_spindle_ spindle_t *owned = sp;

	spindle_load_init(&sp->load, &cfg->load);
	plan_read(sp, sp->map.output_hz);
	plan_read(sp, sp->map.current);
	plan_read(sp, sp->map.fault);
	plan_read(sp, sp->map.fault_code);

	int r = event_queue_init(&sp->events, sizeof(spindle_event_t));
	if (r < 0)
		return r;
	sp->usb_device = !strncmp(cfg->device, "usb:", 4);
	if (sp->usb_device && usb_match_parse(cfg->device + 4, &sp->usb, err, sizeof err) < 0)
		return log_error(-EINVAL, "[spindle] device = '%s': %s", cfg->device, err);
	log_info("spindle: %s, slave %u, on %s %s", sp->map.description, cfg->slave,
		 cfg->transport == SPINDLE_TRANSPORT_TCP ? "tcp" : "rtu",
		 cfg->transport == SPINDLE_TRANSPORT_TCP ? cfg->host : cfg->device);
	r = pthread_create(&sp->thread, NULL, worker, sp);
	if (r)
		return -r;
	sp->thread_started = true;
	*ret = TAKE_PTR(owned);
	return 0;
}

void spindle_close(spindle_t *sp)
{
	if (!sp)
		return;
	if (sp->thread_started) {
		pthread_mutex_lock(&sp->lock);
		sp->req.quit = true;
		pthread_cond_signal(&sp->wake);
		pthread_mutex_unlock(&sp->lock);
		pthread_join(sp->thread, NULL);
	}
	event_queue_done(&sp->events);
	pthread_cond_destroy(&sp->wake);
	pthread_mutex_destroy(&sp->lock);
	free(sp);
}

void spindle_closep(spindle_t **sp)
{
	spindle_close(*sp);
}

int spindle_fd(const spindle_t *sp)
{
	return sp->events.efd;
}

/* Records a request under the lock and wakes the worker. */
#define REQUEST(sp, ...)                                   \
	do {                                               \
		pthread_mutex_lock(&(sp)->lock);           \
		__VA_ARGS__;                               \
		pthread_cond_signal(&(sp)->wake);          \
		pthread_mutex_unlock(&(sp)->lock);         \
	} while (0)

int spindle_start(spindle_t *sp, double rpm)
{
	double hz = rpm / sp->rpm_per_hz;
	if (!(rpm > 0) || (sp->max_hz > 0 && hz > sp->max_hz * (1 + 1e-9)))
		return -EINVAL;
	int r = 0;
	REQUEST(sp, if (sp->link_lost) r = -ENOTCONN;
		    else { sp->req.run = true; sp->req.hz = hz; sp->req.run_changed = true; });
	return r;
}

int spindle_stop(spindle_t *sp)
{
	REQUEST(sp, sp->req.run = false; sp->req.run_changed = true);
	return 0;
}

int spindle_reset_fault(spindle_t *sp)
{
	REQUEST(sp, sp->req.reset = true);
	return 0;
}

int spindle_set_cutting(spindle_t *sp, bool cutting)
{
	REQUEST(sp, sp->req.cutting = cutting);
	return 0;
}

spindle_status_t spindle_status(spindle_t *sp)
{
	pthread_mutex_lock(&sp->lock);
	spindle_status_t s = sp->status;
	pthread_mutex_unlock(&sp->lock);
	return s;
}
