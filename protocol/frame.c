/*
 * frame.c — see frame.h. Buffers grow by doubling up to the bound they
 * serve; consumed bytes are dropped lazily by moving the tail to the front
 * only when space is needed, so a burst of small lines costs no copying.
 */
#include "protocol/frame.h"
#include "common/macro.h"

#include <string.h>
#include <sys/socket.h>

void frame_reader_init(frame_reader_t *r, size_t max_line, size_t max_inline_line)
{
	*r = (frame_reader_t){ .max_line = max_line, .max_inline_line = MAX(max_line, max_inline_line) };
}

void frame_reader_free(frame_reader_t *r)
{
	free(r->buf);
	for (size_t i = 0; i < r->n_fds; i++)
		close(r->fds[i]);
	*r = (frame_reader_t){ 0 };
}

/* Room for at least `need` more bytes after the unread ones. The buffer never
 * exceeds the inline bound plus one read's worth. */
static int reader_reserve(frame_reader_t *r, size_t need)
{
	if (r->start > 0 && r->start + r->len + need > r->cap) {
		memmove(r->buf, r->buf + r->start, r->len);
		r->start = 0;
	}
	if (r->len + need + 1 <= r->cap)
		return 0;
	size_t cap = MAX(r->cap * 2, (size_t)4096);
	while (cap < r->len + need + 1)
		cap *= 2;
	char *n = realloc(r->buf, cap);
	if (!n)
		return -ENOMEM;
	r->buf = n;
	r->cap = cap;
	return 0;
}

static void reader_keep_fds(frame_reader_t *r, struct msghdr *msg, size_t n_read)
{
	unsigned long long arrived_at = r->consumed + r->len + n_read - 1;
	for (struct cmsghdr *c = CMSG_FIRSTHDR(msg); c; c = CMSG_NXTHDR(msg, c)) {
		if (c->cmsg_level != SOL_SOCKET || c->cmsg_type != SCM_RIGHTS)
			continue;
		size_t n = (c->cmsg_len - CMSG_LEN(0)) / sizeof(int);
		int *fds = (int *)CMSG_DATA(c);
		for (size_t i = 0; i < n; i++) {
			if (r->n_fds < FRAME_MAX_FDS) {
				r->fd_arrived_at[r->n_fds] = arrived_at;
				r->fds[r->n_fds++] = fds[i];
			} else {
				close(fds[i]);
				r->fd_overflow = true;
			}
		}
	}
}

int frame_read(frame_reader_t *r, int fd)
{
	const size_t chunk = 64 * 1024;
	int k = reader_reserve(r, chunk);
	if (k < 0)
		return k;
	struct iovec iov = { .iov_base = r->buf + r->start + r->len, .iov_len = chunk };
	union {
		struct cmsghdr align;
		char space[CMSG_SPACE(sizeof(int) * FRAME_MAX_FDS)];
	} control;
	struct msghdr msg = { .msg_iov = &iov, .msg_iovlen = 1,
			      .msg_control = &control, .msg_controllen = sizeof control };
	ssize_t n = recvmsg(fd, &msg, MSG_DONTWAIT | MSG_CMSG_CLOEXEC);
	if (n < 0)
		return errno == EWOULDBLOCK ? -EAGAIN : negative_errno();
	if (n > 0)
		reader_keep_fds(r, &msg, (size_t)n);
	if (msg.msg_flags & MSG_CTRUNC)
		r->fd_overflow = true;
	r->len += (size_t)n;
	return (int)n;
}

int frame_feed(frame_reader_t *r, const void *data, size_t len)
{
	int k = reader_reserve(r, len);
	if (k < 0)
		return k;
	memcpy(r->buf + r->start + r->len, data, len);
	r->len += len;
	return 0;
}

/* The inline-image allowance: the member "image_base64" whose value is a
 * string, with the whitespace JSON permits around the colon. The decoder
 * checks afterwards that a long line really is a submit whose bulk is that
 * member, so the scan only needs to be cheap and never too strict. */
bool frame_line_may_be_large(const char *text, size_t len)
{
	static const char key[] = "\"image_base64\"";
	const size_t klen = sizeof key - 1;
	const char *end = text + len;
	for (const char *p = text; (size_t)(end - p) > klen; p++) {
		p = memchr(p, '"', (size_t)(end - p));
		if (!p || (size_t)(end - p) <= klen)
			return false;
		if (memcmp(p, key, klen))
			continue;
		const char *q = p + klen;
		while (q < end && strchr(" \t\r", *q))
			q++;
		if (q >= end || *q != ':')
			continue;
		q++;
		while (q < end && strchr(" \t\r", *q))
			q++;
		if (q < end && *q == '"')
			return true;
	}
	return false;
}

int frame_next_line(frame_reader_t *r, char **line, size_t *len)
{
	char *base = r->buf + r->start;
	char *nl = r->len > r->scanned ? memchr(base + r->scanned, '\n', r->len - r->scanned) : NULL;
	size_t line_len = nl ? (size_t)(nl - base) : r->len;
	if (line_len > r->max_line &&
	    (line_len > r->max_inline_line || !frame_line_may_be_large(base, MIN(line_len, r->max_line))))
		return -EMSGSIZE;
	if (!nl) {
		r->scanned = r->len;
		return 0;
	}
	*nl = 0;
	if (line_len > 0 && base[line_len - 1] == '\r')
		base[--line_len] = 0;
	*line = base;
	*len = line_len;
	size_t used = (size_t)(nl - base) + 1;
	r->consumed += used;
	r->line_end = r->consumed;
	r->start += used;
	r->len -= used;
	r->scanned = 0;
	if (r->len == 0)
		r->start = 0;
	return 1;
}

void frame_reader_release(frame_reader_t *r)
{
	if (r->len > 0)
		return;
	free(r->buf);
	r->buf = NULL;
	r->start = r->cap = r->scanned = 0;
}

static void reader_forget_fd(frame_reader_t *r, size_t i)
{
	r->n_fds--;
	memmove(r->fds + i, r->fds + i + 1, (r->n_fds - i) * sizeof *r->fds);
	memmove(r->fd_arrived_at + i, r->fd_arrived_at + i + 1, (r->n_fds - i) * sizeof *r->fd_arrived_at);
}

int frame_take_fd(frame_reader_t *r)
{
	if (r->n_fds == 0 || r->fd_arrived_at[0] >= r->line_end)
		return -1;
	int fd = r->fds[0];
	reader_forget_fd(r, 0);
	return fd;
}

size_t frame_line_fds(const frame_reader_t *r)
{
	size_t n = 0;
	while (n < r->n_fds && r->fd_arrived_at[n] < r->line_end)
		n++;
	return n;
}

void frame_drop_line_fds(frame_reader_t *r)
{
	while (r->n_fds > 0 && r->fd_arrived_at[0] < r->line_end) {
		close(r->fds[0]);
		reader_forget_fd(r, 0);
	}
}

void frame_writer_init(frame_writer_t *w, size_t max_buffer)
{
	*w = (frame_writer_t){ .max_buffer = max_buffer };
}

void frame_writer_free(frame_writer_t *w)
{
	free(w->buf);
	*w = (frame_writer_t){ 0 };
}

void frame_writer_release(frame_writer_t *w)
{
	if (w->len > 0)
		return;
	free(w->buf);
	w->buf = NULL;
	w->start = w->cap = 0;
}

int frame_queue(frame_writer_t *w, const void *data, size_t len)
{
	if (w->len + len > w->max_buffer)
		return -ENOBUFS;
	if (w->start + w->len + len > w->cap) {
		if (w->start > 0) {
			memmove(w->buf, w->buf + w->start, w->len);
			w->start = 0;
		}
		if (w->len + len > w->cap) {
			size_t cap = MAX(w->cap * 2, (size_t)4096);
			while (cap < w->len + len)
				cap *= 2;
			char *n = realloc(w->buf, cap);
			if (!n)
				return -ENOMEM;
			w->buf = n;
			w->cap = cap;
		}
	}
	memcpy(w->buf + w->start + w->len, data, len);
	w->len += len;
	return 0;
}

int frame_flush(frame_writer_t *w, int fd)
{
	while (w->len > 0) {
		ssize_t n = send(fd, w->buf + w->start, w->len, MSG_DONTWAIT | MSG_NOSIGNAL);
		if (n < 0) {
			if (errno == EINTR)
				continue;
			if (errno == EWOULDBLOCK)
				return 1;
			return negative_errno();
		}
		w->start += (size_t)n;
		w->len -= (size_t)n;
	}
	w->start = 0;
	return 0;
}

int frame_send_fds(int fd, const void *data, size_t len, const int *fds, size_t n_fds)
{
	if (n_fds > FRAME_MAX_FDS)
		return -EINVAL;
	const char *p = data;
	union {
		struct cmsghdr align;
		char space[CMSG_SPACE(sizeof(int) * FRAME_MAX_FDS)];
	} control;
	memset(&control, 0, sizeof control);
	bool first = true;
	while (len > 0) {
		struct iovec iov = { .iov_base = (void *)p, .iov_len = len };
		struct msghdr msg = { .msg_iov = &iov, .msg_iovlen = 1 };
		if (first && n_fds > 0) {
			msg.msg_control = &control;
			msg.msg_controllen = CMSG_SPACE(sizeof(int) * n_fds);
			struct cmsghdr *c = CMSG_FIRSTHDR(&msg);
			c->cmsg_level = SOL_SOCKET;
			c->cmsg_type = SCM_RIGHTS;
			c->cmsg_len = CMSG_LEN(sizeof(int) * n_fds);
			memcpy(CMSG_DATA(c), fds, sizeof(int) * n_fds);
		}
		ssize_t n = sendmsg(fd, &msg, MSG_NOSIGNAL);
		if (n < 0) {
			if (errno == EINTR)
				continue;
			return negative_errno();
		}
		first = false;
		p += n;
		len -= (size_t)n;
	}
	return 0;
}
