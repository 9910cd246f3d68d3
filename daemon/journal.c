/*
 * journal.c — pits.log, the record of the pits the machine has executed.
 *
 * One line per pit, its index, written as soon as the driver reports that
 * the pit's completing line has *executed* (never merely accepted), and
 * fdatasync'd by the daemon's writer thread (durable.h), so a feed hold
 * arriving meanwhile never waits behind the disk. A sync that fails is
 * told by the next journal_progress, which holds the job like a write
 * that fails; a power cut before the sync loses only lines of pits that
 * will be drilled again (repeated, never skipped). A resume starts at the journal's line count, so the
 * file is kept to whole lines: a write that fails part way (a full disk
 * takes what fits) is cut back to the last whole line, and a torn last line
 * left by a crash is cut when the journal is opened again to append — a
 * torn pit reads as not drilled (repeated, never skipped) and the next
 * record is never glued to it.
 *
 * The session (job_run.c) opens it when a job starts or resumes and hands
 * it the executed-line count from every PROGRESS event; it holds the job
 * when the journal cannot take a pit.
 */
#include "daemon/session_internal.h"
#include "daemon/spool.h"
#include "common/fileio.h"
#include "common/macro.h"

#include <fcntl.h>
#include <limits.h>
#include <string.h>

/* The length of the whole lines in fd: a torn tail (no newline) is not one. */
static off_t whole_lines_length(int fd, off_t len)
{
	char buf[512];
	while (len > 0) {
		off_t from = len > (off_t)sizeof buf ? len - (off_t)sizeof buf : 0;
		ssize_t n = pread(fd, buf, (size_t)(len - from), from);
		if (n <= 0)
			return n < 0 ? negative_errno() : -EIO;
		for (ssize_t i = n; i > 0; i--)
			if (buf[i - 1] == '\n')
				return from + i;
		len = from;
	}
	return 0;
}

int journal_open(journal_t *j, const char *spool, unsigned job_id, size_t first_pit, char *err, size_t errsz)
{
	char path[PATH_MAX];
	int r = spool_path(spool, job_id, SPOOL_PITLOG, path, sizeof path);
	if (r >= 0) {
		j->fd = open(path, O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC | (first_pit ? 0 : O_TRUNC), 0640);
		j->len = j->fd < 0 ? negative_errno() : lseek(j->fd, 0, SEEK_END);
		r = j->len < 0 ? (int)j->len : 0;
	}
	if (r >= 0 && j->len > 0) {
		/* O_APPEND writes at the end whatever the offset: cut the torn tail. */
		off_t whole = whole_lines_length(j->fd, j->len);
		r = whole < 0 ? (int)whole : whole == j->len ? 0 : ftruncate(j->fd, whole) < 0 ? negative_errno() : 0;
		if (r >= 0)
			j->len = whole;
	}
	if (r >= 0)
		r = fsync_parent_dir(path);
	if (r < 0) {
		journal_close(j);
		snprintf(err, errsz, "cannot open the journal %s: %s; a job does not start without one", path, strerror(-r));
		return r;
	}
	j->next_pit = first_pit;
	j->generation++;
	j->sync_error = 0;
	return 0;
}

void journal_close(journal_t *j)
{
	if (j->fd >= 0)
		close(j->fd);
	j->fd = -1;
	j->len = 0;
	j->generation++;
}

typedef struct journal_sync {
	journal_t *journal;
	unsigned generation;
} journal_sync_t;

static void on_synced(void *userdata, int result)
{
	journal_sync_t *js = userdata;
	if (result < 0 && js->journal->generation == js->generation && !js->journal->sync_error)
		js->journal->sync_error = result;
	free(js);
}

/* The lines written so far on disk, by the writer thread. */
static int journal_sync(journal_t *j)
{
	journal_sync_t *js = malloc(sizeof *js);
	if (!js)
		return -ENOMEM;
	*js = (journal_sync_t){ .journal = j, .generation = j->generation };
	int r = spool_sync_fd(j->fd, on_synced, js);
	if (r < 0)
		free(js);
	return r;
}

/* Whole lines or nothing (see the top of the file). */
static int journal_append(journal_t *j, const char *buf, size_t len)
{
	size_t done = 0;
	int r = 0;
	while (done < len && r == 0) {
		ssize_t n = write(j->fd, buf + done, len - done);
		if (n < 0 && errno != EINTR)
			r = negative_errno();
		else if (n > 0)
			done += (size_t)n;
	}
	if (r == 0)
		r = journal_sync(j);
	if (r < 0) {
		(void)!ftruncate(j->fd, j->len);
		return r;
	}
	j->len += (off_t)len;
	return 0;
}

int journal_progress(journal_t *j, const gcode_program_t *prog, size_t lines_executed)
{
	/* Told once: the job is held, and a resume once the spool is fixed
	 * goes on (a line whose sync failed at worst repeats its pit). */
	int failed = j->sync_error;
	j->sync_error = 0;
	if (failed < 0)
		return failed;
	char buf[4096];
	size_t len = 0, unwritten = j->next_pit;
	int r = 0;
	while (j->next_pit < prog->n_pits && r == 0) {
		size_t line = prog->pit_line[j->next_pit];
		if (line != GCODE_NO_LINE && line >= lines_executed)
			break;
		if (line != GCODE_NO_LINE || j->next_pit >= prog->first_pit) {
			int n = snprintf(buf + len, sizeof buf - len, "%zu\n", j->next_pit);
			len += (size_t)n;
		}
		j->next_pit++;
		if (len > sizeof buf - 32) {
			r = journal_append(j, buf, len);
			len = 0;
			if (r == 0)
				unwritten = j->next_pit;
		}
	}
	if (len && r == 0)
		r = journal_append(j, buf, len);
	if (r < 0)
		j->next_pit = unwritten;
	return r;
}
