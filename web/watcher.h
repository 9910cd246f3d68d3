/*
 * watcher.h — the daemon's event stream, fanned out to every browser.
 *
 * One thread holds one connection to pitmilld with `watch` on and keeps
 * the last WATCHER_RING events, numbered, as ready Server-Sent-Event text
 * ("event: NAME\ndata: JSON\n\n"). Each browser's /api/events stream reads
 * that ring from its own position under the lock and sleeps on a condition
 * variable between events, so one slow browser never delays the daemon or
 * another browser: it only falls behind, and one that falls out of the
 * ring is told to `resync` (fetch the state afresh) instead.
 *
 * The daemon sends `machine` events when the controller's state changes,
 * not for every position report; while the machine is moving the watcher
 * also asks for `status` twice a second and passes it on as a `status`
 * event, so the page can show the tool moving. When the connection is lost
 * the watcher says so (`daemon` event, connected false) and reconnects
 * every second; the `watch` reply after a reconnect is again a `status`.
 * While a job is on the machine the watcher also follows its pit journal
 * (web/journal.h) and publishes each growth as a `pits` event.
 */
#ifndef PITMILL_WEB_WATCHER_H
#define PITMILL_WEB_WATCHER_H

#include <pthread.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define WATCHER_RING 512

struct web_config;

typedef struct watcher {
	const struct web_config *cfg; /* the socket, and the spool for journals */
	char *socket_path;
	pthread_t thread;
	int wake_fd[2];            /* a byte on [1] interrupts the wait between reconnects (stop) */
	int link_fd;               /* the connection being followed: shut down to stop */
	pthread_mutex_t lock;
	pthread_cond_t changed;
	uint64_t next_seq;         /* number the next event will get; events are [next_seq - n, next_seq) */
	char *ring[WATCHER_RING];  /* SSE text of event seq at [seq % WATCHER_RING] */
	char *snapshot;            /* SSE text of the latest status (the first thing a new stream gets) */
	bool connected;
	bool stopping;
} watcher_t;

int watcher_start(watcher_t *w, const struct web_config *cfg);
/* Ends the thread and wakes every stream (their watcher_next says -EPIPE
 * from now on); watcher_free once no stream reads any more. */
void watcher_stop(watcher_t *w);
void watcher_free(watcher_t *w);

/* For one browser's stream. *seq is the number of the next event it
 * wants; 0 means "the snapshot first" (a new stream, or one that fell out
 * of the ring). Waits up to timeout_ms; returns 1 with *text (malloc'd SSE
 * text) and *seq advanced, 0 when nothing came (send a keep-alive), or
 * -EPIPE when pitmill-web is stopping. */
int watcher_next(watcher_t *w, uint64_t *seq, int timeout_ms, char **text);

#endif
