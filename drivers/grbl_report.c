/*
 * grbl_report.c — what the controller says, line by line.
 *
 * Every received line goes through grbl_line_received(), which tells the
 * answers (`ok`, `error:N`: grbl_stream.c retires the oldest line in
 * flight) from status reports, alarms, the banner, settings, `$#` offsets,
 * `$G` modal state and `[MSG:]` texts, and hands each to the machine it
 * concerns.
 *
 * A status report `<State|MPos or WPos|Bf|FS|WCO>` sets mill_status_t. The
 * position comes as MPos or WPos (per `$10`); the other is derived with the
 * work offset, which GRBL sends only every few reports (WCO), so the last
 * one is kept. Each report says for itself whether it carries Bf. Then the
 * report drives the machines that wait on it: the connect-time state query,
 * the lost-answer watch, the program's progress and end, and the cancel.
 */
#include "drivers/grbl_internal.h"

void grbl_set_state(mill_t *m, mill_state_t state, bool hold_complete)
{
	if (m->status.state == state && m->status.hold_complete == hold_complete)
		return;
	m->status.state = state;
	m->status.hold_complete = hold_complete;
	mill_emit(m, MILL_EVENT_STATE, 0, 0, NULL);
}

static void parse_triplet(const char *s, double v[3])
{
	sscanf(s, "%lf,%lf,%lf", &v[0], &v[1], &v[2]);
}

static mill_state_t parse_state(const char *s, bool *hold_complete)
{
	static const struct { const char *name; mill_state_t state; } states[] = {
		{ "Idle", MILL_IDLE }, { "Run", MILL_RUN }, { "Hold", MILL_HOLD }, { "Jog", MILL_JOG },
		{ "Alarm", MILL_ALARM }, { "Door", MILL_DOOR }, { "Check", MILL_CHECK },
		{ "Home", MILL_HOMING }, { "Sleep", MILL_SLEEP },
	};
	*hold_complete = false;
	for (size_t i = 0; i < ARRAY_SIZE(states); i++) {
		size_t n = strlen(states[i].name);
		if (strncmp(s, states[i].name, n) || (s[n] && s[n] != ':'))
			continue;
		if (states[i].state == MILL_HOLD)
			*hold_complete = !strcmp(s + n, ":0");
		return states[i].state;
	}
	return MILL_OFFLINE;
}

static void status_received(mill_t *m, char *body)
{
	grbl_t *g = G(m);
	bool hold_complete = false, have_mpos = false, have_wpos = false;
	double pos[3] = { 0, 0, 0 };
	char *save = NULL;
	mill_state_t state = MILL_OFFLINE;
	g->status_sent_at = 0;
	bool stale = g->reports_before_fresh > 0;
	if (stale)
		g->reports_before_fresh--;
	/* each report says for itself whether it carries Bf: after a `$10=`
	 * without it, an old planner fill would pass for a current one */
	g->have_bf = false;
	m->status.planner_blocks_free = m->status.rx_bytes_free = -1;
	for (char *f = strtok_r(body, "|", &save); f; f = strtok_r(NULL, "|", &save)) {
		if (state == MILL_OFFLINE) {
			state = parse_state(f, &hold_complete);
			if (state == MILL_OFFLINE) {
				log_warning(-EBADMSG, "%s: status report with an unknown state '%s'", m->device, f);
				return;
			}
		} else if (!strncmp(f, "MPos:", 5)) {
			parse_triplet(f + 5, pos);
			have_mpos = true;
		} else if (!strncmp(f, "WPos:", 5)) {
			parse_triplet(f + 5, pos);
			have_wpos = true;
		} else if (!strncmp(f, "WCO:", 4)) {
			parse_triplet(f + 4, g->wco);
			g->have_wco = true;
			g->wco_stale = false;
		} else if (!strncmp(f, "Bf:", 3)) {
			int blocks, bytes;
			if (sscanf(f + 3, "%d,%d", &blocks, &bytes) == 2) {
				m->status.planner_blocks_free = blocks;
				m->status.rx_bytes_free = bytes;
				g->have_bf = true;
			}
		} else if (!strncmp(f, "FS:", 3)) {
			sscanf(f + 3, "%lf,%lf", &m->status.feed, &m->status.spindle);
		} else if (!strncmp(f, "F:", 2)) {
			sscanf(f + 2, "%lf", &m->status.feed);
		}
	}
	/* WPos reports after an offset changed, before a WCO field or `$#` says
	 * by how much: a machine standing still has not moved (G10 moves
	 * nothing), so its machine position holds and gives the new offset */
	bool still = state == MILL_IDLE || state == MILL_ALARM;
	for (int i = 0; i < 3; i++) {
		if (have_mpos) {
			m->status.mpos[i] = pos[i];
			m->status.wpos[i] = pos[i] - g->wco[i];
		} else if (have_wpos) {
			m->status.wpos[i] = pos[i];
			if (g->wco_stale && still)
				g->wco[i] = m->status.mpos[i] - pos[i];
			else
				m->status.mpos[i] = pos[i] + g->wco[i];
		}
	}
	if (g->phase == PHASE_QUERY) {
		grbl_query_answered(m, state, hold_complete);
		return;
	}
	if (state != MILL_ALARM)
		m->status.alarm = 0;
	grbl_set_state(m, state, hold_complete);

	/* a lost answer: idle, buffers empty, yet lines unanswered */
	bool empty = !g->have_bf || (m->status.rx_bytes_free >= m->info.rx_buffer &&
				     m->status.planner_blocks_free >= m->info.planner_blocks);
	g->idle_confirmed = (state == MILL_IDLE || state == MILL_ALARM) && empty && !g->sent_count;
	struct sent *head = grbl_oldest_sent(g);
	if (head && !head->homing && (state == MILL_IDLE || state == MILL_CHECK) && empty) {
		if (!g->idle_unanswered_since)
			g->idle_unanswered_since = g->now;
	} else
		g->idle_unanswered_since = 0;

	if (g->phase == PHASE_WAIT_STATUS) {
		g->phase = PHASE_READY;
		if (g->cancel_when_connected) {
			g->cancel_when_connected = false;
			mill_emit(m, MILL_EVENT_CANCELLED, 0, 0, "cancelled: nothing was running (the controller was connecting)");
		}
		if (!g->connected_reported) {
			g->connected_reported = true;
			mill_emit(m, MILL_EVENT_CONNECTED, 0, 0, m->info.firmware);
		}
	}
	if (g->job == JOB_CUTTING || g->job == JOB_PAUSED) {
		int in_use = g->have_bf ? m->info.planner_blocks - m->status.planner_blocks_free : -1;
		if (in_use >= 0 || state == MILL_IDLE)
			mill_set_executed(m, progress_executed(&g->blocks, MAX(in_use, 0), g->acked, m->lines_executed));
		grbl_check_done(m);
	}
	grbl_cancel_status(m, state, hold_complete, stale);
	grbl_machine_status(m, state, hold_complete);
}

static void alarm_received(mill_t *m, int code)
{
	/* GRBL's words alone: code carries the number, and callers print both
	 * (with "ALARM:N" in the text too, it was named twice) */
	const char *text = grbl_alarm_text(code);
	m->status.alarm = code;
	grbl_stop_job(m);
	grbl_drop_commands(G(m));
	grbl_set_state(m, MILL_ALARM, false);
	grbl_machine_alarm(m, code, text);  /* a probe ends with it, before the caller acts on the alarm */
	mill_emit(m, MILL_EVENT_ALARM, 0, code, text);
}

void grbl_line_received(mill_t *m, char *line)
{
	grbl_t *g = G(m);
	int code;
	if (!line[0])
		return;
	if (!strcmp(line, "ok"))
		grbl_answer_received(m, 0);
	else if (sscanf(line, "error:%d", &code) == 1)
		grbl_answer_received(m, code > 0 ? code : 1);
	else if (line[0] == '<') {
		char *end = strrchr(line, '>');
		if (end) {
			*end = 0;
			status_received(m, line + 1);
		}
	} else if (sscanf(line, "ALARM:%d", &code) == 1)
		alarm_received(m, code);
	else if (!strncmp(line, GRBL_BANNER_PREFIX, strlen(GRBL_BANNER_PREFIX)) && strstr(line, "['$' for help]"))
		grbl_banner_received(m, line);
	else if (line[0] == '$' && grbl_oldest_sent(g) && grbl_oldest_sent(g)->origin == ORIGIN_SETTINGS)
		grbl_parse_setting(m, line);  /* `$$` output */
	else if (!strncmp(line, "[OPT:", 5))
		grbl_parse_options(m, line);
	else if (!strncmp(line, "[VER:", 5) && !m->info.firmware[0])
		grbl_parse_version(m, line + 5);
	else if (!strncmp(line, "[G5", 3) || !strncmp(line, "[TLO:", 5))
		grbl_offsets_line(m, line);
	else if (!strncmp(line, "[G92:", 5))
		parse_triplet(line + 5, g->g92);
	else if (!strncmp(line, "[PRB:", 5))
		grbl_probe_reported(m, line + 5);
	else if (!strncmp(line, "[GC:", 4))
		grbl_parse_modal(g, line + 4);
	else if (!strncmp(line, "[MSG:", 5)) {
		line[strcspn(line, "]")] = 0;
		mill_emit(m, MILL_EVENT_MESSAGE, 0, 0, line + 5);
	} else if (line[0] != '[' && line[0] != '$' && line[0] != '>')
		log_warning(-EBADMSG, "%s: unrecognised reply '%s' (a garbled answer?)", m->device, line);
}
