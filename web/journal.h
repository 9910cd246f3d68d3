/*
 * journal.h — following the running job's pit journal, so a drilled pit
 * reaches the page as soon as the daemon has recorded it.
 *
 * The daemon appends one line per pit the machine has confirmed to the
 * job's pits.log (the pit's index in drilling order), fsync'd, before it
 * counts the pit as done; its `progress` events say so too, but at most
 * twice a second. pitmill-web watches that file with inotify and passes
 * each growth on at once as a `pits` event: only a read of what the daemon
 * itself wrote and made durable, so the daemon stays the authority (and
 * the `progress` events still come; the page keeps the larger count).
 */
#ifndef PITMILL_WEB_JOURNAL_H
#define PITMILL_WEB_JOURNAL_H

#include <limits.h>
#include <stdint.h>
#include <sys/types.h>

typedef struct journal_follower {
	int inotify_fd;           /* -1 when following nothing */
	unsigned job;
	char path[PATH_MAX];
	off_t offset;             /* bytes of the journal read so far */
	char partial[32];         /* a line not finished at the last read */
	size_t partial_len;
	uint64_t pits_done;       /* the last journaled index + 1 */
} journal_follower_t;

void journal_init(journal_follower_t *j);
/* Follows job's journal in spool_dir (the directory the daemon's `job`
 * reply names); the file need not exist yet. Reads what is there. */
int journal_follow(journal_follower_t *j, unsigned job, const char *spool_dir);
void journal_stop(journal_follower_t *j);
/* After inotify_fd was readable (or any time): reads what was appended.
 * 1 when pits_done grew, 0 when not, or a negative errno. */
int journal_read(journal_follower_t *j);

#endif
