/*
 * protocol.c — pitmill-sim's serial side, after GRBL's serial.c, protocol.c
 * and system.c.
 *
 * Bytes arrive in sim_receive(). Real-time bytes are acted on there and
 * then, as GRBL's receive interrupt does: `?` prints a status report, `!`
 * starts a feed hold (or ends a jog), `~` resumes from Hold:0, 0x18 resets,
 * 0x85 cancels a jog, 0x9E (spindle stop override) stops the spindle in a
 * completed hold until the cycle resumes; the other bytes ≥ 0x80 (feed,
 * rapid and spindle overrides) are taken out. Every other byte goes into the 128-byte
 * receive buffer — and when that is full the byte is lost, as on the real
 * board, which cannot refuse what the wire delivers. The loss is counted.
 *
 * sim_process_input() is GRBL's main loop: it moves characters from the
 * receive buffer into the line buffer, and executes a line at its newline.
 * A line that must wait for the planner stays in the line buffer unanswered
 * (and the receive buffer fills behind it): `ok` means "in the planner".
 *
 * Alarms. A limit alarm (ALARM:1 hard, ALARM:2 soft) is critical: motion
 * stops, the planner is dropped, and nothing but a reset is accepted; after
 * the reset the controller stays in Alarm until `$X` or `$H`. A reset while
 * moving raises ALARM:3 (position no longer guaranteed). With homing enabled
 * ($22=1) the controller powers up in Alarm. A limit alarm also stops the
 * spindle (GRBL resets); a probe alarm (ALARM:4, ALARM:5) does not.
 *
 * Jogging ($J=, after GRBL's jog.c): only in Idle or Jog, a G1-like move
 * that leaves the modal state alone, in state Jog; G-code lines meanwhile
 * are error:9. 0x85 or a feed hold decelerates it to a stop, then the jog
 * blocks are flushed and the state is Idle. With soft limits a jog past the
 * travel is error:15, not an alarm.
 */
#include "drivers/sim/sim.h"
#include "drivers/gcode_line.h"
#include "drivers/grbl.h"

#include "common/macro.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#define OUT_LIMIT (1u << 20)

void sim_printf(sim_t *sim, const char *fmt, ...)
{
	char buf[512];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(buf, sizeof buf, fmt, ap);
	va_end(ap);
	if (n <= 0)
		return;
	size_t len = MIN((size_t)n, sizeof buf - 1);
	if (sim->out_len + len > OUT_LIMIT)
		return;  /* nobody is reading: like a UART, drop what cannot be sent */
	if (sim->out_len + len > sim->out_cap) {
		size_t cap = MAX(sim->out_cap * 2, sim->out_len + len + 1024);
		char *p = realloc(sim->out, cap);
		if (!p)
			return;
		sim->out = p;
		sim->out_cap = cap;
	}
	memcpy(sim->out + sim->out_len, buf, len);
	sim->out_len += len;
}

void sim_answer(sim_t *sim, int status)
{
	if (status) {
		sim->errors++;
		sim_printf(sim, "error:%d\r\n", status);
		return;
	}
	sim->oks++;
	/* --garble-ok-every: one bit flipped on the wire, 'k' arrives as 'j' */
	if (sim->garble_every && sim->oks % sim->garble_every == 0)
		sim_printf(sim, "oj\r\n");
	else
		sim_printf(sim, "ok\r\n");
}

void sim_raise_alarm(sim_t *sim, int code, bool critical)
{
	sim_planner_flush(sim);
	sim->hold = false;
	sim->state = SIM_ALARM;
	sim->alarm = code;
	sim->critical = critical;
	sim->alarms++;
	sim->answer_after_dwell = sim->answer_after_home = sim->answer_after_probe = false;
	sim->probing = sim->probe_touched = sim->jog_cancel = false;
	sim_printf(sim, "ALARM:%d\r\n", code);
	if (critical) {
		sim->gc.spindle_dir = 0;  /* GRBL's reset after a limit alarm stops the spindle */
		sim_printf(sim, "[MSG:Reset to continue]\r\n");
	}
}

static void flush_input(sim_t *sim)
{
	sim->rx_len = sim->line_len = 0;
	sim->line_pending = false;
	sim->answer_after_dwell = sim->answer_after_home = sim->answer_after_probe = false;
	sim->probing = sim->probe_touched = sim->jog_cancel = sim->spindle_stop_ovr = false;
}

static void print_banner(sim_t *sim)
{
	sim_printf(sim, "\r\n" SIM_BANNER "\r\n");
	if (sim->state == SIM_ALARM)
		sim_printf(sim, "[MSG:'$H'|'$X' to unlock]\r\n");
}

void sim_power_on(sim_t *sim)
{
	sim->boots++;
	memset(sim->mpos, 0, sizeof sim->mpos);
	memset(sim->g92, 0, sizeof sim->g92);
	sim_planner_flush(sim);
	flush_input(sim);
	sim_gcode_reset(sim);
	sim->hold = sim->check_mode = sim->critical = false;
	sim->plunging = false;
	sim->state = sim->setting[22] != 0 ? SIM_ALARM : SIM_IDLE;
	sim->alarm = 0;
	print_banner(sim);
}

void sim_reset(sim_t *sim)
{
	bool moving = sim->state == SIM_RUN || (sim->state == SIM_HOLD && sim->speed > 0);
	int alarm = sim->state == SIM_HOME ? GRBL_ALARM_HOMING_FAIL_RESET : moving ? GRBL_ALARM_ABORT_CYCLE : 0;
	bool was_alarm = sim->state == SIM_ALARM;
	sim_planner_flush(sim);
	flush_input(sim);
	sim_gcode_reset(sim);
	memset(sim->g92, 0, sizeof sim->g92);
	sim->hold = sim->check_mode = sim->critical = false;
	sim->resets++;
	if (alarm)
		sim_raise_alarm(sim, alarm, false);
	sim->state = alarm || was_alarm ? SIM_ALARM : SIM_IDLE;
	print_banner(sim);
}

void sim_report_status(sim_t *sim)
{
	static const char *const names[] = { [SIM_IDLE] = "Idle", [SIM_RUN] = "Run", [SIM_HOLD] = "Hold",
		[SIM_ALARM] = "Alarm", [SIM_HOME] = "Home", [SIM_CHECK] = "Check", [SIM_JOG] = "Jog" };
	if (sim->state == SIM_HOME)
		return;  /* GRBL does not answer during homing */
	int mask = (int)sim->setting[10];
	double wco[3], pos[3];
	sim_wco(sim, wco);
	for (int i = 0; i < 3; i++)
		pos[i] = mask & GRBL_REPORT_MPOS ? sim->mpos[i] : sim->mpos[i] - wco[i];
	char state[16];
	if (sim->state == SIM_HOLD)
		snprintf(state, sizeof state, "Hold:%d", sim->speed > 0 ? 1 : 0);
	else
		snprintf(state, sizeof state, "%s", names[sim->state]);
	char buf[256];
	size_t n = (size_t)snprintf(buf, sizeof buf, "<%s|%s:%.3f,%.3f,%.3f", state,
				    mask & GRBL_REPORT_MPOS ? "MPos" : "WPos", pos[0], pos[1], pos[2]);
	if (mask & GRBL_REPORT_BUFFER)
		n += (size_t)snprintf(buf + n, sizeof buf - n, "|Bf:%d,%d", SIM_PLANNER_BLOCKS - sim->count,
				      SIM_RX_SIZE - (int)sim->rx_len);
	/* the spindle-stop override acts once the hold has completed */
	bool spindle_held = sim->spindle_stop_ovr && sim->state == SIM_HOLD && sim->speed == 0;
	n += (size_t)snprintf(buf + n, sizeof buf - n, "|FS:%.0f,%.0f", sim->speed * 60,
			      sim->gc.spindle_dir && !spindle_held ? sim->gc.spindle : 0);
	/* like GRBL, the work offset now and then, and whenever it changed */
	if (sim->reports++ % 10 == 0 || memcmp(wco, sim->last_wco, sizeof wco)) {
		n += (size_t)snprintf(buf + n, sizeof buf - n, "|WCO:%.3f,%.3f,%.3f", wco[0], wco[1], wco[2]);
		memcpy(sim->last_wco, wco, sizeof wco);
	}
	sim_printf(sim, "%s>\r\n", buf);
}

static void jog_cancel(sim_t *sim)
{
	if (sim->state != SIM_JOG)
		return;
	sim->hold = true;
	sim->jog_cancel = true;
}

static void spindle_stop_override(sim_t *sim)
{
	if (sim->state == SIM_HOLD)
		sim->spindle_stop_ovr = !sim->spindle_stop_ovr;  /* GRBL's toggle */
}

static void feed_hold(sim_t *sim)
{
	if (sim->state == SIM_JOG) {
		jog_cancel(sim);  /* a hold ends a jog */
		return;
	}
	if (sim->state == SIM_RUN || sim->state == SIM_IDLE) {
		sim->hold = true;
		sim->state = SIM_HOLD;
	}
}

static void cycle_start(sim_t *sim)
{
	if (sim->state != SIM_HOLD || sim->speed > 0)
		return;  /* only from Hold:0 */
	sim->hold = false;
	sim->spindle_stop_ovr = false;  /* the spindle turns again */
	sim->state = sim->count ? SIM_RUN : SIM_IDLE;
}

void sim_receive(sim_t *sim, const unsigned char *buf, size_t n)
{
	for (size_t i = 0; i < n; i++) {
		unsigned char c = buf[i];
		switch (c) {
		case GRBL_RT_STATUS: sim_report_status(sim); break;
		case GRBL_RT_FEED_HOLD: feed_hold(sim); break;
		case GRBL_RT_CYCLE_START: cycle_start(sim); break;
		case GRBL_RT_RESET: sim_reset(sim); break;
		case GRBL_RT_JOG_CANCEL: jog_cancel(sim); break;
		case GRBL_RT_SPINDLE_STOP: spindle_stop_override(sim); break;
		default:
			if (c >= 0x80)
				break;  /* overrides and other extended real-time commands */
			if (sim->rx_len < SIM_RX_SIZE)
				sim->rx[sim->rx_len++] = (char)c;
			else
				sim->overflow_bytes++;
		}
	}
}

static bool idle_or_alarm(const sim_t *sim) { return sim->state == SIM_IDLE || sim->state == SIM_ALARM; }

static int reset_settings(sim_t *sim, const char *what)
{
	double coord[6][3], g28[3], g30[3], setting[SIM_SETTINGS];
	memcpy(coord, sim->coord, sizeof coord);
	memcpy(g28, sim->g28, sizeof g28);
	memcpy(g30, sim->g30, sizeof g30);
	memcpy(setting, sim->setting, sizeof setting);
	sim_settings_defaults(sim);
	if (!strcmp(what, "$")) {
		memcpy(sim->coord, coord, sizeof coord);
		memcpy(sim->g28, g28, sizeof g28);
		memcpy(sim->g30, g30, sizeof g30);
	} else if (!strcmp(what, "#"))
		memcpy(sim->setting, setting, sizeof setting);
	else if (strcmp(what, "*"))
		return GRBL_ERR_INVALID_STATEMENT;
	sim_settings_save(sim);
	return 0;
}

/* '$' lines: GRBL's system commands. */
static int system_command(sim_t *sim, const char *c)
{
	if (!strcmp(c, "$")) {
		sim_printf(sim, "[HLP:$$ $# $G $I $N $x=val $Nx=line $J=line $SLP $C $X $H ~ ! ? ctrl-x]\r\n");
		return 0;
	}
	if (!strcmp(c, "$G")) {
		const sim_gc_t *g = &sim->gc;
		sim_printf(sim, "[GC:G%s G%d G%d G%d G%d G94 M%d M%d T%d F%.0f S%.0f]\r\n",
			   g->motion < 0 ? "80" : g->motion == 382 ? "38.2" : g->motion ? "1" : "0",
			   54 + g->coord, g->plane, g->unit > 1 ? 20 : 21, g->incremental ? 91 : 90,
			   g->spindle_dir ? g->spindle_dir : 5, g->coolant ? g->coolant : 9, g->tool, g->feed / g->unit,
			   g->spindle);
		return 0;
	}
	if (!strcmp(c, "$C")) {
		if (sim->state == SIM_CHECK) {
			sim_printf(sim, "[MSG:Disabled]\r\n");
			sim_answer(sim, 0);
			sim_reset(sim);  /* leaving check mode resets, as in GRBL */
			return SIM_NO_ANSWER;
		}
		if (sim->state != SIM_IDLE)
			return GRBL_ERR_IDLE_ERROR;
		sim->state = SIM_CHECK;
		sim->check_mode = true;
		sim_printf(sim, "[MSG:Enabled]\r\n");
		return 0;
	}
	if (!strcmp(c, "$X")) {
		if (sim->state == SIM_ALARM) {
			sim->state = SIM_IDLE;
			sim->alarm = 0;
			sim_printf(sim, "[MSG:Caution: Unlocked]\r\n");
		}
		return 0;
	}
	if (!strcmp(c, "$H")) {
		if (sim->setting[22] == 0)
			return GRBL_ERR_SETTING_DISABLED;
		if (!idle_or_alarm(sim))
			return GRBL_ERR_IDLE_ERROR;
		/* seek over the longest axis at $25, then locate at $24 over the pull-off */
		double longest = MAX(sim->setting[130], MAX(sim->setting[131], sim->setting[132]));
		sim->state = SIM_HOME;
		sim->home_until = sim->time + longest / sim->setting[25] * 60 + 2 * sim->setting[27] / sim->setting[24] * 60;
		sim->answer_after_home = true;
		return SIM_DEFERRED;
	}
	if (!strncmp(c, "$J=", 3)) {
		if (sim->state != SIM_IDLE && sim->state != SIM_JOG)
			return GRBL_ERR_IDLE_ERROR;
		return sim_jog_execute(sim, c + 3);
	}
	if (!idle_or_alarm(sim))
		return GRBL_ERR_IDLE_ERROR;
	if (!strcmp(c, "$$")) {
		sim_report_settings(sim);
		return 0;
	}
	if (!strcmp(c, "$#")) {
		sim_report_offsets(sim);
		return 0;
	}
	if (!strcmp(c, "$I")) {
		sim_printf(sim, "[VER:" SIM_VERSION ".20190825:]\r\n[OPT:V,%d,%d]\r\n", SIM_PLANNER_BLOCKS, SIM_RX_SIZE);
		return 0;
	}
	if (!strcmp(c, "$N")) {
		sim_printf(sim, "$N0=\r\n$N1=\r\n");
		return 0;
	}
	if (!strncmp(c, "$RST=", 5))
		return reset_settings(sim, c + 5);
	if (c[1] >= '0' && c[1] <= '9') {
		char *end;
		long id = strtol(c + 1, &end, 10);
		if (*end != '=')
			return GRBL_ERR_INVALID_STATEMENT;
		const char *p = end + 1;
		char letter;
		double value;
		/* read the value the way a G-code number is read */
		char word[64];
		snprintf(word, sizeof word, "V%s", p);
		p = word;
		if (gcode_next_word(&p, &letter, &value) <= 0 || *p)
			return GRBL_ERR_BAD_NUMBER_FORMAT;
		if (id < 0 || id >= SIM_SETTINGS)
			return GRBL_ERR_INVALID_STATEMENT;
		int r = sim_setting_set(sim, (int)id, value);
		if (r == 0)
			sim_settings_save(sim);
		return r;
	}
	return GRBL_ERR_INVALID_STATEMENT;  /* $SLP, $Nx=, $I=: not simulated */
}

static int execute_line(sim_t *sim)
{
	if (sim->line_len >= sizeof sim->line)
		return GRBL_ERR_OVERFLOW;
	if (strlen(sim->line) >= SIM_LINE_MAX)
		return GRBL_ERR_OVERFLOW;
	if (!sim->line[0])
		return 0;
	/* GRBL writes EEPROM with interrupts off: bytes on the wire meanwhile
	 * are lost. Input already waiting behind such a line means the host did
	 * not wait for its `ok`; count it (a real board could have lost bytes). */
	if (sim->rx_len && gcode_writes_eeprom(sim->line))
		sim->eeprom_writes_with_input++;
	if (sim->line[0] == '$')
		return system_command(sim, sim->line);
	if (sim->state == SIM_ALARM || sim->state == SIM_JOG)
		return GRBL_ERR_SYSTEM_GC_LOCK;
	return sim_gcode_execute(sim, sim->line);
}

/* Takes the next complete line out of the receive buffer, compacted.
 * Returns false if no newline has arrived yet. */
static bool take_line(sim_t *sim)
{
	size_t i = 0;
	bool complete = false;
	char raw[sizeof sim->line];
	memcpy(raw, sim->line, MIN(sim->line_len, sizeof raw - 1));
	while (i < sim->rx_len) {
		char c = sim->rx[i++];
		if (c == '\n' || c == '\r') {
			complete = true;
			break;
		}
		if (sim->line_len < sizeof raw - 1)
			raw[sim->line_len] = c;
		sim->line_len++;
	}
	memmove(sim->rx, sim->rx + i, sim->rx_len - i);
	sim->rx_len -= i;
	raw[MIN(sim->line_len, sizeof raw - 1)] = 0;
	if (!complete) {
		memcpy(sim->line, raw, sizeof raw);
		return false;
	}
	gcode_compact(raw, sim->line, sizeof sim->line);
	return true;
}

void sim_process_input(sim_t *sim)
{
	while (!sim->critical && !sim->stall_due && !sim->drop_due &&
	       !sim->answer_after_dwell && !sim->answer_after_home && !sim->answer_after_probe) {
		if (!sim->line_pending) {
			if (!take_line(sim))
				return;
			sim->line_pending = true;
			if (sim->line[0] && sim->line[0] != '$') {
				sim->gcode_lines++;
				if (sim->reset_at && sim->gcode_lines == sim->reset_at) {
					sim->reset_at = 0;
					sim_reset(sim);  /* drops this line with the rest of the input */
					return;
				}
				if (sim->alarm_at && sim->gcode_lines == sim->alarm_at) {
					sim->line_pending = false;
					sim->line_len = 0;
					sim_raise_alarm(sim, GRBL_ALARM_HARD_LIMIT, true);
					return;
				}
				if (sim->stall_at && sim->gcode_lines == sim->stall_at) {
					sim->stall_due = true;
					return;
				}
			}
		}
		int status = execute_line(sim);
		if (status == SIM_BLOCKED)
			return;
		sim->line_pending = false;
		sim->line_len = 0;
		if (status != SIM_DEFERRED && status != SIM_NO_ANSWER)
			sim_answer(sim, status);
		if (sim->drop_after && sim->gcode_lines >= sim->drop_after)
			sim->drop_due = true;
		if (sim->unplug_at && sim->gcode_lines >= sim->unplug_at) {
			sim->unplug_due = true;  /* the board itself runs on */
			sim->unplug_at = 0;
		}
	}
}

void sim_probe_finished(sim_t *sim)
{
	sim_planner_flush(sim);
	sim->hold = sim->probing = sim->answer_after_probe = false;
	sim->probe_ok = sim->probe_touched;
	sim->probe_touched = false;
	memcpy(sim->gc.pos, sim->mpos, sizeof sim->gc.pos);  /* GRBL syncs its parser to where it stopped */
	if (!sim->probe_ok) {
		memcpy(sim->probe_pos, sim->mpos, sizeof sim->probe_pos);
		sim_raise_alarm(sim, GRBL_ALARM_PROBE_FAIL_CONTACT, false);
	} else
		sim->state = SIM_IDLE;
	sim_printf(sim, "[PRB:%.3f,%.3f,%.3f:%d]\r\n", sim->probe_pos[0], sim->probe_pos[1], sim->probe_pos[2],
		   sim->probe_ok ? 1 : 0);
	sim_answer(sim, 0);  /* GRBL answers the G38.2 line either way */
	sim->empty_since = sim->time;
}
