/*
 * grbl_connect.c — the GRBL driver's handshake: from an opened port to a
 * controller whose buffers, settings and work offset are known.
 *
 * Connecting. Opening the port may have reset the board (DTR), whose boot
 * banner `Grbl 1.1x ['$' for help]` then arrives. If none arrives within the
 * connect timeout, the board did not reset — and may still be running the
 * moves it had buffered when its port was lost — so `?` asks first: Idle or
 * Alarm is read as it is; Run, Jog or Hold:1 gets `!` and, once Hold:0, a
 * soft reset (0x18), which from a standstill clears the old program and
 * keeps the position; only a board that answers nothing is reset blind.
 * Every connect query has the connect timeout too: a held board with a full
 * planner parses no line (an adopted port whose old program was held), so
 * an unanswered query is followed by `?` and a reset from the standstill,
 * and a second one ends the connection with a message. Then, one command at a
 * time (the window is not known yet): `$I`, whose [OPT:...,blocks,rxbytes]
 * gives the planner size and the receive-buffer size — GRBL builds differ,
 * so 128 is never assumed: without that field the driver falls back to
 * send-response — and `$$`, whose settings (rates, accelerations, travel,
 * soft limits, homing) go to mill_info_t, and `$#`, whose G54 line is the
 * work offset a job is started with. If `$10` does not ask for buffer
 * state in status reports, `$10` is rewritten (an EEPROM write, sent alone):
 * progress needs Bf.
 *
 * Resets. A banner nobody asked for means the controller rebooted or was
 * reset: its buffers and planner are gone, so everything in flight is
 * forgotten and RESET is reported. A banner that arrives by itself as the
 * port opens (before any soft reset of ours) says the board just booted —
 * power-up, or the DTR pulse of the opening — so its machine position
 * starts from zero: mill_info_t.reset_on_open tells the caller.
 */
#include "drivers/grbl_internal.h"

void grbl_connect_deadline_from_now(mill_t *m)
{
	grbl_t *g = G(m);
	g->phase_deadline = g->now + (uint64_t)m->cfg.connect_timeout_ms * 1000u;
}

/* What connecting reads: buffer sizes, settings, work offsets. */
void grbl_enter_init(mill_t *m)
{
	grbl_t *g = G(m);
	g->phase = PHASE_INIT;
	grbl_connect_deadline_from_now(m);
	grbl_drop_commands(g);
	grbl_queue_command(m, "$I", ORIGIN_INFO);
	grbl_queue_command(m, "$$", ORIGIN_SETTINGS);
	grbl_queue_command(m, "$#", ORIGIN_OFFSETS);
}

/* A soft reset clears GRBL's buffers and planner and keeps its position —
 * if nothing moves when it arrives: callers have seen Idle, Hold:0, Alarm or
 * Check, or nothing answers at all. The banner it brings is no boot. */
static void reset_to_reconnect(mill_t *m, const char *why)
{
	grbl_t *g = G(m);
	if (!m->cfg.soft_reset_on_connect) {
		char text[192];
		snprintf(text, sizeof text, "%s, and soft_reset_on_connect is off: reset the controller by hand", why);
		grbl_disconnect(m, text);
		return;
	}
	log_info("%s: %s; sending a soft reset", m->device, why);
	g->reset_sent = true;
	g->phase = PHASE_WAIT_BANNER;
	grbl_connect_deadline_from_now(m);
	grbl_forget_in_flight(g);
	grbl_drop_commands(g);
	grbl_send_realtime(m, RT_RESET);
}

/* No banner, or connect queries unanswered: before anything is reset, ask
 * what the board is doing. A board that kept running while its port was
 * gone (its own power supply, a replugged cable) still executes the moves
 * it had buffered, and a reset now would abort them mid-motion (ALARM:3)
 * and lose the position. */
static void start_query(mill_t *m, bool after_init)
{
	grbl_t *g = G(m);
	g->phase = PHASE_QUERY;
	g->query_after_init = after_init;
	g->query_hold_sent = false;
	grbl_connect_deadline_from_now(m);
	grbl_forget_in_flight(g);
	grbl_drop_commands(g);
	grbl_send_realtime(m, RT_STATUS);
}

/* A status report answered the state query. Idle or Alarm after a missing banner:
 * a board that simply did not reset as the port opened, read it as it is.
 * Moving: `!` first and wait for Hold:0. Held, in check mode, or not
 * answering the connect queries (a held board with a full planner parses
 * no line, so `$I` waits behind the old program forever): soft reset, which
 * from a standstill keeps the position, and read it after the banner. */
void grbl_query_answered(mill_t *m, mill_state_t state, bool hold_complete)
{
	grbl_t *g = G(m);
	grbl_connect_deadline_from_now(m);
	if (state == MILL_RUN || state == MILL_JOG || (state == MILL_HOLD && !hold_complete)) {
		if (!g->query_hold_sent) {
			log_info("%s: the controller is still moving (%s); holding it before a reset", m->device,
				 mill_state_name(state));
			g->query_hold_sent = true;
			grbl_send_realtime(m, RT_HOLD_AND_STATUS);
		}
		return;
	}
	if ((state == MILL_IDLE || state == MILL_ALARM || state == MILL_SLEEP) && !g->query_after_init &&
	    !g->query_hold_sent) {
		grbl_enter_init(m);
		return;
	}
	char why[128];
	snprintf(why, sizeof why, "%s (%s%s)",
		 g->query_after_init ? "the controller does not answer the connect queries" : "the controller is busy",
		 mill_state_name(state), state == MILL_HOLD ? ", stopped" : "");
	reset_to_reconnect(m, why);
}

/* The banner, a query answer or a connect query is overdue. */
void grbl_connect_timed_out(mill_t *m)
{
	grbl_t *g = G(m);
	char why[192];
	switch (g->phase) {
	case PHASE_WAIT_BANNER:
		if (!g->reset_sent) {
			log_info("%s: no banner within %u ms; asking for its state", m->device, m->cfg.connect_timeout_ms);
			start_query(m, false);
			return;
		}
		snprintf(why, sizeof why, "no GRBL banner from %s within %u ms after a soft reset: is a GRBL controller grbl_connected at %u baud?",
			 m->device, m->cfg.connect_timeout_ms, m->cfg.baud);
		break;
	case PHASE_QUERY:
		if (!g->reset_sent && !g->query_hold_sent) {
			reset_to_reconnect(m, "no answer to a status query");
			return;
		}
		snprintf(why, sizeof why, "no status report from %s within %u ms%s: is a GRBL controller grbl_connected at %u baud?",
			 m->device, m->cfg.connect_timeout_ms, g->query_hold_sent ? " after a feed hold" : "", m->cfg.baud);
		break;
	case PHASE_INIT:
		if (!g->reset_sent) {
			log_info("%s: a connect query went unanswered for %u ms; asking for its state", m->device,
				 m->cfg.connect_timeout_ms);
			start_query(m, true);
			return;
		}
		snprintf(why, sizeof why, "%s answers no connect query ($I, $$, $#) within %u ms, even after a soft reset",
			 m->device, m->cfg.connect_timeout_ms);
		break;
	default:
		return;
	}
	grbl_disconnect(m, why);
}

void grbl_banner_received(mill_t *m, const char *line)
{
	grbl_t *g = G(m);
	const char *help = strstr(line, " [");
	snprintf(m->info.firmware, sizeof m->info.firmware, "%.*s", (int)(help - line), line);
	bool lost = g->sent_count || (g->job != JOB_NONE && g->job != JOB_STOPPED);
	grbl_forget_in_flight(g);
	m->status.planner_blocks_free = m->info.planner_blocks;
	if (g->phase == PHASE_WAIT_BANNER || g->phase == PHASE_QUERY) {
		/* A banner before our soft reset: the board booted as the port
		 * opened, and GRBL starts its machine position from zero. */
		m->info.reset_on_open = !g->reset_sent;
		grbl_enter_init(m);
		return;
	}
	if (g->phase == PHASE_INIT) {
		/* reset again while reading settings: start the reading over */
		grbl_enter_init(m);
		return;
	}
	if (grbl_machine_reset_expected(m))
		return;
	if (g->cancel == CANCEL_RESETTING) {
		grbl_drop_commands(g);
		grbl_cancel_step(m, CANCEL_CONFIRMING, RT_STATUS);
		return;
	}
	if (g->job == JOB_CHECK_LEAVE) {
		char text[96];
		snprintf(text, sizeof text, "check mode found %zu error%s", g->check_errors, g->check_errors == 1 ? "" : "s");
		if (g->check_errors) {
			g->job = JOB_NONE;
			mill_emit(m, MILL_EVENT_CHECK_DONE, 0, (int)g->check_errors, text);
		} else {
			grbl_start_cutting(m);
			grbl_restore_after_check(m);
			mill_emit(m, MILL_EVENT_CHECK_DONE, 0, 0, text);
		}
		grbl_send_realtime(m, RT_STATUS);
		return;
	}
	/* nobody asked for this reset */
	grbl_drop_commands(g);
	grbl_stop_job(m);
	grbl_machine_abort(m, -ECANCELED, "the controller reset");
	grbl_send_realtime(m, RT_STATUS);
	mill_emit(m, MILL_EVENT_RESET, 0, 0,
		  lost ? "the controller reset: every line in flight is lost"
		       : "the controller reset");
}

void grbl_parse_setting(mill_t *m, const char *line)
{
	int id;
	double v;
	if (sscanf(line, "$%d=%lf", &id, &v) != 2)
		return;
	mill_info_t *in = &m->info;
	switch (id) {
	case 10: G(m)->report_mask = (int)v; break;
	case 13: G(m)->report_inches = v != 0; break;
	case 11: in->junction_deviation = v; break;
	case 20: in->soft_limits = v != 0; break;
	case 22: in->homing_enabled = v != 0; break;
	case 110: case 111: case 112: in->max_rate[id - 110] = v; break;
	case 120: case 121: case 122: in->accel[id - 120] = v; break;
	case 130: case 131: case 132: in->travel[id - 130] = v; break;
	case 100: case 101: case 102: in->steps_per_mm[id - 100] = v; break;
	default: break;
	}
}

/* [VER:1.1h.20190825:]: the firmware's name when no banner gave it (a board
 * grbl_connected without a reset). */
void grbl_parse_version(mill_t *m, const char *version)
{
	const char *date = strchr(version, ':');
	size_t n = date ? (size_t)(date - version) : strlen(version);
	const char *dot = memrchr(version, '.', n);
	if (dot && dot > version && memchr(version, '.', (size_t)(dot - version)))
		n = (size_t)(dot - version);  /* the build date is not part of the version */
	snprintf(m->info.firmware, sizeof m->info.firmware, GRBL_BANNER_PREFIX "%.*s", (int)n, version);
}

void grbl_parse_options(mill_t *m, const char *line)
{
	/* [OPT:VL,15,128]: the last two fields are planner blocks and RX bytes */
	const char *c2 = strrchr(line, ',');
	if (!c2)
		return;
	const char *c1 = c2;
	while (c1 > line && *--c1 != ',')
		;
	int blocks, rx;
	if (*c1 != ',' || sscanf(c1 + 1, "%d,%d", &blocks, &rx) != 2 || blocks < 1 || rx < 16)
		return;
	m->info.planner_blocks = blocks;
	m->info.rx_buffer = rx;
}

/* Progress needs Bf in status reports: if `$10` (as `$$` reported it, or
 * as a line set it) leaves it out, `$10` is set again with it. True if
 * that was queued. */
bool grbl_ask_for_buffer_reports(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->report_mask & GRBL_REPORT_BUFFER)
		return false;
	char cmd[32];
	snprintf(cmd, sizeof cmd, "$10=%d", g->report_mask | GRBL_REPORT_BUFFER);
	log_info("%s: setting %s so status reports carry the planner fill", m->device, cmd);
	grbl_queue_command(m, cmd, ORIGIN_REPORT_MASK);
	return true;
}

/* The controller took a setting line (a command's or a program's):
 * mill_info_t follows it. `$RST=` restores defaults nobody can know here, so
 * `$$` is read again; either way a `$10` without Bf is put right. */
void grbl_setting_acknowledged(mill_t *m, const char *setting)
{
	if (!strncmp(setting, "$RST=", 5)) {
		grbl_queue_command(m, "$$", ORIGIN_SETTINGS);
		return;
	}
	grbl_parse_setting(m, setting);
	if (!strncmp(setting, "$10=", 4))
		grbl_ask_for_buffer_reports(m);
}

void grbl_init_answered(mill_t *m, enum origin origin, bool ok)
{
	grbl_t *g = G(m);
	grbl_connect_deadline_from_now(m);
	if (origin == ORIGIN_INFO) {
		if (m->info.rx_buffer <= 0) {
			log_warning(-EPROTO, "%s: $I did not report the buffer sizes ([OPT:...,blocks,rx]); streaming with send-response", m->device);
			m->info.planner_blocks = 15;
			m->info.rx_buffer = 0;
		}
		g->use_counting = m->cfg.protocol == MILL_STREAM_COUNTING && m->info.rx_buffer > 0;
		return;
	}
	if (origin == ORIGIN_SETTINGS && ok && grbl_ask_for_buffer_reports(m))
		return;
	if (g->n_commands == 0 && g->sent_count == 0) {
		g->phase = PHASE_WAIT_STATUS;
		grbl_send_realtime(m, RT_STATUS);
	}
}
