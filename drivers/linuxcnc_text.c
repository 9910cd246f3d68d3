/*
 * linuxcnc_text.c — reading what linuxcncrsh and a LinuxCNC configuration
 * say: the server's address as `[machine] device` gives it, reply lines,
 * INI values, and which program lines move the machine (linuxcnc.h).
 *
 * Kept apart from the driver's state machine (linuxcnc.c) because these are
 * pure functions the unit tests feed the exact strings LinuxCNC sends.
 */
#include "drivers/linuxcnc.h"

#include "common/macro.h"
#include "common/parse.h"

#include <ctype.h>
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* Copies [from, to) into dst (size dstsz); false if it does not fit or is empty. */
static bool copy_span(char *dst, size_t dstsz, const char *from, const char *to)
{
	size_t n = (size_t)(to - from);
	if (n == 0 || n >= dstsz)
		return false;
	memcpy(dst, from, n);
	dst[n] = 0;
	return true;
}

/* The problem with `device`, or NULL; the parts go into *a. */
static const char *address_problem(const char *device, linuxcnc_address_t *a)
{
	const char *p = device, *at = strrchr(device, '@');
	if (strpbrk(device, " \t\r\n"))
		return "no spaces allowed";
	if (at) {
		const char *colon = memchr(device, ':', (size_t)(at - device));
		if (!colon || !copy_span(a->connect_pw, sizeof a->connect_pw, device, colon) ||
		    !copy_span(a->enable_pw, sizeof a->enable_pw, colon + 1, at))
			return "the passwords before '@' must be CONNECTPW:ENABLEPW, both non-empty (linuxcncrsh's "
			       "--connectpw and --enablepw)";
		p = at + 1;
	}
	const char *colon = strrchr(p, ':');
	if (!copy_span(a->host, sizeof a->host, p, colon ? colon : p + strlen(p)))
		return "no host";
	uint64_t port;
	if (colon && parse_unsigned(colon + 1, 10, 1, 65535, &port) < 0)
		return "the port is not a number from 1 to 65535";
	if (colon)
		snprintf(a->port, sizeof a->port, "%u", (unsigned)port);
	return NULL;
}

int linuxcnc_parse_address(const char *device, linuxcnc_address_t *ret, char *err, size_t errsz)
{
	linuxcnc_address_t a = { .connect_pw = "EMC", .enable_pw = "EMCTOO" };
	snprintf(a.port, sizeof a.port, "%d", LINUXCNC_DEFAULT_PORT);
	const char *problem = address_problem(device, &a);
	if (problem) {
		if (err && errsz)
			snprintf(err, errsz, "device = '%s': %s; expected [CONNECTPW:ENABLEPW@]HOST[:PORT], e.g. "
				 "'localhost:5007'", device, problem);
		return -EINVAL;
	}
	*ret = a;
	return 0;
}

int linuxcnc_parse_reply(const char *line, linuxcnc_reply_t *ret)
{
	*ret = (linuxcnc_reply_t){ .rest = "" };
	while (*line == ' ')
		line++;
	const char *p = line;
	size_t n = strcspn(p, " ");
	if (n == 0 || n >= sizeof ret->key)
		return -EBADMSG;
	for (size_t i = 0; i < n; i++)
		ret->key[i] = (char)toupper((unsigned char)p[i]);
	p += n;
	if (*p == ' ')
		p++;
	ret->rest = p;
	while (*p && ret->n_words < ARRAY_SIZE(ret->word)) {
		while (*p == ' ')
			p++;
		size_t w = strcspn(p, " ");
		if (w == 0)
			break;
		char *dst = ret->word[ret->n_words++];
		size_t keep = w < sizeof ret->word[0] - 1 ? w : sizeof ret->word[0] - 1;
		for (size_t i = 0; i < keep; i++)
			dst[i] = (char)toupper((unsigned char)p[i]);
		dst[keep] = 0;
		p += w;
	}
	ret->nak = ret->n_words > 0 && !strcmp(ret->word[ret->n_words - 1], "NAK");
	return 0;
}

bool linuxcnc_line_moves(const char *line)
{
	int depth = 0;
	for (const char *p = line; *p; p++) {
		if (*p == ';')
			return false;
		if (*p == '(')
			depth++;
		else if (*p == ')' && depth > 0)
			depth--;
		else if (depth == 0 && strchr("XYZxyz", *p))
			return true;
	}
	return false;
}

/* The value of `key` in `section` of an INI text, trimmed, into buf. */
static int ini_value(const char *text, const char *section, const char *key, char *buf, size_t bufsz)
{
	bool in = false;
	for (const char *l = text; l && *l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
		while (*l == ' ' || *l == '\t')
			l++;
		size_t len = strcspn(l, "\n");
		if (*l == '[') {
			size_t sl = strlen(section);
			in = len > sl + 1 && !strncmp(l + 1, section, sl) && l[sl + 1] == ']';
			continue;
		}
		size_t kl = strlen(key);
		if (!in || len <= kl || strncmp(l, key, kl) || !strchr(" \t=", l[kl]))
			continue;
		const char *v = l + kl;
		while (*v == ' ' || *v == '\t')
			v++;
		if (*v != '=')
			continue;
		v++;
		while (*v == ' ' || *v == '\t')
			v++;
		size_t vl = strcspn(v, "\n#;");
		while (vl && (v[vl - 1] == ' ' || v[vl - 1] == '\t' || v[vl - 1] == '\r'))
			vl--;
		if (vl == 0 || vl >= bufsz)
			return -ENOENT;
		memcpy(buf, v, vl);
		buf[vl] = 0;
		return 0;
	}
	return -ENOENT;
}

int linuxcnc_ini_joints(const char *ini_text)
{
	char v[32];
	uint64_t n;
	if (ini_value(ini_text, "KINS", "JOINTS", v, sizeof v) < 0 ||
	    parse_unsigned(v, 10, 1, LINUXCNC_MAX_JOINTS, &n) < 0)
		return -ENOENT;
	return (int)n;
}
