/*
 * test_protocol.c — framing, request decoding, encoders and base64 of
 * protocol/, including descriptor passing over a real socketpair.
 */
#include "tests/harness.h"
#include "protocol/base64.h"
#include "protocol/frame.h"
#include "protocol/message.h"

#include <fcntl.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <unistd.h>

TEST(frame_splits_lines_and_keeps_partial_ones)
{
	frame_reader_t r;
	frame_reader_init(&r, 64, 64);
	char *line;
	size_t len;
	frame_feed(&r, "{\"a\":1}\n{\"b\"", 12);
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	EXPECT_STR_EQ(line, "{\"a\":1}");
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 0);
	frame_feed(&r, ":2}\r\n", 5);
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	EXPECT_STR_EQ(line, "{\"b\":2}");
	EXPECT_INT_EQ(len, 7);
	frame_reader_free(&r);
}

TEST(frame_refuses_an_oversize_line_before_its_newline)
{
	frame_reader_t r;
	frame_reader_init(&r, 16, 1024);
	char big[40];
	memset(big, 'x', sizeof big);
	frame_feed(&r, big, sizeof big);
	char *line;
	size_t len;
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), -EMSGSIZE);
	frame_reader_free(&r);
}

TEST(frame_allows_inline_images_the_large_bound_only)
{
	frame_reader_t r;
	frame_reader_init(&r, 40, 200);
	const char *head = "{\"id\":1,\"cmd\":\"submit\",\"image_base64\": \"";
	frame_feed(&r, head, strlen(head));
	char pad[100];
	memset(pad, 'A', sizeof pad);
	frame_feed(&r, pad, sizeof pad);
	char *line;
	size_t len;
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 0);
	frame_feed(&r, pad, sizeof pad);
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), -EMSGSIZE);
	frame_reader_free(&r);
	EXPECT(frame_line_may_be_large("{\"image_base64\" : \"", 19));
	EXPECT(!frame_line_may_be_large("{\"image_base64\":1", 17));
	EXPECT(!frame_line_may_be_large("{\"name\":\"image_base64\"}", 23));
}

TEST(decode_names_what_is_wrong)
{
	proto_request_t req;
	const char *code;
	char err[256];
	EXPECT(proto_decode_request("nope", 4, 100, &req, &code, err, sizeof err) < 0);
	EXPECT_STR_EQ(code, PROTO_E_BAD_JSON);
	proto_request_done(&req);
	EXPECT(proto_decode_request("[1]", 3, 100, &req, &code, err, sizeof err) < 0);
	EXPECT_STR_EQ(code, PROTO_E_BAD_JSON);
	proto_request_done(&req);
	EXPECT(proto_decode_request("{\"cmd\":\"jobs\"}", 14, 100, &req, &code, err, sizeof err) < 0);
	EXPECT_STR_EQ(code, PROTO_E_BAD_REQUEST);
	EXPECT(strstr(err, "id") != NULL);
	proto_request_done(&req);
	EXPECT(proto_decode_request("{\"id\":7,\"cmd\":3}", 16, 100, &req, &code, err, sizeof err) < 0);
	EXPECT_STR_EQ(code, PROTO_E_BAD_REQUEST);
	EXPECT(req.id && json_integer_value(req.id) == 7);
	proto_request_done(&req);
	const char *ok = "{\"id\":\"x\",\"cmd\":\"jobs\"}";
	EXPECT_OK(proto_decode_request(ok, strlen(ok), 100, &req, &code, err, sizeof err));
	EXPECT_STR_EQ(req.cmd, "jobs");
	EXPECT_STR_EQ(json_string_value(req.id), "x");
	proto_request_done(&req);
	/* A long line must be a submit with an inline image. */
	EXPECT(proto_decode_request(ok, strlen(ok), 10, &req, &code, err, sizeof err) == -EMSGSIZE);
	EXPECT_STR_EQ(code, PROTO_E_TOO_LONG);
	proto_request_done(&req);
}

TEST(typed_getters_check_type_and_range)
{
	json_t *o = json_pack("{s:i,s:s,s:f,s:b}", "n", 5, "s", "x", "f", 2.5, "b", 1);
	char err[128];
	uint64_t u;
	double f;
	const char *s;
	bool b;
	EXPECT_INT_EQ(proto_get_uint(o, "n", true, 10, &u, err, sizeof err), 0);
	EXPECT_INT_EQ(u, 5);
	EXPECT(proto_get_uint(o, "n", true, 4, &u, err, sizeof err) < 0);
	EXPECT(strstr(err, "allowed") != NULL);
	EXPECT(proto_get_uint(o, "s", true, 4, &u, err, sizeof err) < 0);
	EXPECT(strstr(err, "integer") != NULL);
	EXPECT_INT_EQ(proto_get_uint(o, "missing", false, 4, &u, err, sizeof err), 1);
	EXPECT(proto_get_uint(o, "missing", true, 4, &u, err, sizeof err) < 0);
	EXPECT_INT_EQ(proto_get_number(o, "f", true, 0, 3, &f, err, sizeof err), 0);
	EXPECT(proto_get_string(o, "n", true, &s, err, sizeof err) < 0);
	EXPECT_INT_EQ(proto_get_bool(o, "b", true, &b, err, sizeof err), 0);
	EXPECT(b);
	json_decref(o);
}

/* One rule for every command: a wrong JSON type is bad_request (-EINVAL),
 * a right type out of range invalid_argument (-ERANGE) naming the value
 * and the range. */
TEST(a_wrong_type_and_a_value_out_of_range_are_told_apart)
{
	json_t *o = json_loads("{\"text\":\"12\",\"frac\":12.5,\"neg\":-5,\"big\":9223372036854775807,"
			       "\"num\":130,\"nan\":null}", 0, NULL);
	ASSERT(o != NULL);
	char err[128];
	int64_t i;
	double f;
	const char *s;
	EXPECT_INT_EQ(proto_get_int(o, "text", true, 0, 100, &i, err, sizeof err), -EINVAL);
	EXPECT_STR_EQ(err, "\"text\" must be an integer, not a string");
	EXPECT_STR_EQ(proto_error_code(-EINVAL), PROTO_E_BAD_REQUEST);
	EXPECT_INT_EQ(proto_get_int(o, "frac", true, 0, 100, &i, err, sizeof err), -EINVAL);
	EXPECT_STR_EQ(err, "\"frac\" must be an integer, not a number with a fraction");
	EXPECT_INT_EQ(proto_get_int(o, "neg", true, 1, 100, &i, err, sizeof err), -ERANGE);
	EXPECT_STR_EQ(err, "\"neg\" is -5; allowed 1..100");
	EXPECT_STR_EQ(proto_error_code(-ERANGE), PROTO_E_INVALID);
	uint64_t u;
	EXPECT_INT_EQ(proto_get_uint(o, "big", true, UINT32_MAX, &u, err, sizeof err), -ERANGE);
	EXPECT(strstr(err, "9223372036854775807; allowed 0..4294967295") != NULL);
	EXPECT_INT_EQ(proto_get_string(o, "num", true, &s, err, sizeof err), -EINVAL);
	EXPECT_STR_EQ(err, "\"num\" must be a string, not an integer");
	EXPECT_INT_EQ(proto_get_number(o, "num", true, 0, 100, &f, err, sizeof err), -ERANGE);
	EXPECT_INT_EQ(proto_get_number(o, "nan", false, 0, 100, &f, err, sizeof err), 1);
	EXPECT_INT_EQ(proto_get_number(o, "nan", true, 0, 100, &f, err, sizeof err), -EINVAL);
	json_decref(o);
}

TEST(buffers_are_released_once_empty_and_descriptors_counted_per_line)
{
	frame_reader_t r;
	frame_reader_init(&r, 64, 64);
	frame_feed(&r, "{\"a\":1}\n{\"b\"", 12);
	char *line;
	size_t len;
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	frame_reader_release(&r);
	EXPECT(r.buf != NULL); /* half a line is still in it */
	EXPECT_INT_EQ(frame_feed(&r, ":2}\n", 4), 0);
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	EXPECT_STR_EQ(line, "{\"b\":2}");
	frame_reader_release(&r);
	EXPECT(r.buf == NULL && r.cap == 0);
	EXPECT_INT_EQ(frame_feed(&r, "{}\n", 3), 0); /* and it grows again */
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	frame_reader_free(&r);

	frame_writer_t w;
	frame_writer_init(&w, 1 << 20);
	char big[100000];
	memset(big, 'x', sizeof big);
	EXPECT_INT_EQ(frame_queue(&w, big, sizeof big), 0);
	frame_writer_release(&w);
	EXPECT(w.buf != NULL); /* unsent bytes stay */
	w.start = w.len = 0;   /* as if flushed */
	frame_writer_release(&w);
	EXPECT(w.buf == NULL && w.cap == 0);
	frame_writer_free(&w);

	int sv[2], p1[2], p2[2];
	ASSERT(socketpair(AF_UNIX, SOCK_STREAM, 0, sv) == 0);
	ASSERT(pipe(p1) == 0 && pipe(p2) == 0);
	int two[2] = { p1[0], p2[0] };
	ASSERT_OK(frame_send_fds(sv[0], "{\"x\":1}\n", 8, two, 2));
	ASSERT_OK(frame_send_fds(sv[0], "{\"y\":1}\n", 8, &p1[1], 1));
	frame_reader_init(&r, 64, 64);
	EXPECT_INT_EQ(frame_read(&r, sv[1]), 8);
	EXPECT_INT_EQ(frame_read(&r, sv[1]), 8);
	EXPECT_INT_EQ(frame_line_fds(&r), 0); /* no line returned yet */
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	EXPECT_INT_EQ(frame_line_fds(&r), 2);
	frame_drop_line_fds(&r);
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	EXPECT_INT_EQ(frame_line_fds(&r), 1);
	frame_reader_free(&r);
	close(sv[0]);
	close(sv[1]);
	for (int i = 0; i < 2; i++)
		close(p1[i]), close(p2[i]);
}

TEST(encoders_make_one_line_each)
{
	json_t *id = json_integer(3);
	char *reply = proto_encode_reply(id, json_pack("{s:s}", "note", "two\nlines"));
	EXPECT(reply && strchr(reply, '\n') == reply + strlen(reply) - 1);
	EXPECT(strstr(reply, "\"ok\":true") != NULL);
	free(reply);
	char *error = proto_encode_error(id, PROTO_E_DENIED, "no");
	EXPECT(strstr(error, "\"code\":\"permission_denied\"") != NULL);
	free(error);
	char *event = proto_encode_event("job", NULL);
	EXPECT(strstr(event, "\"class\":\"event\"") != NULL);
	free(event);
	char *hello = proto_encode_hello(json_pack("{s:s}", "server", "pitmilld"));
	EXPECT_STR_EQ(hello, "{\"class\":\"hello\",\"server\":\"pitmilld\"}\n");
	free(hello);
	json_decref(id);
}

TEST(base64_round_trip_and_strictness)
{
	for (size_t n = 0; n < 20; n++) {
		unsigned char data[20];
		for (size_t i = 0; i < n; i++)
			data[i] = (unsigned char)(i * 37 + n);
		char *text;
		size_t tlen;
		ASSERT_OK(base64_encode(data, n, &text, &tlen));
		void *back;
		size_t blen, bad;
		ASSERT_OK(base64_decode(text, tlen, &back, &blen, &bad));
		EXPECT_INT_EQ(blen, n);
		EXPECT(memcmp(back, data, n) == 0);
		free(text);
		free(back);
	}
	void *out;
	size_t len, bad;
	EXPECT(base64_decode("QUJD", 4, &out, &len, &bad) == 0 && len == 3 && !memcmp(out, "ABC", 3));
	free(out);
	EXPECT(base64_decode("QU=D", 4, &out, &len, &bad) == -EINVAL);
	EXPECT_INT_EQ(bad, 2);
	EXPECT(base64_decode("QUJ", 3, &out, &len, &bad) == -EINVAL);
	EXPECT(base64_decode("QU J", 4, &out, &len, &bad) == -EINVAL);
}

TEST(descriptors_pass_over_a_socketpair)
{
	int sv[2];
	ASSERT(socketpair(AF_UNIX, SOCK_STREAM, 0, sv) == 0);
	int pipefd[2];
	ASSERT(pipe(pipefd) == 0);
	ASSERT_OK(frame_send_fds(sv[0], "{\"x\":1}\n", 8, &pipefd[0], 1));
	frame_reader_t r;
	frame_reader_init(&r, 64, 64);
	EXPECT_INT_EQ(frame_read(&r, sv[1]), 8);
	EXPECT_INT_EQ(frame_take_fd(&r), -1); /* its line is not read yet */
	char *line;
	size_t len;
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	int fd = frame_take_fd(&r);
	ASSERT(fd >= 0);
	EXPECT(write(pipefd[1], "z", 1) == 1);
	char c = 0;
	EXPECT(read(fd, &c, 1) == 1 && c == 'z');
	EXPECT_INT_EQ(frame_take_fd(&r), -1);
	close(fd);
	frame_reader_free(&r);
	close(pipefd[0]);
	close(pipefd[1]);
	close(sv[0]);
	close(sv[1]);
}

/* Three requests sent at once: the first brings a descriptor nobody takes
 * (a refused submit), the second brings none, the third brings its own. The
 * second must not get the first's or the third's, and the third its own. */
TEST(a_descriptor_belongs_to_the_line_it_came_with)
{
	int sv[2], a[2], b[2];
	ASSERT(socketpair(AF_UNIX, SOCK_STREAM, 0, sv) == 0);
	ASSERT(pipe(a) == 0 && pipe(b) == 0);
	ASSERT_OK(frame_send_fds(sv[0], "{\"n\":1}\n", 8, &a[0], 1));
	ASSERT_OK(frame_send_fds(sv[0], "{\"n\":2}\n", 8, NULL, 0));
	ASSERT_OK(frame_send_fds(sv[0], "{\"n\":3}\n", 8, &b[0], 1));
	frame_reader_t r;
	frame_reader_init(&r, 64, 64);
	int got = 0;
	for (int k; got < 24 && (k = frame_read(&r, sv[1])) > 0;)
		got += k;
	EXPECT_INT_EQ(got, 24);
	char *line;
	size_t len;
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	frame_drop_line_fds(&r); /* request 1 refused: its descriptor is closed */
	EXPECT_INT_EQ(r.n_fds, 1);
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	EXPECT_INT_EQ(frame_take_fd(&r), -1); /* request 2 brought none */
	frame_drop_line_fds(&r);
	EXPECT_INT_EQ(frame_next_line(&r, &line, &len), 1);
	int fd = frame_take_fd(&r);
	ASSERT(fd >= 0);
	EXPECT(write(b[1], "b", 1) == 1);
	char c = 0;
	EXPECT(read(fd, &c, 1) == 1 && c == 'b');
	close(fd);
	frame_reader_free(&r);
	for (int i = 0; i < 2; i++) {
		close(a[i]);
		close(b[i]);
		close(sv[i]);
	}
}

TEST(writer_buffers_up_to_its_cap)
{
	frame_writer_t w;
	frame_writer_init(&w, 10);
	EXPECT_OK(frame_queue(&w, "12345", 5));
	EXPECT_OK(frame_queue(&w, "12345", 5));
	EXPECT_INT_EQ(frame_queue(&w, "1", 1), -ENOBUFS);
	int sv[2];
	ASSERT(socketpair(AF_UNIX, SOCK_STREAM, 0, sv) == 0);
	EXPECT_INT_EQ(frame_flush(&w, sv[0]), 0);
	EXPECT(!frame_pending(&w));
	char buf[16];
	EXPECT(read(sv[1], buf, sizeof buf) == 10);
	frame_writer_free(&w);
	close(sv[0]);
	close(sv[1]);
}
