/*
 * durable.c — see durable.h.
 *
 * Items travel one way: the loop appends to `queue` under the lock; the
 * writer thread takes the whole queue, writes it, and appends the items to
 * `done`; the loop takes `done` when the eventfd says so and runs the
 * callbacks. Order is kept from end to end (one queue, one thread, FIFO),
 * so a barrier completes only after everything queued before it. A batch
 * syncs the descriptors queued with durable_sync_fd first, then the files.
 */
#include "daemon/durable.h"
#include "common/fileio.h"
#include "common/macro.h"

#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <stdint.h>
#include <string.h>
#include <sys/eventfd.h>

typedef struct durable_item {
	struct durable_item *next;
	char *path;                    /* an atomic file write; NULL and fd < 0: a barrier */
	int fd;                        /* an fdatasync of this descriptor (ours, closed after) */
	void *data;
	size_t len;
	int mode;
	durable_done_fn done;
	void *userdata;
	int result;
	struct durable_item *superseded_by; /* a later write of the same path in its batch */
	char tmp[PATH_MAX];
} durable_item_t;

typedef struct item_list {
	durable_item_t *head, **tail;
} item_list_t;

struct durable {
	pthread_t thread;
	pthread_mutex_t lock;
	pthread_cond_t wake;           /* the writer: work or stop */
	pthread_cond_t progress;       /* durable_sync: a batch is done */
	item_list_t queue, done;
	unsigned long long queued, written;
	bool stopping, thread_running;
	int event_fd;
	sd_event_source *source;
	durable_stats_t stats;
};

static void list_init(item_list_t *l)
{
	l->head = NULL;
	l->tail = &l->head;
}

static void list_append(item_list_t *l, durable_item_t *it)
{
	it->next = NULL;
	*l->tail = it;
	l->tail = &it->next;
}

/* Moves every item of `from` to the end of `to`. */
static void list_splice(item_list_t *to, item_list_t *from)
{
	if (!from->head)
		return;
	*to->tail = from->head;
	to->tail = from->tail;
	list_init(from);
}

static durable_item_t *item_new(void)
{
	durable_item_t *it = calloc(1, sizeof *it);
	if (it)
		it->fd = -1;
	return it;
}

static void item_free(durable_item_t *it)
{
	if (it->fd >= 0)
		close(it->fd);
	free(it->path);
	free(it->data);
	free(it);
}

/* ---------------------------------------------------------------- the writer thread */

static bool same_dir(const char *a, const char *b)
{
	const char *sa = strrchr(a, '/'), *sb = strrchr(b, '/');
	size_t la = sa ? (size_t)(sa - a) : 0, lb = sb ? (size_t)(sb - b) : 0;
	return la == lb && !strncmp(a, b, la);
}

/* One batch: the last write of each path, each synced, all renamed, each
 * directory synced once. An item's result is its own write's, or that of
 * the write that superseded it. */
static void write_batch(durable_t *w, durable_item_t *batch)
{
	for (durable_item_t *it = batch; it; it = it->next) {
		it->superseded_by = NULL;
		if (!it->path)
			continue;
		for (durable_item_t *later = it->next; later && !it->superseded_by; later = later->next)
			if (later->path && !strcmp(later->path, it->path))
				it->superseded_by = later;
	}
	unsigned long long files = 0, superseded = 0;
	for (durable_item_t *it = batch; it; it = it->next)
		if (it->fd >= 0 && fdatasync(it->fd) < 0)
			it->result = negative_errno();
	for (durable_item_t *it = batch; it; it = it->next) {
		if (!it->path || it->superseded_by)
			continue;
		it->result = write_file_temp(it->path, it->data, it->len, it->mode, it->tmp, sizeof it->tmp);
		if (it->result >= 0 && rename(it->tmp, it->path) < 0) {
			it->result = negative_errno();
			unlink(it->tmp);
		}
		files++;
	}
	/* Each directory once; a failure counts for every file in it. */
	for (durable_item_t *it = batch; it; it = it->next) {
		if (!it->path || it->superseded_by || it->result < 0)
			continue;
		bool synced = false;
		for (durable_item_t *before = batch; before != it && !synced; before = before->next)
			synced = before->path && !before->superseded_by && before->result >= 0 && same_dir(before->path, it->path);
		if (synced)
			continue;
		int r = fsync_parent_dir(it->path);
		for (durable_item_t *same = it; r < 0 && same; same = same->next)
			if (same->path && !same->superseded_by && same_dir(same->path, it->path))
				same->result = r;
	}
	for (durable_item_t *it = batch; it; it = it->next) {
		if (!it->path)
			continue;
		durable_item_t *last = it;
		while (last->superseded_by)
			last = last->superseded_by;
		if (last != it) {
			it->result = last->result;
			superseded++;
		}
	}
	pthread_mutex_lock(&w->lock);
	w->stats.batches++;
	w->stats.files_written += files;
	w->stats.superseded += superseded;
	pthread_mutex_unlock(&w->lock);
}

static void *writer_main(void *userdata)
{
	durable_t *w = userdata;
	pthread_mutex_lock(&w->lock);
	for (;;) {
		while (!w->queue.head && !w->stopping)
			pthread_cond_wait(&w->wake, &w->lock);
		if (!w->queue.head)
			break;
		item_list_t batch = w->queue;
		list_init(&w->queue);
		pthread_mutex_unlock(&w->lock);

		write_batch(w, batch.head);
		unsigned long long n = 0;
		for (durable_item_t *it = batch.head; it; it = it->next)
			n++;

		pthread_mutex_lock(&w->lock);
		list_splice(&w->done, &batch);
		w->written += n;
		pthread_cond_broadcast(&w->progress);
		uint64_t one = 1;
		(void)!write(w->event_fd, &one, sizeof one);
	}
	pthread_mutex_unlock(&w->lock);
	return NULL;
}

/* ---------------------------------------------------------------- the loop's side */

static void run_callbacks(durable_t *w)
{
	pthread_mutex_lock(&w->lock);
	item_list_t done = w->done;
	list_init(&w->done);
	pthread_mutex_unlock(&w->lock);
	for (durable_item_t *it = done.head, *next; it; it = next) {
		next = it->next;
		if (it->done)
			it->done(it->userdata, it->result);
		item_free(it);
	}
}

static int on_written(sd_event_source *s, int fd, uint32_t revents, void *userdata)
{
	durable_t *w = userdata;
	uint64_t n;
	(void)!read(w->event_fd, &n, sizeof n);
	run_callbacks(w);
	return 0;
}

int durable_new(sd_event *event, durable_t **ret)
{
	durable_t *w = calloc(1, sizeof *w);
	if (!w)
		return -ENOMEM;
	list_init(&w->queue);
	list_init(&w->done);
	pthread_mutex_init(&w->lock, NULL);
	pthread_cond_init(&w->wake, NULL);
	pthread_cond_init(&w->progress, NULL);
	w->event_fd = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
	int r = w->event_fd < 0 ? negative_errno() : 0;
	if (r >= 0)
		r = sd_event_add_io(event, &w->source, w->event_fd, EPOLLIN, on_written, w);
	if (r >= 0) {
		r = -pthread_create(&w->thread, NULL, writer_main, w);
		w->thread_running = r == 0;
	}
	if (r < 0) {
		durable_free(w);
		return r;
	}
	*ret = w;
	return 0;
}

void durable_free(durable_t *w)
{
	if (!w)
		return;
	if (w->thread_running) {
		pthread_mutex_lock(&w->lock);
		w->stopping = true;
		pthread_cond_signal(&w->wake);
		pthread_mutex_unlock(&w->lock);
		pthread_join(w->thread, NULL);
	}
	run_callbacks(w);
	sd_event_source_disable_unref(w->source);
	if (w->event_fd >= 0)
		close(w->event_fd);
	pthread_cond_destroy(&w->wake);
	pthread_cond_destroy(&w->progress);
	pthread_mutex_destroy(&w->lock);
	free(w);
}

static int enqueue(durable_t *w, durable_item_t *it)
{
	pthread_mutex_lock(&w->lock);
	list_append(&w->queue, it);
	w->queued++;
	w->stats.queued++;
	pthread_cond_signal(&w->wake);
	pthread_mutex_unlock(&w->lock);
	return 0;
}

int durable_write_file(durable_t *w, const char *path, const void *data, size_t len, int mode,
		       durable_done_fn done, void *userdata)
{
	durable_item_t *it = item_new();
	if (!it)
		return -ENOMEM;
	it->path = strdup(path);
	it->data = malloc(len ? len : 1);
	if (!it->path || !it->data) {
		item_free(it);
		return -ENOMEM;
	}
	memcpy(it->data, data, len);
	it->len = len;
	it->mode = mode;
	it->done = done;
	it->userdata = userdata;
	return enqueue(w, it);
}

int durable_sync_fd(durable_t *w, int fd, durable_done_fn done, void *userdata)
{
	durable_item_t *it = item_new();
	int copy = fcntl(fd, F_DUPFD_CLOEXEC, 3);
	if (!it || copy < 0) {
		int r = it ? negative_errno() : -ENOMEM;
		free(it);
		return r;
	}
	it->fd = copy;
	it->done = done;
	it->userdata = userdata;
	return enqueue(w, it);
}

int durable_barrier(durable_t *w, durable_done_fn done, void *userdata)
{
	durable_item_t *it = item_new();
	if (!it)
		return -ENOMEM;
	it->done = done;
	it->userdata = userdata;
	return enqueue(w, it);
}

bool durable_pending(durable_t *w)
{
	pthread_mutex_lock(&w->lock);
	bool pending = w->written < w->queued;
	pthread_mutex_unlock(&w->lock);
	return pending;
}

void durable_sync(durable_t *w)
{
	pthread_mutex_lock(&w->lock);
	unsigned long long target = w->queued;
	while (w->written < target)
		pthread_cond_wait(&w->progress, &w->lock);
	pthread_mutex_unlock(&w->lock);
	run_callbacks(w);
}

void durable_get_stats(durable_t *w, durable_stats_t *ret)
{
	pthread_mutex_lock(&w->lock);
	*ret = w->stats;
	pthread_mutex_unlock(&w->lock);
}
