/*
 * jog.h — a continuous jog that lasts exactly as long as a browser holds
 * the button.
 *
 * pitmilld runs a continuous jog (`machine` action `jog`, `continuous`)
 * until its client sends `jog_stop` or disconnects. pitmill-web's request
 * connections close after their one command, which would stop the jog at
 * once, so the jog's connection is kept here until the page says stop.
 * And a page that never says it — a closed tab, a lost network, a crashed
 * browser — must not leave the machine moving: while the button is held
 * the page sends a keep-alive every JOG_KEEPALIVE_MS, and a jog that has
 * heard none for JOG_DEADMAN_MS is ended by closing its connection, which
 * makes the daemon cancel it. One continuous jog at a time (one machine).
 */
#ifndef PITMILL_WEB_JOG_H
#define PITMILL_WEB_JOG_H

#include "web/daemon_link.h"

#include <pthread.h>
#include <stdbool.h>

#define JOG_KEEPALIVE_MS 100
#define JOG_DEADMAN_MS 400

typedef struct jog_holder {
	const char *socket_path;
	pthread_mutex_t lock;
	pthread_cond_t changed;
	pthread_t thread;
	daemon_link_t link;       /* the running jog's connection (fd -1: none) */
	long long deadline_ms;    /* CLOCK_MONOTONIC: when the jog ends unless kept alive */
	char user[64];            /* who started it, for the log and a second browser's refusal */
	bool stopping;
} jog_holder_t;

int jog_holder_start(jog_holder_t *j, const char *socket_path);
void jog_holder_stop(jog_holder_t *j);

/* Sends the jog (args stolen: a `machine` jog with continuous true) on a
 * connection of its own and keeps that connection while the reply is ok.
 * 0 with the daemon's reply, -EBUSY when another continuous jog runs (its
 * user in busy_user), or a negative errno for a lost daemon. */
int jog_begin(jog_holder_t *j, const char *user, json_t *args, json_t **reply, char *busy_user, size_t busy_size);
/* The page still holds the button: 0, or -ENOENT when no jog runs (it has
 * ended: the page should stop sending). */
int jog_keep(jog_holder_t *j);
/* Ends the running jog with jog_stop on its connection (the daemon's reply
 * in *reply), then closes it. -ENOENT when none runs. */
int jog_end(jog_holder_t *j, json_t **reply);

#endif
