/*
 * grbl_wire.c — the GRBL driver's bytes on the wire.
 *
 * Lines go into an output buffer and, as they do, into a ring of lines in
 * flight (sent, not yet answered), which the answers retire oldest first:
 * GRBL answers every line, in order, with `ok` or `error:N`. Whether a line
 * may go out now is window_allows()'s: under character counting while the
 * bytes in flight stay below GRBL's receive buffer, under send-response
 * while nothing is in flight, and a line that writes EEPROM only alone.
 *
 * Real-time bytes (`?`, `!`, `~`, 0x18) bypass the line queue: they are
 * written at once, between any two bytes of a line, and GRBL acts on them
 * on arrival. Status is polled at status_hz (at most 5 Hz).
 *
 * Reading splits what arrives into lines and hands each to
 * grbl_line_received() (grbl_report.c). End of file or EIO on the port is
 * a disconnect: everything in flight is forgotten and DISCONNECTED raised.
 */
#include "drivers/grbl_internal.h"

static int out_append(grbl_t *g, const char *s, size_t n)
{
	if (g->out_len + n > g->out_cap) {
		size_t cap = MAX(g->out_cap * 2, g->out_len + n + 256);
		char *p = realloc(g->out, cap);
		if (!p)
			return -ENOMEM;
		g->out = p;
		g->out_cap = cap;
	}
	memcpy(g->out + g->out_len, s, n);
	g->out_len += n;
	return 0;
}

/* Writes pending real-time bytes first (they may go between the bytes of a
 * half-written line), then queued line bytes. */
void grbl_flush_output(mill_t *m)
{
	grbl_t *g = G(m);
	while (g->fd >= 0 && (g->rt_len || g->out_len)) {
		char *buf = g->rt_len ? g->rt : g->out;
		size_t *len = g->rt_len ? &g->rt_len : &g->out_len;
		ssize_t w = write(g->fd, buf, *len);
		if (w < 0) {
			if (errno == EAGAIN || errno == EINTR)
				return;
			char why[128];
			snprintf(why, sizeof why, "write to %s failed: %s", m->device, strerror(errno));
			grbl_disconnect(m, why);
			return;
		}
		memmove(buf, buf + w, *len - (size_t)w);
		*len -= (size_t)w;
	}
}

/* Real-time bytes go out in one write, so "!?" reaches GRBL as one burst and
 * the status report describes the moment of the hold. */
void grbl_send_realtime(mill_t *m, const char *bytes)
{
	grbl_t *g = G(m);
	if (g->fd < 0)
		return;
	for (const char *c = bytes; *c && g->rt_len < sizeof g->rt; c++) {
		g->rt[g->rt_len++] = *c;
		if (*c == GRBL_RT_STATUS)
			g->status_sent_at = g->now ? g->now : 1;
	}
	grbl_flush_output(m);
}

/* The dwell of a `G4 P<seconds>` line in ms, 0 for any other line. */
static uint32_t dwell_ms(const char *compact)
{
	const char *p = compact;
	char letter;
	double v, seconds = 0;
	bool dwell = false;
	while (gcode_next_word(&p, &letter, &v) > 0) {
		if (letter == 'G' && v == 4)
			dwell = true;
		else if (letter == 'P')
			seconds = v;
	}
	return dwell && seconds > 0 ? (uint32_t)MIN(seconds * 1000 + 0.5, 4e9) : 0;
}

int grbl_send_line(mill_t *m, const char *text, size_t len, enum origin origin, size_t index, bool eeprom)
{
	grbl_t *g = G(m);
	if (g->sent_count == SENT_RING)
		return -ENOBUFS;
	int r = out_append(g, text, len);
	if (r < 0)
		return r;
	r = out_append(g, "\n", 1);
	if (r < 0)
		return r;
	struct sent *s = &g->sent[(g->sent_head + g->sent_count) % SENT_RING];
	*s = (struct sent){ .len = (unsigned short)(len + 1), .origin = (unsigned char)origin,
			    .eeprom = eeprom, .homing = !strcmp(text, "$H"), .index = index,
			    .sets_offset = origin == ORIGIN_USER && !strncmp(text, "G10L", 4), .dwell_ms = dwell_ms(text) };
	if (text[0] == '$' && ((text[1] >= '0' && text[1] <= '9') || !strncmp(text, "$RST=", 5)) && len < sizeof s->setting)
		memcpy(s->setting, text, len + 1);
	if (g->sent_count == 0)
		g->idle_unanswered_since = 0;
	g->idle_confirmed = false;
	g->sent_count++;
	g->sent_bytes += len + 1;
	return 0;
}

struct sent *grbl_oldest_sent(grbl_t *g) { return g->sent_count ? &g->sent[g->sent_head] : NULL; }

struct sent *grbl_newest_sent(grbl_t *g)
{
	return g->sent_count ? &g->sent[(g->sent_head + g->sent_count - 1) % SENT_RING] : NULL;
}

void grbl_retire_oldest(grbl_t *g)
{
	g->sent_bytes -= g->sent[g->sent_head].len;
	g->sent_head = (g->sent_head + 1) % SENT_RING;
	g->sent_count--;
}

void grbl_forget_in_flight(grbl_t *g)
{
	g->sent_head = g->sent_count = g->sent_bytes = 0;
	g->out_len = 0;
	g->idle_unanswered_since = 0;
	g->stall_reported = false;
}

/* Whether a line of `len` bytes (newline included) may go out now. A `$`
 * setting also waits for a status report that shows the machine idle with
 * nothing in flight: GRBL refuses `$x=` while it moves (error:8). */
bool grbl_window_allows(const mill_t *m, const char *text, size_t len, bool eeprom)
{
	const grbl_t *g = G(m);
	if (g->sent_count && (eeprom || g->sent[(g->sent_head + g->sent_count - 1) % SENT_RING].eeprom))
		return false;
	if (eeprom && text[0] == '$' && !g->idle_confirmed && g->phase == PHASE_READY)
		return false;
	if (!g->use_counting)
		return g->sent_count == 0;
	return g->sent_bytes + len < (size_t)m->info.rx_buffer;
}

void grbl_disconnect(mill_t *m, const char *why)
{
	grbl_t *g = G(m);
	if (g->fd < 0)
		return;
	close(g->fd);
	g->fd = -1;
	g->phase = PHASE_OFFLINE;
	if (g->job != JOB_NONE)
		g->job = JOB_STOPPED;
	g->cancel = CANCEL_NONE;
	grbl_forget_in_flight(g);
	grbl_drop_commands(g);
	g->rt_len = 0;
	log_warning(-EIO, "%s: %s", m->device, why);
	grbl_set_state(m, MILL_OFFLINE, false);
	grbl_machine_abort(m, -ENOTCONN, why);
	mill_emit(m, MILL_EVENT_DISCONNECTED, 0, 0, why);
}

void grbl_read_input(mill_t *m)
{
	grbl_t *g = G(m);
	for (;;) {
		if (g->in_len == sizeof g->in) {
			log_warning(-EMSGSIZE, "%s: a reply longer than %zu bytes (discarded)", m->device, sizeof g->in);
			g->in_len = 0;
		}
		ssize_t n = read(g->fd, g->in + g->in_len, sizeof g->in - g->in_len);
		if (n == 0 || (n < 0 && errno == EIO)) {
			grbl_disconnect(m, "the controller went away (end of file on the port)");
			return;
		}
		if (n < 0) {
			if (errno != EAGAIN && errno != EINTR) {
				char why[128];
				snprintf(why, sizeof why, "read failed: %s", strerror(errno));
				grbl_disconnect(m, why);
			}
			return;
		}
		g->last_rx = g->now;
		g->in_len += (size_t)n;
		char *start = g->in, *nl;
		while (g->fd >= 0 && (nl = memchr(start, '\n', g->in_len - (size_t)(start - g->in)))) {
			*nl = 0;
			if (nl > start && nl[-1] == '\r')
				nl[-1] = 0;
			grbl_line_received(m, start);
			start = nl + 1;
		}
		if (g->fd < 0)
			return;
		g->in_len -= (size_t)(start - g->in);
		memmove(g->in, start, g->in_len);
	}
}
