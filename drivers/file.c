/*
 * file.c — the file "mill": writes the program out instead of cutting it.
 *
 * This is the paper's offline workflow: the program goes to a file that is
 * carried to the machine's own sender. The file is written atomically, so a
 * half-written program never sits where a person would pick it up. There is
 * no controller to ask, so "executed" means "written": after the write every
 * line counts as executed and the job is DONE. Events come from
 * mill_dispatch() (the deadline is "now" whenever one is due), never from
 * inside mill_open() or mill_start(), like every other driver.
 */
#include "drivers/mill_driver.h"

#include "common/fileio.h"
#include "common/log.h"

#include <string.h>

typedef struct file_mill {
	char *program;           /* lines joined with newlines, waiting to be written */
	size_t len, n_lines;
	bool connect_due, write_due;
} file_mill_t;

static file_mill_t *F(const mill_t *m) { return m->priv; }

static int file_open(mill_t *m)
{
	file_mill_t *f = calloc(1, sizeof *f);
	if (!f)
		return -ENOMEM;
	f->connect_due = true;
	m->priv = f;
	m->status.state = MILL_CONNECTING;
	snprintf(m->info.firmware, sizeof m->info.firmware, "file");
	return 0;
}

static void file_close(mill_t *m)
{
	file_mill_t *f = F(m);
	if (f)
		free(f->program);
	free(f);
}

static int file_fd(const mill_t *m) { return -1; }
static short file_poll_events(const mill_t *m) { return 0; }

static uint64_t file_next_deadline(const mill_t *m)
{
	const file_mill_t *f = F(m);
	return f->connect_due || f->write_due ? 0 : UINT64_MAX;
}

static int file_dispatch(mill_t *m, uint64_t now)
{
	file_mill_t *f = F(m);
	if (f->connect_due) {
		f->connect_due = false;
		m->status.state = MILL_IDLE;
		mill_emit(m, MILL_EVENT_CONNECTED, 0, 0, "file");
	}
	if (!f->write_due)
		return 0;
	f->write_due = false;
	int r = write_file_atomic(m->device, f->program, f->len, 0644);
	free(f->program);
	f->program = NULL;
	if (r < 0) {
		char text[512];
		snprintf(text, sizeof text, "cannot write the program to %s: %s", m->device, strerror(-r));
		mill_emit(m, MILL_EVENT_ALARM, 0, 0, text);
		return log_error(r, "%s", text);
	}
	mill_set_executed(m, f->n_lines);
	mill_emit(m, MILL_EVENT_DONE, 0, 0, "program written");
	return 0;
}

static int file_start(mill_t *m, const char *const *lines, size_t n_lines)
{
	file_mill_t *f = F(m);
	if (f->write_due)
		return -EBUSY;
	size_t len = 0;
	for (size_t i = 0; i < n_lines; i++)
		len += strlen(lines[i]) + 1;
	char *p = malloc(len + 1);
	if (!p)
		return -ENOMEM;
	size_t at = 0;
	for (size_t i = 0; i < n_lines; i++) {
		size_t n = strlen(lines[i]);
		memcpy(p + at, lines[i], n);
		at += n;
		p[at++] = '\n';
	}
	free(f->program);
	f->program = p;
	f->len = at;
	f->n_lines = n_lines;
	f->write_due = true;
	return 0;
}

static int file_unsupported(mill_t *m) { return -EOPNOTSUPP; }
static int file_command(mill_t *m, const char *line, mill_request_t request) { return -EOPNOTSUPP; }

const struct mill_ops mill_file_ops = {
	.name = "file",
	.open = file_open,
	.close = file_close,
	.fd = file_fd,
	.poll_events = file_poll_events,
	.next_deadline = file_next_deadline,
	.dispatch = file_dispatch,
	.start = file_start,
	.hold = file_unsupported,
	.resume = file_unsupported,
	.cancel = file_unsupported,
	.command = file_command,
};
