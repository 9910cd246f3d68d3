/*
 * grbl_hold.c — feed hold, cycle start and the safe cancel.
 *
 * Hold, resume, cancel. `!` decelerates to a stop (Hold:1 → Hold:0) keeping
 * the planner; `~` resumes, and only from Hold:0. Cancel is the safe stop:
 * `!`, wait for Hold:0 (position still valid), then 0x18 (clears the RX
 * buffer and planner without losing position, because nothing moves), then
 * a status report to confirm Idle. Right after a `~` the last report is
 * history (GRBL reports before it acts on a cycle start), so a cancel then
 * holds first. Each step waits at most stall_timeout for its answer; a
 * controller that gives none ends the cancel saying so, without a blind
 * reset that could hit a moving machine.
 */
#include "drivers/grbl_internal.h"

/* Each step of a cancel waits at most stall_timeout for its answer (a
 * report during the hold, the banner after the reset, the confirming
 * report); every answer restarts the wait. */
void grbl_cancel_step(mill_t *m, enum cancel step, const char *realtime)
{
	grbl_t *g = G(m);
	g->cancel = step;
	g->cancel_deadline = g->now + (uint64_t)m->cfg.stall_timeout_ms * 1000u;
	if (realtime)
		grbl_send_realtime(m, realtime);
}

/* A status report while a cancel waits for one: in the hold, the standstill
 * that allows the reset; after the reset, the Idle that ends the cancel.
 * `stale` says the report may predate the last `~`. */
void grbl_cancel_status(mill_t *m, mill_state_t state, bool hold_complete, bool stale)
{
	grbl_t *g = G(m);
	switch (g->cancel) {
	case CANCEL_HOLDING:
		/* Idle must be seen twice: the first report may have left GRBL
		 * before our '!' arrived, while the machine was about to move. */
		if (stale) {
			grbl_cancel_step(m, CANCEL_HOLDING, NULL);
			break;
		}
		if (state == MILL_IDLE)
			g->cancel_idle_reports++;
		if ((state == MILL_HOLD && hold_complete) || g->cancel_idle_reports >= 2 || state == MILL_ALARM ||
		    state == MILL_CHECK)
			grbl_cancel_step(m, CANCEL_RESETTING, RT_RESET);
		else
			grbl_cancel_step(m, CANCEL_HOLDING, NULL);
		break;
	case CANCEL_CONFIRMING:
		grbl_machine_abort(m, -ECANCELED, "cancelled");
		g->cancel = CANCEL_NONE;
		g->job = JOB_NONE;
		mill_emit(m, MILL_EVENT_CANCELLED, 0, 0,
			  state == MILL_IDLE ? "cancelled: machine idle, position kept"
					     : "cancelled, but the controller is not idle (position may be lost)");
		break;
	default:
		break;
	}
}

/* A cancel step went unanswered: nothing says the machine stopped, and a
 * reset now could hit it moving. The cancel ends, saying so. */
void grbl_cancel_timed_out(mill_t *m)
{
	grbl_t *g = G(m);
	static const char *const awaited[] = {
		[CANCEL_HOLDING] = "no status report after the feed hold",
		[CANCEL_RESETTING] = "no banner after the soft reset",
		[CANCEL_CONFIRMING] = "no status report after the soft reset",
	};
	char text[256];
	snprintf(text, sizeof text, "cancel: the controller is not answering (%s within %.1f s); "
		 "whether the machine stopped is unknown: check it before going on",
		 awaited[g->cancel], m->cfg.stall_timeout_ms / 1000.0);
	log_warning(-ETIMEDOUT, "%s: %s", m->device, text);
	grbl_machine_abort(m, -ECANCELED, "cancelled");
	g->cancel = CANCEL_NONE;
	g->job = JOB_NONE;
	mill_emit(m, MILL_EVENT_CANCELLED, 0, -ETIMEDOUT, text);
}

int grbl_hold(mill_t *m)
{
	grbl_t *g = grbl_connected(m);
	if (!g)
		return -ENOTCONN;
	grbl_send_realtime(m, RT_HOLD_AND_STATUS);
	return 0;
}

int grbl_resume(mill_t *m)
{
	grbl_t *g = grbl_connected(m);
	if (!g)
		return -ENOTCONN;
	if (m->status.state != MILL_HOLD || !m->status.hold_complete)
		return -EAGAIN;
	if (g->job == JOB_PAUSED)
		g->job = JOB_CUTTING;
	/* Until a report answers a `?` sent after this `~`, the stored Hold:0
	 * is history: GRBL prints a report before it acts on a cycle start that
	 * arrived in the same pass, and the machine may be accelerating. */
	g->reports_before_fresh = g->status_sent_at ? 2 : 1;
	grbl_send_realtime(m, RT_RESUME_AND_STATUS);
	grbl_fill_window(m);
	return 0;
}

int grbl_cancel(mill_t *m)
{
	grbl_t *g = grbl_connected(m);
	if (!g)
		return -ENOTCONN;
	if (g->cancel != CANCEL_NONE)
		return 0;
	if (g->phase != PHASE_READY) {
		/* Connecting: no program runs, and connecting resets the board
		 * itself where it must; a reset of ours now would cross its own
		 * (whose banner it would take). CANCELLED comes once connected. */
		g->cancel_when_connected = true;
		return 0;
	}
	grbl_stop_job(m);
	grbl_drop_commands(g);
	g->out_len = 0;  /* unsent line bytes never reach the controller */
	/* Only states in which nothing can start moving skip the hold: the last
	 * report may be old (after a resume it is), and a reset while moving
	 * loses the position. */
	mill_state_t s = m->status.state;
	g->cancel_idle_reports = 0;
	bool still = (s == MILL_HOLD && m->status.hold_complete) || s == MILL_ALARM || s == MILL_CHECK;
	if (still && !g->reports_before_fresh)
		grbl_cancel_step(m, CANCEL_RESETTING, RT_RESET);
	else
		grbl_cancel_step(m, CANCEL_HOLDING, RT_HOLD_AND_STATUS);
	return 0;
}
