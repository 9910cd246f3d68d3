/*
 * durable.h — durable writes off the event loop: a writer thread with
 * group commit.
 *
 * The daemon's promise is that nothing it acknowledged is lost, so a job's
 * state.json and the queue's order reach the disk (temp file, fdatasync,
 * rename, fsync of the directory) before a client is told. Done on the
 * loop thread, every such write made whatever else was waiting — a feed
 * hold, a status — wait behind the disk too: 0.6 ms typically, 30–80 ms at
 * worst. Here the loop only copies the bytes into a queue; one thread
 * writes them. It takes everything queued at once (a batch), writes each
 * file once even if it was queued several times (the last content wins:
 * a job that goes planning → planned → running in one turn is one write),
 * syncs each file, renames them all and fsyncs each directory once: the
 * cost of a burst is that of one write, not of each.
 *
 * Completion comes back to the loop through an eventfd source: a write's
 * callback, and a barrier's — "everything queued before this is on disk" —
 * run on the loop thread, so a reply that acknowledges a change can wait
 * for its barrier while the loop serves everyone else (server.c).
 */
#ifndef PITMILL_DAEMON_DURABLE_H
#define PITMILL_DAEMON_DURABLE_H

#include <stdbool.h>
#include <stddef.h>
#include <systemd/sd-event.h>

typedef struct durable durable_t;
/* `result` is 0 or the negative errno the write failed with. */
typedef void (*durable_done_fn)(void *userdata, int result);

int durable_new(sd_event *event, durable_t **ret);
/* Writes everything still queued, runs the callbacks, stops the thread. */
void durable_free(durable_t *w);

/* Queues an atomic replace of `path` with a copy of `data` (mode `mode`).
 * `done` (may be NULL) runs on the loop once it is on disk or failed. */
int durable_write_file(durable_t *w, const char *path, const void *data, size_t len, int mode,
		       durable_done_fn done, void *userdata);
/* Queues an fdatasync of (a duplicate of) `fd`, for a file the loop
 * appends to itself — the journal of pits: the bytes are in the page cache
 * at once, on disk once `done` runs. */
int durable_sync_fd(durable_t *w, int fd, durable_done_fn done, void *userdata);
/* `done` runs on the loop once every write queued before is on disk. */
int durable_barrier(durable_t *w, durable_done_fn done, void *userdata);
/* Whether writes are queued or being written. */
bool durable_pending(durable_t *w);
/* Blocks until everything queued so far is on disk and its callbacks ran
 * (for shutdown, and the rare removal that must follow the writes). */
void durable_sync(durable_t *w);

typedef struct durable_stats {
	unsigned long long queued, batches, files_written, superseded;
} durable_stats_t;
void durable_get_stats(durable_t *w, durable_stats_t *ret);

#endif
