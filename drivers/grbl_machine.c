/*
 * grbl_machine.c — machine control outside a program: single commands,
 * homing and unlocking, jogging, the Z touch-off, work zero and the spindle
 * stop. What each promises is in drivers/mill.h; this is how GRBL is made
 * to keep it.
 *
 * A request is one or more lines queued ahead of any program line
 * (ORIGIN_USER), each carrying the request it serves and what its answer
 * does (enum action). The last answer emits the request's one event:
 * COMMAND_DONE, or PROBE. A GRBL error on any of its lines answers it with
 * that error, and its lines not sent yet are dropped. Requests are refused
 * while a program streams: GRBL would run them between program lines.
 *
 * The envelope. GRBL's machine coordinates (after homing) put zero at the
 * homed end of each axis and the travel $130-$132 below it: [-$13x, 0] —
 * GRBL's own soft limits check exactly that, whatever the homing direction
 * ($23), unless the firmware was built with HOMING_FORCE_SET_ORIGIN. A jog
 * or probe target past an end is clipped to it, and the answer says so.
 *
 * Jogging. `$J=` lines plan like G1 moves but leave the parser's modal state
 * alone, and GRBL takes them only in Idle or Jog. Jog cancel (0x85) is a
 * real-time byte: the jog decelerates, GRBL flushes its jog blocks and
 * returns to Idle. A jog line still in GRBL's receive buffer when 0x85
 * arrives would start after it, so every jog line unanswered at a cancel is
 * cancelled again once GRBL has taken it.
 *
 * The touch-off. `$G` first (the modal state to set again), then
 * G38.2 to the target in work coordinates (G90: a failed probe leaves GRBL
 * in Alarm with its modal state as the probe set it, and G90 G21 is what
 * pitmill's programs run in, where G91 would turn the next absolute move
 * into a relative one). GRBL prints [PRB:x,y,z:1] (machine coordinates) and
 * answers `ok` once the probe stopped on contact; then the retract (G0 up,
 * below Z's top) and the old modal state. Without contact GRBL raises
 * ALARM:5 (ALARM:4 if the probe touched before it moved), prints
 * [PRB:...:0] and answers `ok`: the probe is answered at the alarm.
 *
 * Work zero. G10 L20 P1 makes the current position the given work
 * coordinates in G54. GRBL sends the work offset (WCO) only every few status
 * reports, so until the next one the work position would be computed from
 * the old offset: `$G` (which coordinate system is active) and `$#` (every
 * offset, G92 and the tool length offset) are read again and the work
 * offset set from them before the request is answered. mill_command()'s
 * G10 lines get the same re-read (after their answer, as before).
 *
 * The spindle stop takes a step per status report until one shows FS speed
 * 0, as mill.h lists per state; its deadline restarts with every step.
 */
#include "drivers/grbl_internal.h"

#include <math.h>

#define FEED_MAX_MM_MIN 100000.0

static const char axis_names[] = "XYZ";

/* Reports the end of `request`: PROBE for a probe, else COMMAND_DONE. */
static void finish_request(mill_t *m, int request, int code, const char *text)
{
	grbl_t *g = G(m);
	mill_event_t ev = { .kind = MILL_EVENT_COMMAND_DONE, .request = (mill_request_t)request, .code = code,
			    .text = text, .line = SIZE_MAX };
	if (request == MILL_REQUEST_PROBE) {
		ev.kind = MILL_EVENT_PROBE;
		g->probe_active = false;
		if (code == 0)
			memcpy(ev.probe, g->probe_pos, sizeof ev.probe);
	} else if (request == MILL_REQUEST_WORK_ZERO)
		g->zero_active = false;
	else if (request == MILL_REQUEST_SPINDLE_STOP)
		g->spindle_stop = SPINDLE_STOP_NONE;
	mill_emit_event(m, &ev);
}

/* The driver, connected and with no program streaming, or NULL with the
 * errno in `*r` and a log line naming `what` and why. */
static grbl_t *ready_for(mill_t *m, const char *what, int *r)
{
	grbl_t *g = grbl_connected(m);
	if (!g || g->phase != PHASE_READY) {
		*r = log_error(-ENOTCONN, "%s: %s: the controller is not connected", m->device, what);
		return NULL;
	}
	if (grbl_streaming(g)) {
		*r = log_error(-EBUSY, "%s: %s: refused while a program runs (hold or cancel it first)", m->device, what);
		return NULL;
	}
	return g;
}

/* As ready_for, and the machine must be Idle (or, with `or_jog`, jogging). */
static grbl_t *idle_for(mill_t *m, const char *what, bool or_jog, int *r)
{
	grbl_t *g = ready_for(m, what, r);
	if (!g)
		return NULL;
	mill_state_t s = m->status.state;
	if (s != MILL_IDLE && !(or_jog && s == MILL_JOG)) {
		*r = log_error(-EBUSY, "%s: %s: the machine is %s; it must be idle%s", m->device, what, mill_state_name(s),
			       s == MILL_ALARM ? " (unlock it with $X or home it with $H first)" : "");
		return NULL;
	}
	return g;
}

static bool valid_mask(unsigned mask) { return mask >= 1 && mask <= 7; }

static int queue_and_send(mill_t *m, const char *line, int request, enum action action, const char *note)
{
	int r = grbl_queue_request(m, line, request, action, note);
	if (r < 0)
		return r;
	grbl_fill_window(m);
	return 0;
}

int grbl_command(mill_t *m, const char *line, mill_request_t request)
{
	int r;
	if (!ready_for(m, line, &r))
		return r;
	char buf[LINE_MAX_BYTES];
	size_t n = gcode_compact(line, buf, sizeof buf);
	if (n == 0)
		return log_error(-EINVAL, "%s: '%s' is empty once spaces and comments are removed", m->device, line);
	if (n > grbl_line_chars_max(m))
		return log_error(-EMSGSIZE, "%s: '%s' is longer than the %zu characters GRBL takes", m->device, line,
				 grbl_line_chars_max(m));
	return queue_and_send(m, buf, request, ACT_FINISH, NULL);
}

/* ---------------------------------------------------------------- the envelope */

/* Clips machine coordinate `v` of axis `i` into [-$13i, 0]; appends what was
 * clipped to `note`. */
static double clip_axis(const mill_t *m, int i, double v, char *note, size_t notesz)
{
	double lo = -m->info.travel[i], c = MIN(MAX(v, lo), 0.0);
	if (fabs(c - v) > 1e-9) {
		size_t n = strlen(note);
		snprintf(note + n, notesz - n, "%s%c %.3f (asked %.3f)", n ? ", " : "clipped to the envelope: ",
			 axis_names[i], c, v);
	}
	return c;
}

static int travel_known(mill_t *m, unsigned mask, const char *what)
{
	for (int i = 0; i < 3; i++)
		if ((mask & (1u << i)) && m->info.travel[i] <= 0)
			return log_error(-ERANGE, "%s: %s: the controller reports no travel for %c ($%d = %g): "
					 "set it so the envelope is known", m->device, what, axis_names[i], 130 + i,
					 m->info.travel[i]);
	return 0;
}

/* ---------------------------------------------------------------- jogging */

int grbl_jog(mill_t *m, const double target[3], unsigned axes_mask, bool relative, double feed_mm_min)
{
	int r;
	grbl_t *g = idle_for(m, "jog", true, &r);
	if (!g)
		return r;
	if (!valid_mask(axes_mask))
		return log_error(-EINVAL, "%s: jog: axes mask %u names no axis (bit 0 X, bit 1 Y, bit 2 Z)", m->device,
				 axes_mask);
	if (!isfinite(feed_mm_min) || feed_mm_min <= 0 || feed_mm_min > FEED_MAX_MM_MIN)
		return log_error(-EINVAL, "%s: jog: feed %g mm/min: expected more than 0 and at most %g", m->device,
				 feed_mm_min, FEED_MAX_MM_MIN);
	r = travel_known(m, axes_mask, "jog");
	if (r < 0)
		return r;
	const double *from = g->jog_end_valid ? g->jog_end : m->status.mpos;
	double end[3];
	memcpy(end, from, sizeof end);
	char note[96] = "", line[LINE_MAX_BYTES];
	bool moves = false;
	/* an absolute target is in work coordinates (G90); before the first
	 * WCO report the offset is unknown, and it goes in machine ones (G53) */
	bool machine_frame = !relative && !g->have_wco;
	int n = snprintf(line, sizeof line, "$J=G21%s", relative ? "G91" : machine_frame ? "G53" : "G90");
	for (int i = 0; i < 3; i++) {
		if (!(axes_mask & (1u << i)))
			continue;
		if (!isfinite(target[i]))
			return log_error(-EINVAL, "%s: jog: %c target is not a number", m->device, axis_names[i]);
		double origin = relative ? from[i] : machine_frame ? 0 : g->wco[i];
		end[i] = clip_axis(m, i, target[i] + origin, note, sizeof note);
		moves |= fabs(end[i] - from[i]) >= 0.0005;
		n += snprintf(line + n, sizeof line - (size_t)n, "%c%.3f", axis_names[i], end[i] - origin);
	}
	if (!moves)
		return log_error(-ERANGE, "%s: jog: nothing to move: %s", m->device,
				 note[0] ? note : "the target is where the machine is");
	snprintf(line + n, sizeof line - (size_t)n, "F%.0f", feed_mm_min);
	if (note[0])
		log_info("%s: jog %s", m->device, note);
	r = queue_and_send(m, line, MILL_REQUEST_JOG, ACT_FINISH, note[0] ? note : "jog accepted");
	if (r < 0)
		return r;
	memcpy(g->jog_end, end, sizeof end);
	g->jog_end_valid = true;
	return 0;
}

static bool is_jog(const struct sent *s) { return s->origin == ORIGIN_USER && s->request == MILL_REQUEST_JOG; }

int grbl_jog_cancel(mill_t *m)
{
	grbl_t *g = grbl_connected(m);
	if (!g)
		return -ENOTCONN;
	grbl_drop_request(g, MILL_REQUEST_JOG);
	g->jog_recancel = 0;
	for (size_t i = 0; i < g->sent_count; i++)
		g->jog_recancel += is_jog(&g->sent[(g->sent_head + i) % SENT_RING]);
	g->jog_end_valid = false;
	grbl_send_realtime(m, RT_JOG_CANCEL_AND_STATUS);
	return 0;
}

/* ---------------------------------------------------------------- the touch-off */

int grbl_probe(mill_t *m, double max_travel_mm, double feed_mm_min, double retract_mm)
{
	int r;
	grbl_t *g = idle_for(m, "probe", false, &r);
	if (!g)
		return r;
	if (g->probe_active)
		return log_error(-EBUSY, "%s: probe: a probe is already under way", m->device);
	if (!isfinite(max_travel_mm) || max_travel_mm <= 0)
		return log_error(-EINVAL, "%s: probe: travel %g mm: expected more than 0", m->device, max_travel_mm);
	if (!isfinite(feed_mm_min) || feed_mm_min <= 0 || feed_mm_min > FEED_MAX_MM_MIN)
		return log_error(-EINVAL, "%s: probe: feed %g mm/min: expected more than 0 and at most %g", m->device,
				 feed_mm_min, FEED_MAX_MM_MIN);
	if (!isfinite(retract_mm) || retract_mm < 0)
		return log_error(-EINVAL, "%s: probe: retract %g mm: expected 0 or more", m->device, retract_mm);
	if (!g->have_wco)
		return log_error(-EAGAIN, "%s: probe: the work offset is not known yet (no WCO report): try again",
				 m->device);
	r = travel_known(m, 4, "probe");
	if (r < 0)
		return r;
	char note[96] = "", line[LINE_MAX_BYTES];
	double z = clip_axis(m, 2, m->status.mpos[2] - max_travel_mm, note, sizeof note);
	if (m->status.mpos[2] - z < 0.0005)
		return log_error(-ERANGE, "%s: probe: Z is at the bottom of its travel: nothing to probe", m->device);
	snprintf(line, sizeof line, "G21G90G38.2Z%.3fF%.1f", z - g->wco[2], feed_mm_min);
	g->probe_contact = false;
	g->probe_retract = retract_mm;
	r = grbl_queue_request(m, "$G", MILL_REQUEST_PROBE, ACT_STEP, NULL);
	if (r >= 0)
		r = queue_and_send(m, line, MILL_REQUEST_PROBE, ACT_PROBE, note);
	if (r < 0) {
		grbl_drop_request(g, MILL_REQUEST_PROBE);
		return r;
	}
	g->probe_active = true;
	return 0;
}

/* [PRB:x,y,z:1]: where the probe touched, machine coordinates. */
void grbl_probe_reported(mill_t *m, const char *prb)
{
	grbl_t *g = G(m);
	double p[3];
	int ok;
	if (sscanf(prb, "%lf,%lf,%lf:%d", &p[0], &p[1], &p[2], &ok) != 4 || !g->probe_active)
		return;
	g->probe_contact = ok == 1;
	if (g->probe_contact)
		memcpy(g->probe_pos, p, sizeof p);
}

/* The probe stopped on contact: rise, then set the modal state again. */
static void probe_touched(mill_t *m, const char *note)
{
	grbl_t *g = G(m);
	char retract_note[96] = "", line[64], text[256];
	double z = clip_axis(m, 2, g->probe_pos[2] + g->probe_retract, retract_note, sizeof retract_note);
	snprintf(text, sizeof text, "probe touched at Z %.3f (machine)%s%s%s%s", g->probe_pos[2], note[0] ? "; " : "",
		 note, retract_note[0] ? "; retract " : "", retract_note);
	snprintf(line, sizeof line, "G90G0Z%.3f", z - g->wco[2]);
	int r = grbl_queue_request(m, line, MILL_REQUEST_PROBE, ACT_STEP, NULL);
	if (r >= 0)
		r = grbl_queue_request(m, g->modal_before[0] ? g->modal_before : "G90", MILL_REQUEST_PROBE, ACT_FINISH,
				       text);
	if (r < 0) {
		grbl_drop_request(g, MILL_REQUEST_PROBE);
		finish_request(m, MILL_REQUEST_PROBE, r, "probe touched, but the retract could not be queued");
	}
}

/* ---------------------------------------------------------------- work zero */

int grbl_set_work_zero(mill_t *m, unsigned axes_mask, const double value[3])
{
	int r;
	grbl_t *g = idle_for(m, "work zero", false, &r);
	if (!g)
		return r;
	if (g->zero_active)
		return log_error(-EBUSY, "%s: work zero: one is already being set", m->device);
	if (!valid_mask(axes_mask))
		return log_error(-EINVAL, "%s: work zero: axes mask %u names no axis (bit 0 X, bit 1 Y, bit 2 Z)",
				 m->device, axes_mask);
	char line[LINE_MAX_BYTES];
	int n = snprintf(line, sizeof line, "G10L20P1");
	for (int i = 0; i < 3; i++) {
		if (!(axes_mask & (1u << i)))
			continue;
		if (!isfinite(value[i]))
			return log_error(-EINVAL, "%s: work zero: the %c value is not a number", m->device, axis_names[i]);
		n += snprintf(line + n, sizeof line - (size_t)n, "%c%.4f", axis_names[i], value[i]);
	}
	r = queue_and_send(m, line, MILL_REQUEST_WORK_ZERO, ACT_ZERO, NULL);
	if (r < 0)
		return r;
	g->zero_active = true;
	return 0;
}

/* `$G` then `$#`: the active coordinate system and every offset. */
static int reread_offsets(mill_t *m, int request)
{
	int r = grbl_queue_request(m, "$G", request, ACT_STEP, NULL);
	return r < 0 ? r : grbl_queue_request(m, "$#", request, ACT_REREAD_DONE, NULL);
}

/* [G54:x,y,z] .. [G59:], [TLO:z] from `$#` (G54 also goes to mill_info_t). */
void grbl_offsets_line(mill_t *m, const char *line)
{
	grbl_t *g = G(m);
	int cs;
	if (sscanf(line, "[G5%d:", &cs) == 1 && cs >= 4 && cs <= 9) {
		double *v = g->coord[cs - 4];
		sscanf(line + 5, "%lf,%lf,%lf", &v[0], &v[1], &v[2]);
		if (cs == 4) {
			memcpy(m->info.g54, v, sizeof m->info.g54);
			m->info.have_g54 = true;
		}
	} else if (!strncmp(line, "[TLO:", 5))
		sscanf(line + 5, "%lf", &g->tlo);
}

/* The work offset from what `$G` and `$#` said, and the work position with it. */
static void work_offset_from_offsets(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->modal_cs < 0)
		return;
	for (int i = 0; i < 3; i++) {
		g->wco[i] = g->coord[g->modal_cs][i] + g->g92[i] + (i == 2 ? g->tlo : 0);
		m->status.wpos[i] = m->status.mpos[i] - g->wco[i];
	}
	g->have_wco = true;
	g->wco_stale = false;
}

/* ---------------------------------------------------------------- answers */

void grbl_command_answered(mill_t *m, const struct sent *line, int code)
{
	grbl_t *g = G(m);
	char text[256];
	bool is_probe = line->request == MILL_REQUEST_PROBE;
	if ((is_probe && !g->probe_active) || (line->request == MILL_REQUEST_WORK_ZERO && !g->zero_active))
		return;  /* answered already (a probe at its alarm) */
	if (line->homing) {
		/* GRBL answers no `?` while it homes: the poll sent meanwhile is
		 * lost, and without a new one the status would stay the one from
		 * before homing until the lost reply is given up on */
		g->status_sent_at = 0;
		grbl_send_realtime(m, RT_STATUS);
	}
	if (is_jog(line) && g->jog_recancel) {
		g->jog_recancel--;
		grbl_send_realtime(m, RT_JOG_CANCEL_AND_STATUS);  /* it was parsed after the cancel */
	}
	if (code) {
		snprintf(text, sizeof text, "error:%d: %s", code, grbl_error_text(code));
		if (line->request == REQUEST_NONE) {
			log_warning(-EPROTO, "%s: the controller refused a line of the driver's own: %s", m->device, text);
			return;
		}
		grbl_drop_request(g, line->request);
		if (is_jog(line))
			g->jog_end_valid = false;
		finish_request(m, line->request, is_probe ? -EINVAL : code, text);
		return;
	}
	if (line->setting[0])
		grbl_setting_acknowledged(m, line->setting);
	if (line->sets_offset)
		g->wco_stale = true;
	switch ((enum action)line->action) {
	case ACT_STEP:
		return;
	case ACT_PROBE:
		if (g->probe_contact)
			probe_touched(m, line->note);
		else
			finish_request(m, MILL_REQUEST_PROBE, -ENOENT, "probe: the controller reported no contact");
		return;
	case ACT_ZERO:
		if (reread_offsets(m, line->request) < 0)
			finish_request(m, line->request, -ENOMEM, "work zero set, but `$#` could not be read again");
		return;
	case ACT_REREAD_DONE:
		work_offset_from_offsets(m);
		if (line->request == REQUEST_NONE)
			return;
		snprintf(text, sizeof text, "work zero set: G54 X%.3f Y%.3f Z%.3f; work position X%.3f Y%.3f Z%.3f",
			 m->info.g54[0], m->info.g54[1], m->info.g54[2], m->status.wpos[0], m->status.wpos[1],
			 m->status.wpos[2]);
		finish_request(m, line->request, 0, text);
		return;
	case ACT_FINISH:
		if (line->sets_offset)
			reread_offsets(m, REQUEST_NONE);  /* mill_info_t and wpos follow the new offset */
		finish_request(m, line->request, 0, line->note[0] ? line->note : "ok");
		return;
	}
}

/* ---------------------------------------------------------------- the spindle stop */

int grbl_spindle_stop(mill_t *m)
{
	grbl_t *g = grbl_connected(m);
	if (!g || g->phase != PHASE_READY)
		return log_error(-ENOTCONN, "%s: spindle stop: the controller is not connected", m->device);
	if (g->spindle_stop == SPINDLE_STOP_NONE) {
		g->spindle_stop = SPINDLE_STOP_WATCHING;
		g->spindle_hold_sent = g->spindle_stop_sent = false;
	}
	g->spindle_deadline = g->now + 2u * m->cfg.stall_timeout_ms * 1000u;
	bool moving = m->status.state == MILL_RUN || m->status.state == MILL_JOG;
	if (moving && !g->spindle_hold_sent) {
		g->spindle_hold_sent = true;
		grbl_send_realtime(m, RT_HOLD_AND_STATUS);  /* GRBL ignores 0x9E in motion */
	} else
		grbl_send_realtime(m, RT_STATUS);  /* the next report takes the next step */
	return 0;
}

static void spindle_step(mill_t *m, const char *realtime)
{
	grbl_t *g = G(m);
	g->spindle_deadline = g->now + 2u * m->cfg.stall_timeout_ms * 1000u;
	grbl_send_realtime(m, realtime);
}

/* A status report while a spindle stop is under way: done if the spindle
 * stands, else the step for this state. */
static void spindle_stop_status(mill_t *m, mill_state_t state, bool hold_complete)
{
	grbl_t *g = G(m);
	char text[128];
	if (m->status.spindle <= 0) {
		snprintf(text, sizeof text, "spindle stopped (%s)", mill_state_name(state));
		finish_request(m, MILL_REQUEST_SPINDLE_STOP, 0, text);
		return;
	}
	switch (state) {
	case MILL_RUN:
	case MILL_JOG:
		if (!g->spindle_hold_sent) {
			g->spindle_hold_sent = true;
			spindle_step(m, RT_HOLD_AND_STATUS);
		}
		break;
	case MILL_HOLD:
		if (hold_complete && !g->spindle_override_on) {
			g->spindle_override_on = true;
			spindle_step(m, RT_SPINDLE_STOP_AND_STATUS);
		}
		break;
	case MILL_IDLE:
		if (!g->spindle_stop_sent && grbl_queue_request(m, "M5", MILL_REQUEST_SPINDLE_STOP, ACT_STEP, NULL) == 0) {
			g->spindle_stop_sent = true;
			g->spindle_deadline = g->now + 2u * m->cfg.stall_timeout_ms * 1000u;
		}
		break;
	case MILL_ALARM:
		/* no G-code in Alarm, no 0x9E outside Hold: a reset, from the standstill */
		g->spindle_stop = SPINDLE_STOP_RESETTING;
		spindle_step(m, RT_RESET);
		break;
	default:
		break;  /* Door, Sleep: GRBL stops it itself; Homing answers no `?` */
	}
}

void grbl_machine_status(mill_t *m, mill_state_t state, bool hold_complete)
{
	grbl_t *g = G(m);
	if (state != MILL_HOLD)
		g->spindle_override_on = false;  /* a cycle start restored the spindle */
	if (state == MILL_IDLE && !g->n_commands && !g->sent_count)
		g->jog_end_valid = false;
	if (g->spindle_stop == SPINDLE_STOP_WATCHING)
		spindle_stop_status(m, state, hold_complete);
}

/* A banner: true if the spindle stop's own reset brought it. */
bool grbl_machine_reset_expected(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->spindle_stop != SPINDLE_STOP_RESETTING)
		return false;
	g->spindle_stop = SPINDLE_STOP_WATCHING;
	grbl_drop_commands(g);
	spindle_step(m, RT_STATUS);
	return true;
}

/* ALARM:N arrived: a probe under way ends with it. */
void grbl_machine_alarm(mill_t *m, int code, const char *text)
{
	grbl_t *g = G(m);
	char why[320];
	g->jog_end_valid = false;
	if (g->zero_active) {
		snprintf(why, sizeof why, "work zero: ALARM:%d: %s", code, text);
		finish_request(m, MILL_REQUEST_WORK_ZERO, -ECANCELED, why);
	}
	if (!g->probe_active)
		return;
	snprintf(why, sizeof why, "probe: ALARM:%d: %s", code, text);
	finish_request(m, MILL_REQUEST_PROBE, code == GRBL_ALARM_PROBE_FAIL_CONTACT ? -ENOENT
					      : code == GRBL_ALARM_PROBE_FAIL_INITIAL ? -EIO : -ECANCELED, why);
}

/* A reset, a cancel or a lost port: what was under way cannot finish. A
 * spindle stop survives a reset (which stops the spindle: the next report
 * confirms it), not a lost port. */
void grbl_machine_abort(mill_t *m, int error, const char *why)
{
	grbl_t *g = G(m);
	char text[256];
	g->jog_end_valid = false;
	g->jog_recancel = 0;
	if (g->probe_active) {
		snprintf(text, sizeof text, "probe: %s", why);
		finish_request(m, MILL_REQUEST_PROBE, error, text);
	}
	if (g->zero_active) {
		snprintf(text, sizeof text, "work zero: %s", why);
		finish_request(m, MILL_REQUEST_WORK_ZERO, error, text);
	}
	if (g->spindle_stop != SPINDLE_STOP_NONE && g->fd < 0) {
		snprintf(text, sizeof text, "spindle stop: %s", why);
		finish_request(m, MILL_REQUEST_SPINDLE_STOP, error, text);
	}
}

void grbl_machine_timers(mill_t *m)
{
	grbl_t *g = G(m);
	if (g->spindle_stop == SPINDLE_STOP_NONE || g->now < g->spindle_deadline)
		return;
	char text[192];
	snprintf(text, sizeof text, "spindle stop: the controller still reports %.0f rpm (%s) after %.1f s",
		 m->status.spindle, mill_state_name(m->status.state), 2 * m->cfg.stall_timeout_ms / 1000.0);
	log_warning(-ETIMEDOUT, "%s: %s", m->device, text);
	finish_request(m, MILL_REQUEST_SPINDLE_STOP, -ETIMEDOUT, text);
}

uint64_t grbl_machine_deadline(const mill_t *m)
{
	const grbl_t *g = G(m);
	return g->spindle_stop == SPINDLE_STOP_NONE ? UINT64_MAX : g->spindle_deadline;
}
