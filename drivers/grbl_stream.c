/*
 * grbl_stream.c — streaming a program, and the queue of single commands
 * ahead of it.
 *
 * Streaming. Character counting: GRBL's receive buffer holds rx_buffer
 * bytes; the driver keeps the lengths (+1 for the newline) of lines sent but
 * not answered and sends the next line while that sum stays below the buffer
 * size. Each `ok` or `error:N` answers the oldest line. This keeps the
 * buffer, and through it the 15-block planner, full; send-response (one line
 * in flight) leaves the planner empty during every round trip, which on
 * short pit moves means the machine waits for the wire. Lines that write
 * EEPROM are sent with nothing else in flight: GRBL stops its serial
 * interrupt while writing EEPROM, so bytes arriving then are lost.
 *
 * Never silent. With lines unanswered, two situations raise STALLED (the
 * caller holds the job): the controller sends nothing at all for
 * stall_timeout (hung, unplugged without EIO), or it reports Idle with empty
 * buffers for stall_timeout while lines are still unanswered (an `ok` was
 * lost or garbled on the wire: waiting longer would wait forever). `$H` is
 * exempt, and a `G4 P` at the head gets its dwell on top: GRBL answers both
 * only when they are done.
 *
 * Check mode. `$C`, the program, `$C` again; leaving check mode resets
 * GRBL, which clears G92 and the modal state, so `$G` and `$#` are read
 * before and what they said is set again before the first cut.
 */
#include "drivers/grbl_internal.h"

/* Queues a line of machine control serving `request` (or REQUEST_NONE);
 * `note`, if any, is the text its answer carries. */
int grbl_queue_request(mill_t *m, const char *text, int request, enum action action, const char *note)
{
	int r = grbl_queue_command(m, text, ORIGIN_USER);
	if (r < 0)
		return r;
	struct command *c = &G(m)->commands[G(m)->n_commands - 1];
	c->request = (signed char)request;
	c->action = (unsigned char)action;
	snprintf(c->note, sizeof c->note, "%s", note ? note : "");
	return 0;
}

/* Drops the queued lines of `request` not sent yet: a step failed. */
void grbl_drop_request(grbl_t *g, int request)
{
	size_t kept = 0;
	for (size_t i = 0; i < g->n_commands; i++) {
		if (g->commands[i].origin == ORIGIN_USER && g->commands[i].request == request)
			free(g->commands[i].text);
		else
			g->commands[kept++] = g->commands[i];
	}
	g->n_commands = kept;
}

int grbl_queue_command(mill_t *m, const char *text, enum origin origin)
{
	grbl_t *g = G(m);
	if (g->n_commands == g->cap_commands) {
		size_t cap = MAX(8u, g->cap_commands * 2);
		struct command *p = realloc(g->commands, cap * sizeof *p);
		if (!p)
			return -ENOMEM;
		g->commands = p;
		g->cap_commands = cap;
	}
	char *t = strdup(text);
	if (!t)
		return -ENOMEM;
	g->commands[g->n_commands++] = (struct command){ .text = t, .origin = origin, .request = REQUEST_NONE };
	return 0;
}

void grbl_drop_commands(grbl_t *g)
{
	for (size_t i = 0; i < g->n_commands; i++)
		free(g->commands[i].text);
	g->n_commands = 0;
}

void grbl_free_program(grbl_t *g)
{
	for (size_t i = 0; i < g->n_prog; i++)
		free(g->prog[i].text);
	free(g->prog);
	g->prog = NULL;
	g->n_prog = g->next_line = g->acked = 0;
}

/* Lines [0, acked) are answered; noop lines the sender skipped count too. */
static void advance_acked(grbl_t *g)
{
	while (g->acked < g->next_line && g->prog[g->acked].noop)
		g->acked++;
}

/* Every program line answered in check mode: leave it (GRBL resets then). */
static void finish_check(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job == JOB_CHECKING && g->next_line >= g->n_prog && g->acked >= g->n_prog) {
		g->job = JOB_CHECK_LEAVE;
		grbl_send_line(m, "$C", 2, ORIGIN_CHECK_LEAVE, SIZE_MAX, false);
	}
}

static bool streaming_program(const grbl_t *g)
{
	return g->job == JOB_CHECKING || g->job == JOB_CUTTING;
}

/* A program is being checked or cut, or waits held mid-way: machine
 * control is refused meanwhile. */
bool grbl_streaming(const grbl_t *g)
{
	return g->job != JOB_NONE && g->job != JOB_STOPPED;
}

/* Moves queued commands, then program lines, into the output while the
 * window allows; writing them is grbl_flush_output's. */
void grbl_queue_window(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->fd < 0 || g->cancel != CANCEL_NONE || g->phase < PHASE_INIT)
		return;
	while (g->n_commands) {
		struct command *c = &g->commands[0];
		size_t len = strlen(c->text);
		bool eeprom = gcode_writes_eeprom(c->text);
		if (!grbl_window_allows(m, c->text, len + 1, eeprom) || grbl_send_line(m, c->text, len, c->origin, SIZE_MAX, eeprom) < 0)
			break;
		struct sent *s = grbl_newest_sent(g);
		s->request = c->request;
		s->action = c->action;
		memcpy(s->note, c->note, sizeof s->note);
		free(c->text);
		memmove(g->commands, g->commands + 1, --g->n_commands * sizeof *g->commands);
	}
	if (g->phase != PHASE_READY || !streaming_program(g) || g->n_commands)
		return;
	while (g->next_line < g->n_prog) {
		struct program_line *l = &g->prog[g->next_line];
		if (l->noop) {
			g->next_line++;
			advance_acked(g);
			continue;
		}
		if (!grbl_window_allows(m, l->text, l->len + 1u, l->eeprom))
			break;
		if (grbl_send_line(m, l->text, l->len, g->job == JOB_CHECKING ? ORIGIN_CHECK : ORIGIN_PROGRAM,
			      g->next_line, l->eeprom) < 0)
			break;
		g->next_line++;
	}
	finish_check(m);
}

void grbl_fill_window(mill_t *m)
{
	grbl_queue_window(m);
	grbl_flush_output(m);
}

void grbl_stop_job(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job != JOB_NONE)
		g->job = JOB_STOPPED;
}

void grbl_start_cutting(mill_t *m)
{
	grbl_t *g = G(m);
	g->job = JOB_CUTTING;
	g->next_line = g->acked = 0;
	g->blocks.count = 0;
	m->lines_executed = 0;
}

void grbl_check_done(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job != JOB_CUTTING || g->acked < g->n_prog || g->sent_count)
		return;
	if (m->status.state != MILL_IDLE || (g->have_bf && m->status.planner_blocks_free < m->info.planner_blocks))
		return;
	g->job = JOB_NONE;
	mill_set_executed(m, g->n_prog);
	mill_emit(m, MILL_EVENT_DONE, 0, 0, "program finished");
}

/* [GC:G0 G54 G17 G21 G90 G94 M5 M9 T0 F0 S0]: the words a reset sets back —
 * coordinate system, plane, units, distance and feed mode — as one line. */
void grbl_parse_modal(grbl_t *g, char *words)
{
	size_t n = 0;
	char *save = NULL;
	g->modal_before[0] = 0;
	for (char *w = strtok_r(words, " ]", &save); w; w = strtok_r(NULL, " ]", &save)) {
		int code;
		if (w[0] != 'G' || strchr(w, '.') || sscanf(w + 1, "%d", &code) != 1)
			continue;  /* G59.1, G91.1: not set back by a reset, or not ours to touch */
		if (code >= 54 && code <= 59)
			g->modal_cs = code - 54;
		if ((code < 54 || code > 59) && (code < 17 || code > 21) && code != 90 && code != 91 && code != 93 &&
		    code != 94)
			continue;
		int r = snprintf(g->modal_before + n, sizeof g->modal_before - n, "G%d", code);
		if (r > 0 && (size_t)r < sizeof g->modal_before - n)
			n += (size_t)r;
	}
}

/* Leaving check mode reset GRBL: G92 is zero again and the modal state is
 * the power-on one (G54 G17 G21 G90 G94), so a job set up in G55, in inches
 * or on a G92 origin would be cut somewhere else. What `$G` and `$#` said
 * before `$C` is set again ahead of the first program line: G92 by the work
 * position the machine stood at (it has not moved since; G92 X makes the
 * current point X), in the coordinate system it was taken in, then the
 * modal words. */
void grbl_restore_after_check(mill_t *m)
{
	grbl_t *g = G(m);
	char line[128];
	if (g->g92[0] || g->g92[1] || g->g92[2]) {
		const char *cs = strstr(g->modal_before, "G5");
		snprintf(line, sizeof line, "%.3sG%dG92X%.4fY%.4fZ%.4f", cs ? cs : "", g->report_inches ? 20 : 21,
			 g->wpos_before[0], g->wpos_before[1], g->wpos_before[2]);
		grbl_queue_command(m, line, ORIGIN_RESTORE);
	}
	if (g->modal_before[0])
		grbl_queue_command(m, g->modal_before, ORIGIN_RESTORE);
}

/* A line of the job was rejected: hold, and stream no more until resumed. */
static void pause_cutting(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->job != JOB_CUTTING)
		return;
	g->job = JOB_PAUSED;
	grbl_send_realtime(m, RT_HOLD_AND_STATUS);
}

/* An `ok` (code 0) or `error:N` answers the oldest line in flight. */
void grbl_answer_received(mill_t *m, int code)
{
	grbl_t *g = G(m);
	struct sent *s = grbl_oldest_sent(g);
	if (!s) {
		log_debug("%s: an answer with nothing in flight (ignored)", m->device);
		return;
	}
	struct sent line = *s;
	grbl_retire_oldest(g);
	g->idle_unanswered_since = 0;
	g->stall_reported = false;
	char text[256];
	switch ((enum origin)line.origin) {
	case ORIGIN_PROGRAM:
		if (line.index >= g->n_prog)
			break;
		g->acked = line.index + 1;
		advance_acked(g);
		if (code == 0) {
			if (g->prog[line.index].adds_block)
				block_ring_push(&g->blocks, line.index);
			if (line.setting[0])
				grbl_setting_acknowledged(m, line.setting);
			break;
		}
		/* Lines in flight behind a rejected one are answered too, and each
		 * rejection is reported: none may be lost to a later DONE. */
		if (g->job != JOB_CUTTING && g->job != JOB_PAUSED)
			break;
		snprintf(text, sizeof text, "line %zu '%s': error:%d: %s", line.index + 1, g->prog[line.index].text,
			 code, grbl_error_text(code));
		pause_cutting(m);
		mill_emit(m, MILL_EVENT_LINE_ERROR, line.index, code, text);
		break;
	case ORIGIN_CHECK:
		if (line.index >= g->n_prog)
			break;
		g->acked = line.index + 1;
		advance_acked(g);
		if (code == 0)
			break;
		g->check_errors++;
		snprintf(text, sizeof text, "line %zu '%s': error:%d: %s", line.index + 1, g->prog[line.index].text,
			 code, grbl_error_text(code));
		mill_emit(m, MILL_EVENT_LINE_ERROR, line.index, code, text);
		break;
	case ORIGIN_CHECK_ENTER:
		if (g->job != JOB_CHECK_ENTER)
			break;
		if (code) {
			snprintf(text, sizeof text, "cannot enter check mode: error:%d: %s", code, grbl_error_text(code));
			g->job = JOB_NONE;
			mill_emit(m, MILL_EVENT_CHECK_DONE, SIZE_MAX, -1, text);
		} else
			g->job = JOB_CHECKING;
		break;
	case ORIGIN_CHECK_LEAVE:
	case ORIGIN_MODAL:
		break;
	case ORIGIN_RESTORE:
		if (!code)
			break;
		snprintf(text, sizeof text, "after check mode, the work offset or modal state could not be set again: "
			 "error:%d: %s", code, grbl_error_text(code));
		pause_cutting(m);
		mill_emit(m, MILL_EVENT_LINE_ERROR, SIZE_MAX, code, text);
		break;
	case ORIGIN_OFFSETS:
		if (g->phase != PHASE_INIT)
			break;
		/* fall through */
	case ORIGIN_INFO:
	case ORIGIN_SETTINGS:
	case ORIGIN_REPORT_MASK:
		if (line.origin == ORIGIN_REPORT_MASK && code == 0)
			grbl_parse_setting(m, line.setting);
		else if (line.origin == ORIGIN_REPORT_MASK)
			log_warning(-EPROTO, "%s: the controller refused $10; progress is only known when it is idle", m->device);
		if (g->phase == PHASE_INIT)
			grbl_init_answered(m, (enum origin)line.origin, code == 0);
		else if (line.origin == ORIGIN_SETTINGS && code == 0)
			grbl_ask_for_buffer_reports(m);  /* `$$` read again after a `$RST=` */
		break;
	case ORIGIN_USER:
		grbl_command_answered(m, &line, code);
		break;
	}
	finish_check(m);
}

/* How long the oldest line may go unanswered before STALLED: a G4 is
 * answered only when its dwell is over, and the machine sits idle with empty
 * buffers meanwhile — so the dwell is added to the stall timeout. */
uint64_t grbl_stall_limit_usec(const mill_t *m)
{
	const grbl_t *g = G(m);
	uint64_t limit = (uint64_t)m->cfg.stall_timeout_ms * 1000u;
	return g->sent_count ? limit + (uint64_t)g->sent[g->sent_head].dwell_ms * 1000u : limit;
}

void grbl_check_stall(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->stall_reported || g->phase != PHASE_READY)
		return;
	uint64_t limit = grbl_stall_limit_usec(m);
	struct sent *head = grbl_oldest_sent(g);
	char text[256];
	if (head && !head->homing && g->now - g->last_rx > limit) {
		snprintf(text, sizeof text, "the controller has not answered for %.1f s with %zu line%s unanswered",
			 (double)(g->now - g->last_rx) / 1e6, g->sent_count, g->sent_count == 1 ? "" : "s");
	} else if (head && g->idle_unanswered_since && g->now - g->idle_unanswered_since >= limit) {
		snprintf(text, sizeof text, "no acknowledgement for %zu line%s although the controller has been idle with "
			 "empty buffers for %.1f s (a lost or garbled 'ok')", g->sent_count, g->sent_count == 1 ? "" : "s",
			 (double)(g->now - g->idle_unanswered_since) / 1e6);
	} else
		return;
	g->stall_reported = true;
	log_warning(-ETIMEDOUT, "%s: %s", m->device, text);
	mill_emit(m, MILL_EVENT_STALLED, 0, 0, text);
}

/* The longest line GRBL takes, in characters after compaction: its line
 * buffer (LINE_BUFFER_SIZE, the terminator included) and, when counting,
 * the receive window less the newline. A longer line is refused (error:11)
 * only when GRBL gets to it — in the middle of a cut — so it is refused
 * here, before anything is sent. */
size_t grbl_line_chars_max(const mill_t *m)
{
	size_t n = GRBL_LINE_BUFFER_SIZE - 1;
	if (G(m)->use_counting)
		n = MIN(n, (size_t)m->info.rx_buffer - 2);
	return MIN(n, (size_t)LINE_MAX_BYTES - 1);
}

int grbl_start(mill_t *m, const char *const *lines, size_t n_lines)
{
	grbl_t *g = G(m);
	g->now = mill_now_usec();
	if (g->phase != PHASE_READY)
		return -ENOTCONN;
	if (g->job != JOB_NONE && g->job != JOB_STOPPED)
		return -EBUSY;
	if (m->status.state != MILL_IDLE)
		return -EBUSY;
	struct program_line *prog = calloc(n_lines ? n_lines : 1, sizeof *prog);
	if (!prog)
		return -ENOMEM;
	gcode_tracker_t tracker;
	gcode_tracker_init(&tracker, m->status.wpos, g->have_wco, m->info.steps_per_mm);
	for (size_t i = 0; i < n_lines; i++) {
		char buf[LINE_MAX_BYTES];
		size_t n = gcode_compact(lines[i], buf, sizeof buf);
		if (n > grbl_line_chars_max(m)) {
			log_error(-EMSGSIZE, "program line %zu is %zu characters after removing spaces and comments; "
				  "GRBL takes at most %zu (it would reject the line mid-cut): split it, or shorten its "
				  "numbers", i + 1, n, grbl_line_chars_max(m));
			g->prog = prog;
			g->n_prog = i;
			grbl_free_program(g);
			return -EMSGSIZE;
		}
		prog[i].text = strdup(buf);
		if (!prog[i].text) {
			g->prog = prog;
			g->n_prog = i;
			grbl_free_program(g);
			return -ENOMEM;
		}
		prog[i].len = (unsigned short)n;
		prog[i].noop = n == 0 || !strcmp(buf, "%");
		prog[i].eeprom = gcode_writes_eeprom(buf);
		prog[i].adds_block = !prog[i].noop && gcode_tracker_adds_block(&tracker, buf);
	}
	grbl_free_program(g);
	g->prog = prog;
	g->n_prog = n_lines;
	g->check_errors = 0;
	g->blocks.count = 0;
	if (m->cfg.check_first) {
		g->job = JOB_CHECK_ENTER;
		g->next_line = g->acked = 0;
		/* what the reset on leaving check mode will clear */
		g->modal_before[0] = 0;
		memcpy(g->wpos_before, m->status.wpos, sizeof g->wpos_before);
		grbl_send_line(m, "$G", 2, ORIGIN_MODAL, SIZE_MAX, false);
		grbl_send_line(m, "$#", 2, ORIGIN_OFFSETS, SIZE_MAX, false);
		grbl_send_line(m, "$C", 2, ORIGIN_CHECK_ENTER, SIZE_MAX, false);
	} else
		grbl_start_cutting(m);
	grbl_fill_window(m);
	return 0;
}
