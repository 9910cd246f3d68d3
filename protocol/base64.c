/*
 * base64.c — see base64.h.
 */
#include "protocol/base64.h"
#include "common/macro.h"

#include <stdbool.h>
#include <stdint.h>

static const char alphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

int base64_encode(const void *data, size_t len, char **ret, size_t *ret_len)
{
	const uint8_t *in = data;
	size_t n = (len + 2) / 3 * 4;
	char *out = malloc(n + 1), *o = out;
	if (!out)
		return -ENOMEM;
	for (size_t i = 0; i < len; i += 3) {
		uint32_t v = (uint32_t)in[i] << 16;
		if (i + 1 < len)
			v |= (uint32_t)in[i + 1] << 8;
		if (i + 2 < len)
			v |= in[i + 2];
		*o++ = alphabet[(v >> 18) & 63];
		*o++ = alphabet[(v >> 12) & 63];
		*o++ = i + 1 < len ? alphabet[(v >> 6) & 63] : '=';
		*o++ = i + 2 < len ? alphabet[v & 63] : '=';
	}
	*o = 0;
	*ret = out;
	if (ret_len)
		*ret_len = n;
	return 0;
}

static int sextet(char c)
{
	if (c >= 'A' && c <= 'Z')
		return c - 'A';
	if (c >= 'a' && c <= 'z')
		return c - 'a' + 26;
	if (c >= '0' && c <= '9')
		return c - '0' + 52;
	if (c == '+')
		return 62;
	if (c == '/')
		return 63;
	return -1;
}

int base64_decode(const char *text, size_t len, void **ret, size_t *ret_len, size_t *bad_at)
{
	*bad_at = 0;
	if (len % 4) {
		*bad_at = len;
		return -EINVAL;
	}
	size_t pad = len >= 1 && text[len - 1] == '=' ? (len >= 2 && text[len - 2] == '=' ? 2 : 1) : 0;
	size_t n = len / 4 * 3 - pad;
	uint8_t *out = malloc(n + 1);
	if (!out)
		return -ENOMEM;
	size_t o = 0;
	for (size_t i = 0; i < len; i += 4) {
		uint32_t v = 0;
		for (size_t j = 0; j < 4; j++) {
			int s = sextet(text[i + j]);
			bool padding = text[i + j] == '=' && i + 4 == len && j >= 4 - pad;
			if (s < 0 && !padding) {
				free(out);
				*bad_at = i + j;
				return -EINVAL;
			}
			v = v << 6 | (uint32_t)(s < 0 ? 0 : s);
		}
		uint8_t b[3] = { (uint8_t)(v >> 16), (uint8_t)(v >> 8), (uint8_t)v };
		for (size_t j = 0; j < 3 && o < n; j++)
			out[o++] = b[j];
	}
	*ret = out;
	*ret_len = n;
	return 0;
}
