/*
 * gcode_line.c — GRBL's line syntax.
 *
 * GRBL's protocol layer drops spaces, "(...)" and ";..." comments and folds
 * letters to upper case before the parser sees a line; real-time bytes never
 * reach the line at all (the serial interrupt takes them out). A streamer
 * that does the same on its side sends fewer bytes, so more lines fit in the
 * 128-byte receive buffer, and can never trip a feed hold with a stray '!'.
 *
 * Numbers follow GRBL's read_float(): an optional sign, digits, an optional
 * point and more digits; no exponent, at least one digit.
 */
#include "drivers/gcode_line.h"
#include "drivers/grbl.h"

#include <ctype.h>
#include <string.h>

size_t gcode_compact(const char *in, char *out, size_t outsz)
{
	size_t n = 0;
	int paren = 0;
	for (const unsigned char *s = (const unsigned char *)in; *s; s++) {
		unsigned char c = *s;
		if (grbl_is_realtime(c) || c < 0x20 || c == 0x7f || c == ' ')
			continue;
		if (paren) {
			if (c == ')')
				paren = 0;
			continue;
		}
		if (c == '(') {
			paren = 1;
			continue;
		}
		if (c == ';')
			break;
		if (n + 1 < outsz)
			out[n] = (char)toupper(c);
		n++;
	}
	if (outsz)
		out[n < outsz ? n : outsz - 1] = 0;
	return n;
}

int gcode_next_word(const char **p, char *letter, double *value)
{
	const char *s = *p;
	if (!*s)
		return 0;
	if (*s < 'A' || *s > 'Z')
		return -GRBL_ERR_EXPECTED_COMMAND_LETTER;
	*letter = *s++;
	bool negative = false, digits = false;
	if (*s == '-' || *s == '+')
		negative = *s++ == '-';
	double v = 0, scale = 1;
	bool point = false;
	for (; (*s >= '0' && *s <= '9') || (*s == '.' && !point); s++) {
		if (*s == '.') {
			point = true;
			continue;
		}
		digits = true;
		if (point) {
			scale /= 10;
			v += (*s - '0') * scale;
		} else
			v = v * 10 + (*s - '0');
	}
	if (!digits)
		return -GRBL_ERR_BAD_NUMBER_FORMAT;
	*value = negative ? -v : v;
	*p = s;
	return 1;
}

bool gcode_writes_eeprom(const char *c)
{
	if (c[0] == '$') {
		if (c[1] >= '0' && c[1] <= '9')
			return strchr(c, '=') != NULL;
		return !strncmp(c + 1, "I=", 2) || c[1] == 'N' || !strncmp(c + 1, "RST=", 4);
	}
	const char *p = c;
	char letter;
	double v;
	bool g10 = false, l2 = false, stores = false;
	while (gcode_next_word(&p, &letter, &v) > 0) {
		if (letter == 'G' && v == 10)
			g10 = true;
		else if (letter == 'L' && (v == 2 || v == 20))
			l2 = true;
		else if (letter == 'G' && (v > 28.05 && v < 28.15))
			stores = true;
		else if (letter == 'G' && (v > 30.05 && v < 30.15))
			stores = true;
	}
	return (g10 && l2) || stores;
}
