/*
 * grbl.c — the GRBL 1.1 driver: its ops table, opening and closing the
 * port, and the dispatch turn that reads, runs the timers and writes.
 *
 * One serial link, several small state machines, no blocking. The caller's
 * loop feeds the driver readiness and time (drivers/mill.h); everything the
 * controller says comes back as events. Like GRBL, which keeps one machine
 * concern per file, the driver is split by what each machine does, all of
 * them sharing the state in drivers/grbl_internal.h:
 *   grbl_wire.c     the bytes: output queue, real-time bytes, the lines in
 *                   flight and the receive window, reading the port
 *   grbl_connect.c  the handshake: banner, state query, `$I` `$$` `$#`,
 *                   settings, the `$10` report mask, resets and banners
 *   grbl_report.c   what arrives: status reports, alarms, messages, and the
 *                   dispatch of each received line to its machine
 *   grbl_stream.c   a program: character counting or send-response, check
 *                   mode, progress, the end of a program, stalls
 *   grbl_hold.c     feed hold, cycle start and the safe cancel
 *   grbl_machine.c  machine control outside a program: single commands
 *
 * A dispatch turn reads everything the port has (each line goes to the
 * machine it answers), then runs the timers — connect and cancel deadlines,
 * the status poll at status_hz, the stall watch — and then fills the
 * receive window and writes what it can.
 */
#include "drivers/grbl_internal.h"

/* Status is polled once grbl_connected, and while a state query waits for a hold. */
static bool polling(const grbl_t *g)
{
	return (g->phase >= PHASE_WAIT_STATUS && g->phase != PHASE_OFFLINE) ||
	       (g->phase == PHASE_QUERY && g->query_hold_sent);
}

static void run_timers(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->phase <= PHASE_INIT && g->now >= g->phase_deadline) {
		grbl_connect_timed_out(m);
		if (g->fd < 0)
			return;
	}
	if (g->cancel != CANCEL_NONE && g->now >= g->cancel_deadline)
		grbl_cancel_timed_out(m);
	grbl_machine_timers(m);
	if (polling(g) && g->now >= g->next_poll) {
		if (!g->status_sent_at || g->now - g->status_sent_at > STATUS_REPLY_LOST_USEC)
			grbl_send_realtime(m, RT_STATUS);
		g->next_poll = g->now + 1000000u / m->cfg.status_hz;
	}
	grbl_check_stall(m);
}

static int grbl_open(mill_t *m)
{
	char err[256];
	grbl_t *g = calloc(1, sizeof *g);
	if (!g)
		return -ENOMEM;
	int fd;
	if (m->cfg.fd >= 0) {
		fd = m->cfg.fd;
		int r = serial_configure(fd, m->cfg.baud, m->cfg.dtr, err, sizeof err);
		if (r < 0) {
			free(g);
			return log_error(r, "%s: %s", m->device, err);
		}
	} else {
		fd = serial_open(m->device, m->cfg.baud, m->cfg.dtr, err, sizeof err);
		if (fd < 0) {
			free(g);
			return log_error(fd, "%s", err);
		}
	}
	g->fd = fd;
	g->now = mill_now_usec();
	g->last_rx = g->now;
	/* An adopted descriptor is a link that was already talking: no banner will come. */
	g->phase = m->cfg.fd >= 0 ? PHASE_INIT : PHASE_WAIT_BANNER;
	m->priv = g;
	grbl_connect_deadline_from_now(m);
	m->info.planner_blocks = 15;
	g->modal_cs = -1;
	if (g->phase == PHASE_INIT) {
		grbl_enter_init(m);
		grbl_queue_window(m);  /* written once the caller polls: no event can come from here */
	}
	m->status.state = MILL_CONNECTING;
	return 0;
}

static void grbl_close(mill_t *m)
{
	grbl_t *g = G(m);
	if (!g)
		return;
	if (g->fd >= 0)
		close(g->fd);
	grbl_drop_commands(g);
	free(g->commands);
	grbl_free_program(g);
	free(g->out);
	free(g);
}

static int grbl_fd(const mill_t *m) { return G(m)->fd; }

static short grbl_poll_events(const mill_t *m)
{
	const grbl_t *g = G(m);
	return g->fd < 0 ? 0 : (short)(POLLIN | (g->out_len || g->rt_len ? POLLOUT : 0));
}

static uint64_t grbl_next_deadline(const mill_t *m)
{
	const grbl_t *g = G(m);
	if (g->fd < 0)
		return UINT64_MAX;
	uint64_t d = g->phase <= PHASE_INIT ? g->phase_deadline : UINT64_MAX;
	if (polling(g))
		d = MIN(d, g->next_poll);
	if (g->cancel != CANCEL_NONE)
		d = MIN(d, g->cancel_deadline);
	d = MIN(d, grbl_machine_deadline(m));
	if (g->phase != PHASE_READY || g->stall_reported)
		return d;  /* stalls are only watched for once grbl_connected (grbl_check_stall) */
	uint64_t limit = grbl_stall_limit_usec(m);
	if (g->sent_count)
		d = MIN(d, g->last_rx + limit);
	if (g->idle_unanswered_since)
		d = MIN(d, g->idle_unanswered_since + limit);
	return d;
}

static int grbl_dispatch(mill_t *m, uint64_t now)
{
	grbl_t *g = G(m);
	g->now = now;
	if (g->fd < 0)
		return 0;
	grbl_read_input(m);
	if (g->fd < 0)
		return 0;
	run_timers(m);
	grbl_fill_window(m);
	return 0;
}

/* The driver's state for a request from the user (hold, resume, cancel, a
 * command) with its clock set to now, or NULL while no controller is
 * grbl_connected. */
grbl_t *grbl_connected(mill_t *m)
{
	grbl_t *g = G(m);
	g->now = mill_now_usec();
	return g->fd >= 0 ? g : NULL;
}

const struct mill_ops mill_grbl_ops = {
	.name = "grbl",
	.open = grbl_open,
	.close = grbl_close,
	.fd = grbl_fd,
	.poll_events = grbl_poll_events,
	.next_deadline = grbl_next_deadline,
	.dispatch = grbl_dispatch,
	.start = grbl_start,
	.hold = grbl_hold,
	.resume = grbl_resume,
	.cancel = grbl_cancel,
	.command = grbl_command,
	.jog = grbl_jog,
	.jog_cancel = grbl_jog_cancel,
	.probe = grbl_probe,
	.set_work_zero = grbl_set_work_zero,
	.spindle_stop = grbl_spindle_stop,
};
