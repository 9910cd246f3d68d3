/*
 * parse.h — the whole of a string as one number, inside the bounds the
 * caller allows.
 *
 * Command-line options, configuration keys and register maps all take
 * numbers as text. They all mean the same thing by "a number": the whole
 * string is the number (no trailing junk, no empty string), it is finite,
 * and it lies in [lo, hi]. One parser serves them so "5x" or "1e999" is
 * refused the same way everywhere; each caller words the message, naming
 * its option or key, the value and what is allowed.
 */
#ifndef PITMILL_COMMON_PARSE_H
#define PITMILL_COMMON_PARSE_H

#include <stdbool.h>
#include <stdint.h>

/* A decimal real number (strtod syntax) in [lo, hi]. -EINVAL if `s` is not
 * a number, -ERANGE if it is outside the bounds (or not finite). */
int parse_real(const char *s, double lo, double hi, double *ret);

/* A whole number in [lo, hi], digits only (no sign, no space): base 10, or
 * base 0 to also take 0x hex (and 0 octal, as strtoul does). -EINVAL if `s`
 * is not such a number, -ERANGE if it is outside the bounds. */
int parse_unsigned(const char *s, int base, uint64_t lo, uint64_t hi, uint64_t *ret);

/* yes/true/on/1 or no/false/off/0, in any case. -EINVAL for anything else. */
int parse_boolean(const char *s, bool *ret);

#endif
