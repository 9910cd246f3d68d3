/*
 * event_queue.h — events handed from a driver's worker thread to the
 * caller's event loop.
 *
 * The spindle driver and the USB hotplug monitor both do their slow or
 * blocking work (libmodbus transactions, libusb event handling) on a thread
 * of their own, and the daemon must receive what happened in its own thread
 * without ever blocking on that work. The queue is a mutex-guarded array of
 * fixed-size items plus an eventfd: posting copies the item and makes the
 * fd readable; the caller polls the fd (an sd-event io source, or poll())
 * and takes everything pending at once.
 */
#ifndef PITMILL_DRIVERS_EVENT_QUEUE_H
#define PITMILL_DRIVERS_EVENT_QUEUE_H

#include <pthread.h>
#include <stddef.h>

typedef struct event_queue {
	pthread_mutex_t lock;
	int efd;
	size_t item_size;
	void *items;
	size_t n, cap;
} event_queue_t;

int event_queue_init(event_queue_t *q, size_t item_size);
/* Frees what is still queued. Safe on a queue whose init failed. */
void event_queue_done(event_queue_t *q);
/* Any thread: copies *item in and wakes the fd. */
int event_queue_post(event_queue_t *q, const void *item);
/* The caller's thread: takes all pending items (a malloc'd array, NULL when
 * none) and clears the fd. Returns how many. */
int event_queue_take(event_queue_t *q, void **ret);

#endif
