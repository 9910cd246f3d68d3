/*
 * watcher.c — see watcher.h.
 */
#include "web/watcher.h"
#include "web/daemon_link.h"
#include "web/journal.h"
#include "web/server.h"
#include "common/log.h"
#include "common/macro.h"
#include "web/clock.h"

#include <fcntl.h>
#include <jansson.h>
#include <poll.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

/* How soon after a job, machine or queue event the watcher asks for a
 * fresh status (several events of one change come together), and how
 * often while the machine moves. */
#define STATUS_AFTER_EVENT_MS 50
#define STATUS_WHILE_MOVING_MS 500
#define RECONNECT_MS 1000

static char *sse_text(const char *event, const json_t *data)
{
	_cleanup_free_ char *json = json_dumps(data, JSON_COMPACT);
	char *text = NULL;
	if (!json || asprintf(&text, "event: %s\ndata: %s\n\n", event, json) < 0)
		return NULL;
	return text;
}

/* Appends one event to the ring and wakes the streams. Takes `text`. */
static void publish(watcher_t *w, char *text)
{
	if (!text)
		return;
	pthread_mutex_lock(&w->lock);
	size_t slot = w->next_seq % WATCHER_RING;
	free(w->ring[slot]);
	w->ring[slot] = text;
	w->next_seq++;
	pthread_cond_broadcast(&w->changed);
	pthread_mutex_unlock(&w->lock);
}

/* The snapshot a new stream starts with: the daemon's status plus whether
 * pitmill-web is connected to it. Published as an event too when it
 * changed, so open pages follow. */
static void set_status(watcher_t *w, json_t *status, bool connected)
{
	json_t *data = json_deep_copy(status ? status : json_null());
	if (json_is_object(data)) {
		json_object_del(data, "id");
		json_object_del(data, "ok");
	} else {
		json_decref(data);
		data = json_object();
	}
	json_object_set_new(data, "connected", json_boolean(connected));
	char *snapshot = sse_text("status", data);
	json_decref(data);
	if (!snapshot)
		return;
	pthread_mutex_lock(&w->lock);
	bool same = w->snapshot && !strcmp(w->snapshot, snapshot);
	free(w->snapshot);
	w->snapshot = snapshot;
	w->connected = connected;
	pthread_mutex_unlock(&w->lock);
	if (!same)
		publish(w, strdup(snapshot));
}

typedef struct watch_state {
	watcher_t *w;
	long long status_due;   /* when to ask for status next; 0 = not planned */
	bool moving;
	unsigned want_job;      /* the job on the machine, whose journal to follow (0: none) */
	unsigned followed_job;  /* the one journal_follow was last asked for */
	journal_follower_t journal;
} watch_state_t;

static bool on_machine(const char *state)
{
	return state && (!strcmp(state, "running") || !strcmp(state, "held") || !strcmp(state, "stopped"));
}

static void publish_pits(watch_state_t *st)
{
	json_t *data = json_pack("{s:I,s:I}", "job", (json_int_t)st->journal.job, "pits_done",
				 (json_int_t)st->journal.pits_done);
	publish(st->w, sse_text("pits", data));
	json_decref(data);
}

/* A job object from a status or a job event: follow its journal while it
 * is on the machine; once it leaves, read the journal's last lines. */
static void note_job(watch_state_t *st, const json_t *job)
{
	json_int_t id = json_integer_value(json_object_get(job, "id"));
	const char *state = json_string_value(json_object_get(job, "state"));
	if (!id)
		return;
	if (on_machine(state)) {
		st->want_job = (unsigned)id;
	} else if ((unsigned)id == st->want_job) {
		if (st->journal.job == st->want_job && journal_read(&st->journal) > 0)
			publish_pits(st);
		st->want_job = 0;
	}
}

static void on_event(json_t *event, void *userdata)
{
	watch_state_t *st = userdata;
	const char *name = json_string_value(json_object_get(event, "event"));
	if (name && strcmp(name, "progress")) {
		long long due = now_ms() + STATUS_AFTER_EVENT_MS;
		if (!st->status_due || st->status_due > due)
			st->status_due = due;
	}
	if (name && !strcmp(name, "job"))
		note_job(st, json_object_get(event, "job"));
	if (name) {
		json_t *data = json_deep_copy(event);
		json_object_del(data, "class");
		json_object_del(data, "event");
		publish(st->w, sse_text(name, data));
		json_decref(data);
	}
	json_decref(event);
}

static bool machine_moving(const json_t *status)
{
	const char *state = json_string_value(json_object_get(json_object_get(status, "machine"), "state"));
	return state && (!strcmp(state, "run") || !strcmp(state, "jog") || !strcmp(state, "homing") ||
			 !strcmp(state, "hold"));
}

static int ask_status(watch_state_t *st, daemon_link_t *l)
{
	json_t *reply;
	int r = daemon_link_call(l, "status", NULL, -1, on_event, st, &reply);
	if (r < 0)
		return r;
	st->moving = machine_moving(reply);
	json_t *job = json_object_get(reply, "job");
	if (json_is_object(job))
		note_job(st, job);
	else
		st->want_job = 0;
	set_status(st->w, reply, true);
	json_decref(reply);
	st->status_due = st->moving ? now_ms() + STATUS_WHILE_MOVING_MS : 0;
	return 0;
}

/* Waits up to timeout_ms for the stop pipe; true when pitmill-web is stopping. */
static bool wait_for_stop(watcher_t *w, int timeout_ms)
{
	struct pollfd p = { .fd = w->wake_fd[0], .events = POLLIN };
	return poll(&p, 1, timeout_ms) > 0;
}

/* Follows the journal of the job now on the machine, or none. */
static void retarget(watch_state_t *st)
{
	unsigned job = st->want_job;
	st->followed_job = job;
	journal_stop(&st->journal);
	if (!job)
		return;
	char dir[PATH_MAX];
	web_job_dir(st->w->cfg, job, dir, sizeof dir);
	int r = journal_follow(&st->journal, job, dir);
	if (r < 0)
		log_warning(r, "watcher: cannot follow job %u's journal in %s: %s (is --spool pitmilld's [daemon] spool?); "
			    "drilled pits show with the progress events only", job, dir, strerror(-r));
	else if (st->journal.pits_done)
		publish_pits(st);
}

/* Waits for the daemon, the journal or the status deadline, and handles
 * what came. A negative errno when the connection is lost. */
static int follow_once(watch_state_t *st, daemon_link_t *l)
{
	if (st->want_job != st->followed_job)
		retarget(st);
	int timeout = st->status_due ? (int)MAX(0, st->status_due - now_ms()) : 60000;
	struct pollfd p[2] = { { .fd = l->fd, .events = POLLIN }, { .fd = st->journal.inotify_fd, .events = POLLIN } };
	if (poll(p, st->journal.inotify_fd >= 0 ? 2 : 1, timeout) < 0 && errno != EINTR)
		return negative_errno();
	if (st->journal.inotify_fd >= 0 && p[1].revents && journal_read(&st->journal) > 0)
		publish_pits(st);
	/* every message that has arrived, including lines already buffered */
	for (;;) {
		json_t *msg;
		int r = daemon_link_next(l, 0, &msg);
		if (r == -ETIMEDOUT)
			break;
		if (r < 0)
			return r;
		on_event(msg, st);
	}
	if (st->status_due && now_ms() >= st->status_due)
		return ask_status(st, l);
	return 0;
}

/* One connection's life: watch, then events until it breaks. */
static void follow(watcher_t *w)
{
	daemon_link_t l;
	int r = daemon_link_open(&l, w->socket_path);
	if (r < 0) {
		log_debug("watcher: cannot reach pitmilld at %s: %s", w->socket_path, strerror(-r));
		return;
	}
	watch_state_t st = { .w = w };
	journal_init(&st.journal);
	json_t *reply;
	r = daemon_link_call(&l, "watch", NULL, -1, on_event, &st, &reply);
	if (r == 0 && daemon_reply_error_code(reply)) {
		log_error(0, "watcher: pitmilld refused watch: %s",
			  json_string_value(json_object_get(json_object_get(reply, "error"), "message")));
		r = -EPERM;
	}
	if (r < 0) {
		json_decref(reply);
		daemon_link_close(&l);
		return;
	}
	log_info("watcher: following pitmilld's events at %s", w->socket_path);
	pthread_mutex_lock(&w->lock);
	w->link_fd = w->stopping ? -1 : l.fd;
	pthread_mutex_unlock(&w->lock);
	/* watch answers {"status": {...as status answers...}} */
	json_t *status = json_object_get(reply, "status");
	st.moving = machine_moving(status);
	if (json_is_object(json_object_get(status, "job")))
		note_job(&st, json_object_get(status, "job"));
	set_status(w, status, true);
	json_decref(reply);
	if (st.moving)
		st.status_due = now_ms() + STATUS_WHILE_MOVING_MS;
	while (r >= 0) {
		r = follow_once(&st, &l);
		pthread_mutex_lock(&w->lock);
		bool stopping = w->stopping;
		pthread_mutex_unlock(&w->lock);
		if (stopping)
			break;
	}
	pthread_mutex_lock(&w->lock);
	w->link_fd = -1;
	pthread_mutex_unlock(&w->lock);
	if (r < 0 && !w->stopping)
		log_warning(r, "watcher: lost pitmilld's event stream: %s; reconnecting", strerror(-r));
	journal_stop(&st.journal);
	daemon_link_close(&l);
}

static void *watcher_main(void *userdata)
{
	watcher_t *w = userdata;
	for (;;) {
		follow(w);
		pthread_mutex_lock(&w->lock);
		bool was_connected = w->connected, stopping = w->stopping, have_snapshot = w->snapshot != NULL;
		pthread_mutex_unlock(&w->lock);
		if (stopping)
			break;
		if (was_connected || !have_snapshot)
			set_status(w, NULL, false);
		if (wait_for_stop(w, RECONNECT_MS))
			break;
	}
	return NULL;
}

int watcher_start(watcher_t *w, const struct web_config *cfg)
{
	*w = (watcher_t){ .cfg = cfg, .next_seq = 1, .link_fd = -1 };
	w->socket_path = strdup(cfg->socket_path);
	if (!w->socket_path)
		return -ENOMEM;
	if (pipe2(w->wake_fd, O_CLOEXEC) < 0)
		return negative_errno();
	pthread_mutex_init(&w->lock, NULL);
	cond_init_monotonic(&w->changed);
	int r = -pthread_create(&w->thread, NULL, watcher_main, w);
	return r;
}

void watcher_stop(watcher_t *w)
{
	pthread_mutex_lock(&w->lock);
	w->stopping = true;
	if (w->link_fd >= 0)
		shutdown(w->link_fd, SHUT_RDWR);
	pthread_cond_broadcast(&w->changed);
	pthread_mutex_unlock(&w->lock);
	(void)!write(w->wake_fd[1], "x", 1);
	pthread_join(w->thread, NULL);
}

void watcher_free(watcher_t *w)
{
	for (size_t i = 0; i < WATCHER_RING; i++)
		free(w->ring[i]);
	free(w->snapshot);
	free(w->socket_path);
	close(w->wake_fd[0]);
	close(w->wake_fd[1]);
	pthread_mutex_destroy(&w->lock);
	pthread_cond_destroy(&w->changed);
}

int watcher_next(watcher_t *w, uint64_t *seq, int timeout_ms, char **text)
{
	*text = NULL;
	struct timespec until = monotonic_in(timeout_ms);
	pthread_mutex_lock(&w->lock);
	int r = 0;
	for (;;) {
		if (w->stopping) {
			r = -EPIPE;
			break;
		}
		if (*seq == 0 && w->snapshot) {
			*text = strdup(w->snapshot);
			*seq = w->next_seq;
			r = *text ? 1 : -ENOMEM;
			break;
		}
		if (*seq != 0 && *seq + WATCHER_RING < w->next_seq) {
			/* fell out of the ring: the page refetches, the stream restarts from a snapshot */
			*text = strdup("event: resync\ndata: {}\n\n");
			*seq = 0;
			r = *text ? 1 : -ENOMEM;
			break;
		}
		if (*seq != 0 && *seq < w->next_seq) {
			*text = strdup(w->ring[*seq % WATCHER_RING]);
			(*seq)++;
			r = *text ? 1 : -ENOMEM;
			break;
		}
		if (pthread_cond_timedwait(&w->changed, &w->lock, &until) == ETIMEDOUT)
			break;
	}
	pthread_mutex_unlock(&w->lock);
	return r;
}
