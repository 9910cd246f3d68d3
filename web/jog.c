/*
 * jog.c — see jog.h.
 */
#include "web/jog.h"
#include "common/log.h"
#include "common/macro.h"
#include "web/clock.h"

#include <string.h>
#include <time.h>

static bool running_locked(const jog_holder_t *j)
{
	return j->link.fd >= 0;
}

/* The deadman: closing the connection makes the daemon cancel the jog. */
static void *deadman(void *userdata)
{
	jog_holder_t *j = userdata;
	pthread_mutex_lock(&j->lock);
	while (!j->stopping) {
		if (running_locked(j) && now_ms() >= j->deadline_ms) {
			log_notice("web user %s: continuous jog ended: the page's keep-alive stopped coming", j->user);
			daemon_link_close(&j->link);
			continue;
		}
		struct timespec until = monotonic_in(running_locked(j) ? MAX(1, j->deadline_ms - now_ms()) : 60000);
		pthread_cond_timedwait(&j->changed, &j->lock, &until);
	}
	if (running_locked(j))
		daemon_link_close(&j->link);
	pthread_mutex_unlock(&j->lock);
	return NULL;
}

int jog_holder_start(jog_holder_t *j, const char *socket_path)
{
	*j = (jog_holder_t){ .socket_path = socket_path, .link = { .fd = -1 } };
	pthread_mutex_init(&j->lock, NULL);
	cond_init_monotonic(&j->changed);
	return -pthread_create(&j->thread, NULL, deadman, j);
}

void jog_holder_stop(jog_holder_t *j)
{
	pthread_mutex_lock(&j->lock);
	j->stopping = true;
	pthread_cond_broadcast(&j->changed);
	pthread_mutex_unlock(&j->lock);
	pthread_join(j->thread, NULL);
	pthread_mutex_destroy(&j->lock);
	pthread_cond_destroy(&j->changed);
}

int jog_begin(jog_holder_t *j, const char *user, json_t *args, json_t **reply, char *busy_user, size_t busy_size)
{
	*reply = NULL;
	pthread_mutex_lock(&j->lock);
	if (running_locked(j)) {
		snprintf(busy_user, busy_size, "%s", j->user);
		pthread_mutex_unlock(&j->lock);
		json_decref(args);
		return -EBUSY;
	}
	int r = daemon_link_open(&j->link, j->socket_path);
	if (r == 0)
		r = daemon_link_call(&j->link, "machine", TAKE_PTR(args), -1, NULL, NULL, reply);
	json_decref(args);
	if (r < 0 || daemon_reply_error_code(*reply)) {
		if (j->link.fd >= 0)
			daemon_link_close(&j->link);
	} else {
		snprintf(j->user, sizeof j->user, "%s", user);
		j->deadline_ms = now_ms() + JOG_DEADMAN_MS;
		pthread_cond_broadcast(&j->changed);
	}
	pthread_mutex_unlock(&j->lock);
	return r;
}

int jog_keep(jog_holder_t *j)
{
	pthread_mutex_lock(&j->lock);
	bool running = running_locked(j);
	if (running)
		j->deadline_ms = now_ms() + JOG_DEADMAN_MS;
	pthread_mutex_unlock(&j->lock);
	return running ? 0 : -ENOENT;
}

int jog_end(jog_holder_t *j, json_t **reply)
{
	*reply = NULL;
	pthread_mutex_lock(&j->lock);
	int r = -ENOENT;
	if (running_locked(j)) {
		r = daemon_link_call(&j->link, "machine", json_pack("{s:s}", "action", "jog_stop"), -1, NULL, NULL, reply);
		daemon_link_close(&j->link);
		pthread_cond_broadcast(&j->changed);
	}
	pthread_mutex_unlock(&j->lock);
	return r;
}
