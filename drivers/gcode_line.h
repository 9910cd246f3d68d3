/*
 * gcode_line.h — one line of G-code as GRBL sees it: compacted (no spaces,
 * no comments, upper case, no real-time or control bytes) and cut into
 * letter/value words. The driver compacts what it streams; pitmill-sim
 * parses what it receives with the same rules.
 */
#ifndef PITMILL_DRIVERS_GCODE_LINE_H
#define PITMILL_DRIVERS_GCODE_LINE_H

#include <stdbool.h>
#include <stddef.h>

/* Writes the compacted form of `in` into `out` (always NUL-terminated) and
 * returns its full length, which may exceed outsz - 1 (then it was cut). */
size_t gcode_compact(const char *in, char *out, size_t outsz);

/* Reads the next word of a compacted line at *p. Returns 1 and the word,
 * 0 at the end of the line, or -N for GRBL error N (no letter, bad number). */
int gcode_next_word(const char **p, char *letter, double *value);

/* True for a line that writes GRBL's EEPROM ($x=, $I=, $N, $RST=, G10 L2/L20,
 * G28.1, G30.1): such lines must be sent alone, with nothing else in flight. */
bool gcode_writes_eeprom(const char *compact);

#endif
