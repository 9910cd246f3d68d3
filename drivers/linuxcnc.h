/*
 * linuxcnc.h — the parts of the LinuxCNC driver (drivers/linuxcnc.c) that
 * are plain functions of text: where the linuxcncrsh server is, what one of
 * its reply lines says, and which program lines move the machine.
 *
 * The driver talks to a running LinuxCNC through linuxcncrsh, the telnet-
 * style server LinuxCNC ships (DISPLAY = linuxcncrsh, or `loadusr
 * linuxcncrsh` next to a GUI). Requests are lines ("get program_line",
 * "set pause"); with `set verbose on` every request gets exactly one reply
 * line: "KEY VALUE..." for a get, "SET KEY ACK" or "SET KEY NAK" for a set,
 * "GET KEY NAK" for a get it cannot answer. Replies end in "\r\n" (a set's
 * in "\n\r"), so a reader splits on either and skips empty lines. These
 * helpers are separate so the unit tests can check them on the exact
 * strings LinuxCNC 2.9 sends (docs/design.md, "LinuxCNC").
 */
#ifndef PITMILL_DRIVERS_LINUXCNC_H
#define PITMILL_DRIVERS_LINUXCNC_H

#include <stdbool.h>
#include <stddef.h>

#define LINUXCNC_DEFAULT_PORT 5007
#define LINUXCNC_MAX_JOINTS 9

/* `[machine] device` for driver = linuxcnc: [CONNECTPW:ENABLEPW@]HOST[:PORT].
 * The passwords default to linuxcncrsh's own (EMC, EMCTOO), the port to
 * 5007. -EINVAL with a message naming what is wrong. */
typedef struct linuxcnc_address {
	char host[128], port[16];
	char connect_pw[64], enable_pw[64];
} linuxcnc_address_t;
int linuxcnc_parse_address(const char *device, linuxcnc_address_t *ret, char *err, size_t errsz);

/* One reply line, split into its words (upper-cased, as LinuxCNC sends them
 * except for paths and messages, which `rest` keeps as sent). */
typedef struct linuxcnc_reply {
	char key[32];             /* "PROGRAM_LINE", "SET", "HELLO", ... */
	char word[LINUXCNC_MAX_JOINTS + 3][32];
	size_t n_words;           /* words after the key */
	const char *rest;         /* everything after the key and one space */
	bool nak;                 /* "... NAK" */
} linuxcnc_reply_t;
int linuxcnc_parse_reply(const char *line, linuxcnc_reply_t *ret);

/* Does this program line move an axis (an X, Y or Z word outside
 * comments)? The line LinuxCNC reports as executing is always one that does;
 * a program has run to its end when no later line does. */
bool linuxcnc_line_moves(const char *line);

/* [KINS] JOINTS from a LinuxCNC INI text, or -ENOENT. */
int linuxcnc_ini_joints(const char *ini_text);

#endif
