/*
 * event_queue.c — see event_queue.h. The eventfd counts posts; reading it
 * resets the count, and the items are taken under the same lock that
 * posting holds, so no event is ever left behind a cleared fd.
 */
#include "drivers/event_queue.h"

#include "common/macro.h"

#include <stdint.h>
#include <string.h>
#include <sys/eventfd.h>

int event_queue_init(event_queue_t *q, size_t item_size)
{
	*q = (event_queue_t){ .efd = -1, .item_size = item_size };
	pthread_mutex_init(&q->lock, NULL);
	q->efd = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
	return q->efd < 0 ? -errno : 0;
}

void event_queue_done(event_queue_t *q)
{
	if (q->efd >= 0)
		close(q->efd);
	q->efd = -1;
	free(q->items);
	q->items = NULL;
	q->n = q->cap = 0;
	pthread_mutex_destroy(&q->lock);
}

int event_queue_post(event_queue_t *q, const void *item)
{
	int r = 0;
	pthread_mutex_lock(&q->lock);
	if (q->n == q->cap) {
		size_t cap = q->cap ? 2 * q->cap : 16;
		void *items = realloc(q->items, cap * q->item_size);
		if (!items)
			r = -ENOMEM;
		else {
			q->items = items;
			q->cap = cap;
		}
	}
	if (r == 0)
		memcpy((char *)q->items + q->n++ * q->item_size, item, q->item_size);
	pthread_mutex_unlock(&q->lock);
	uint64_t one = 1;
	if (r == 0 && write(q->efd, &one, sizeof one) < 0 && errno != EAGAIN)
		r = -errno;
	return r;
}

int event_queue_take(event_queue_t *q, void **ret)
{
	uint64_t count;
	pthread_mutex_lock(&q->lock);
	if (read(q->efd, &count, sizeof count) < 0 && errno != EAGAIN) {
		pthread_mutex_unlock(&q->lock);
		return -errno;
	}
	*ret = TAKE_PTR(q->items);
	size_t n = q->n;
	q->n = q->cap = 0;
	pthread_mutex_unlock(&q->lock);
	return (int)n;
}
