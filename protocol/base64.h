/*
 * base64.h — RFC 4648 base64, for images sent inline in a submit request
 * and PNG previews in replies. Decoding is strict: the standard alphabet,
 * padding as the standard requires, no whitespace.
 */
#ifndef PITMILL_PROTOCOL_BASE64_H
#define PITMILL_PROTOCOL_BASE64_H

#include <stddef.h>

/* NUL-terminated encoding of `len` bytes; -ENOMEM. */
int base64_encode(const void *data, size_t len, char **ret, size_t *ret_len);
/* Decoded bytes (malloc'd); -EINVAL on any character or padding error, with
 * *bad_at set to the offending offset. */
int base64_decode(const char *text, size_t len, void **ret, size_t *ret_len, size_t *bad_at);

#endif
