/*
 * journal.c — see journal.h.
 */
#include "web/journal.h"
#include "common/macro.h"

#include <fcntl.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <sys/inotify.h>

void journal_init(journal_follower_t *j)
{
	*j = (journal_follower_t){ .inotify_fd = -1 };
}

void journal_stop(journal_follower_t *j)
{
	if (j->inotify_fd >= 0)
		close(j->inotify_fd);
	journal_init(j);
}

int journal_follow(journal_follower_t *j, unsigned job, const char *spool_dir)
{
	journal_stop(j);
	if ((size_t)snprintf(j->path, sizeof j->path, "%s/pits.log", spool_dir) >= sizeof j->path)
		return -ENAMETOOLONG;
	j->inotify_fd = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
	if (j->inotify_fd < 0)
		return negative_errno();
	/* The directory, not the file: the journal may not exist yet. */
	if (inotify_add_watch(j->inotify_fd, spool_dir, IN_MODIFY | IN_CREATE | IN_MOVED_TO) < 0) {
		int r = negative_errno();
		journal_stop(j);
		return r;
	}
	j->job = job;
	return journal_read(j);
}

/* Complete lines of data: the last one's index + 1 is the count. */
static bool take_lines(journal_follower_t *j, const char *data, size_t len)
{
	bool grew = false;
	for (size_t i = 0; i < len; i++) {
		if (data[i] != '\n') {
			if (j->partial_len < sizeof j->partial - 1)
				j->partial[j->partial_len++] = data[i];
			continue;
		}
		j->partial[j->partial_len] = 0;
		char *end;
		unsigned long long index = strtoull(j->partial, &end, 10);
		if (end != j->partial && !*end && index + 1 > j->pits_done) {
			j->pits_done = index + 1;
			grew = true;
		}
		j->partial_len = 0;
	}
	return grew;
}

int journal_read(journal_follower_t *j)
{
	if (j->inotify_fd < 0)
		return 0;
	char events[4096];
	while (read(j->inotify_fd, events, sizeof events) > 0)
		; /* which event does not matter: the file is read from where it was left */
	_cleanup_close_ int fd = open(j->path, O_RDONLY | O_CLOEXEC);
	if (fd < 0)
		return errno == ENOENT ? 0 : negative_errno();
	off_t size = lseek(fd, 0, SEEK_END);
	if (size < j->offset) {
		/* a new journal (rewritten): start over */
		j->offset = 0;
		j->partial_len = 0;
		j->pits_done = 0;
	}
	bool grew = false;
	char buf[16384];
	for (;;) {
		ssize_t n = pread(fd, buf, sizeof buf, j->offset);
		if (n < 0)
			return negative_errno();
		if (n == 0)
			break;
		j->offset += n;
		grew |= take_lines(j, buf, (size_t)n);
	}
	return grew ? 1 : 0;
}
