/*
 * fuzz_protocol.c — libFuzzer target for the protocol decoder: arbitrary
 * bytes go through the line framer in uneven pieces, every complete line
 * through the request decoder, and the members a daemon command reads
 * through the typed getters and base64. Nothing may crash, leak or read out
 * of bounds; sizes are kept small so the fuzzer reaches the oversize paths.
 *
 *   make fuzz            builds build-fuzz/fuzz_protocol (clang)
 *   build-fuzz/fuzz_protocol -max_total_time=20
 */
#include "protocol/base64.h"
#include "protocol/frame.h"
#include "protocol/message.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static void exercise(const proto_request_t *req)
{
	char err[256];
	const char *s;
	uint64_t u;
	double d;
	bool b;
	proto_get_uint(req->root, "job", false, UINT32_MAX, &u, err, sizeof err);
	proto_get_number(req->root, "lambda", false, 0, 1000, &d, err, sizeof err);
	proto_get_bool(req->root, "image_fd", false, &b, err, sizeof err);
	proto_get_string(req->root, "name", false, &s, err, sizeof err);
	if (proto_get_string(req->root, "image_base64", false, &s, err, sizeof err) == 0) {
		void *bytes;
		size_t len, bad;
		if (base64_decode(s, strlen(s), &bytes, &len, &bad) == 0)
			free(bytes);
	}
	free(proto_encode_reply(req->id, json_pack("{s:s}", "cmd", req->cmd)));
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	frame_reader_t r;
	frame_reader_init(&r, 256, 4096);
	size_t step = size ? (size_t)data[0] % 64 + 1 : 1;
	for (size_t off = 0; off < size; off += step) {
		frame_feed(&r, data + off, size - off < step ? size - off : step);
		char *line;
		size_t len;
		int k;
		while ((k = frame_next_line(&r, &line, &len)) == 1) {
			proto_request_t req;
			const char *code;
			char err[256];
			if (proto_decode_request(line, len, 256, &req, &code, err, sizeof err) == 0)
				exercise(&req);
			else
				free(proto_encode_error(req.id, code, err));
			proto_request_done(&req);
		}
		if (k < 0)
			break; /* oversize: the daemon closes here */
	}
	frame_reader_free(&r);
	return 0;
}
