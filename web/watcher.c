/*
 * watcher.c — see watcher.h.
 */
#include "web/watcher.h"
#include "web/daemon_link.h"
#include "common/log.h"
#include "common/macro.h"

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

static long long now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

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
} watch_state_t;

static void on_event(json_t *event, void *userdata)
{
	watch_state_t *st = userdata;
	const char *name = json_string_value(json_object_get(event, "event"));
	if (name && strcmp(name, "progress")) {
		long long due = now_ms() + STATUS_AFTER_EVENT_MS;
		if (!st->status_due || st->status_due > due)
			st->status_due = due;
	}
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
	set_status(st->w, reply, true);
	json_decref(reply);
	st->status_due = st->moving ? now_ms() + STATUS_WHILE_MOVING_MS : 0;
	return 0;
}

/* True when the stop pipe has a byte: pitmill-web is stopping. */
static bool wait_readable(watcher_t *w, int fd, int timeout_ms)
{
	struct pollfd p[2] = { { .fd = w->wake_fd[0], .events = POLLIN }, { .fd = fd, .events = POLLIN } };
	poll(p, fd >= 0 ? 2 : 1, timeout_ms);
	return p[0].revents != 0;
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
	set_status(w, status, true);
	json_decref(reply);
	if (st.moving)
		st.status_due = now_ms() + STATUS_WHILE_MOVING_MS;
	while (r >= 0) {
		json_t *msg;
		int timeout = st.status_due ? (int)MAX(0, st.status_due - now_ms()) : 60000;
		r = daemon_link_next(&l, timeout, &msg);
		if (r == 0) {
			on_event(msg, &st);
		} else if (r == -ETIMEDOUT) {
			r = st.status_due ? ask_status(&st, &l) : 0;
		}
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
		if (wait_readable(w, -1, RECONNECT_MS))
			break;
	}
	return NULL;
}

int watcher_start(watcher_t *w, const char *socket_path)
{
	*w = (watcher_t){ .next_seq = 1, .link_fd = -1 };
	w->socket_path = strdup(socket_path);
	if (!w->socket_path)
		return -ENOMEM;
	if (pipe2(w->wake_fd, O_CLOEXEC) < 0)
		return negative_errno();
	pthread_mutex_init(&w->lock, NULL);
	pthread_condattr_t ca;
	pthread_condattr_init(&ca);
	pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
	pthread_cond_init(&w->changed, &ca);
	pthread_condattr_destroy(&ca);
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
	struct timespec until;
	clock_gettime(CLOCK_MONOTONIC, &until);
	until.tv_sec += timeout_ms / 1000;
	until.tv_nsec += (long)(timeout_ms % 1000) * 1000000;
	if (until.tv_nsec >= 1000000000) {
		until.tv_sec++;
		until.tv_nsec -= 1000000000;
	}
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
