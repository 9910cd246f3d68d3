/*
 * frame.h — newline-delimited framing over a Unix stream socket.
 *
 * The protocol is one JSON text per line (docs/protocol.md). A line is
 * bounded: a reader accepts at most `max_line` bytes before the newline,
 * except for a line that carries an inline image (its text contains the
 * member name "image_base64" followed by a string), which may grow to
 * `max_inline_line`. A line past its bound is an error the caller answers
 * and then closes the connection on, because the rest of the stream can no
 * longer be trusted to start at a line boundary.
 *
 * The reader also collects file descriptors passed with SCM_RIGHTS. A
 * descriptor belongs to the line it arrived with. A recvmsg() on a Unix
 * stream socket may glue earlier data to the sendmsg() that carried
 * descriptors, but it stops right after that one, so the last byte read
 * is always that sendmsg's: the reader notes its stream position, and a
 * request may take only descriptors that arrived no later than the end of
 * its own line. (A sender passes a descriptor with the bytes of one line,
 * as frame_send_fds does.) Once a request is handled, those it
 * left are closed: a refused request's descriptor never passes to the next.
 *
 * The writer is a buffer in front of a non-blocking socket: queueing never
 * blocks, and a peer that does not read until the buffer passes its cap is
 * the caller's to drop (or, better, to stop reading from before that).
 * Both buffers give their memory back once they are empty
 * (frame_reader_release, frame_writer_release), so a thousand idle
 * connections cost no more than their structures, and a burst leaves no
 * megabytes behind.
 */
#ifndef PITMILL_PROTOCOL_FRAME_H
#define PITMILL_PROTOCOL_FRAME_H

#include <stdbool.h>
#include <stddef.h>

#define FRAME_MAX_FDS 4

typedef struct frame_reader {
	char *buf;
	size_t start, len, cap;   /* unread bytes are buf[start, start+len) */
	size_t scanned;           /* bytes of the pending line already searched for '\n' */
	size_t max_line, max_inline_line;
	int fds[FRAME_MAX_FDS];
	unsigned long long fd_arrived_at[FRAME_MAX_FDS]; /* stream position of the last byte each came with */
	size_t n_fds;
	unsigned long long consumed; /* stream position of buf[start] */
	unsigned long long line_end; /* stream position just past the last line returned */
	bool fd_overflow;         /* more descriptors arrived than fit: they were closed */
} frame_reader_t;

void frame_reader_init(frame_reader_t *r, size_t max_line, size_t max_inline_line);
void frame_reader_free(frame_reader_t *r);
/* One recvmsg() on a non-blocking socket. Returns the bytes read, 0 at end of
 * stream, -EAGAIN when nothing is ready, or another negative errno. */
int frame_read(frame_reader_t *r, int fd);
/* Appends bytes as if read (for tests and the fuzzer). */
int frame_feed(frame_reader_t *r, const void *data, size_t len);
/* The next complete line without its newline, NUL-terminated in place and
 * valid until the next call on `r`. Returns 1 with a line, 0 when more bytes
 * are needed, -EMSGSIZE when the pending line is over its bound. */
int frame_next_line(frame_reader_t *r, char **line, size_t *len);
/* Takes the oldest descriptor passed with the last line returned (or an
 * earlier one); the caller owns it. -1 if there is none. */
int frame_take_fd(frame_reader_t *r);
/* How many descriptors came with the last line returned (or earlier). */
size_t frame_line_fds(const frame_reader_t *r);
/* Closes the descriptors the last line returned (and earlier ones) brought
 * and nobody took; those that came with later lines stay. */
void frame_drop_line_fds(frame_reader_t *r);
/* Frees the buffer if no unread byte is left in it. */
void frame_reader_release(frame_reader_t *r);
/* Whether the line is allowed the inline-image bound. */
bool frame_line_may_be_large(const char *text, size_t len);

typedef struct frame_writer {
	char *buf;
	size_t start, len, cap;
	size_t max_buffer;
} frame_writer_t;

void frame_writer_init(frame_writer_t *w, size_t max_buffer);
void frame_writer_free(frame_writer_t *w);
/* Queues bytes; -ENOBUFS if the buffer would pass max_buffer. */
int frame_queue(frame_writer_t *w, const void *data, size_t len);
/* Writes what it can without blocking. Returns 0 when the buffer is empty,
 * 1 when bytes remain (wait for POLLOUT), or a negative errno. */
int frame_flush(frame_writer_t *w, int fd);
static inline bool frame_pending(const frame_writer_t *w) { return w->len > 0; }
/* Frees the buffer if nothing is left to write. */
void frame_writer_release(frame_writer_t *w);

/* Blocking send of one buffer with descriptors attached to its first byte
 * (for clients). */
int frame_send_fds(int fd, const void *data, size_t len, const int *fds, size_t n_fds);

#endif
