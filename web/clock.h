/*
 * clock.h — the one clock pitmill-web's deadlines run on: CLOCK_MONOTONIC
 * in milliseconds, and condition variables that wait on the same clock (a
 * wall-clock change must not stretch a jog's deadman or a stream's wait).
 */
#ifndef PITMILL_WEB_CLOCK_H
#define PITMILL_WEB_CLOCK_H

#include <pthread.h>
#include <time.h>

static inline long long now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

/* The CLOCK_MONOTONIC moment `ms` from now, for pthread_cond_timedwait. */
static inline struct timespec monotonic_in(long long ms)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	t.tv_sec += ms / 1000;
	t.tv_nsec += (ms % 1000) * 1000000;
	if (t.tv_nsec >= 1000000000) {
		t.tv_sec++;
		t.tv_nsec -= 1000000000;
	}
	return t;
}

static inline void cond_init_monotonic(pthread_cond_t *c)
{
	pthread_condattr_t ca;
	pthread_condattr_init(&ca);
	pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
	pthread_cond_init(c, &ca);
	pthread_condattr_destroy(&ca);
}

#endif
