/*
 * vfd_maps.c — the drives pitmill knows, as vfd_map_t tables, and the
 * parsers for the `generic` map's register syntax.
 *
 * The registers are the ones LinuxCNC's user-space VFD components use
 * (gs2_vfd, wj200_vfd, vfs11_vfd, hy_gt_vfd), 0-based. In each map the
 * frequency is written before the run command, so the drive never starts
 * towards a stale frequency, and "stop" is a ramp-down stop, not a coast.
 */
#include "drivers/vfd_map.h"
#include "common/parse.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#define HR(a) { VFD_HOLDING, (a) }
#define COIL(a) { VFD_COIL, (a) }
#define SEQ(...) { .writes = { __VA_ARGS__ }, .n = sizeof((vfd_write_t[]){ __VA_ARGS__ }) / sizeof(vfd_write_t) }

static const vfd_map_t builtin_maps[] = {
	/* AutomationDirect GS2: parameters 9.26 (0x091A) frequency in 0.1 Hz,
	 * 9.27 run, 9.28 direction, 9.30 serial fault reset; the status block
	 * 0x2100..: error code, status, frequency command, output Hz ×10,
	 * current A ×10. */
	{
		.name = "gs2",
		.description = "AutomationDirect GS2",
		.run_forward = SEQ({ HR(0x091C), 0 }, { HR(0x091B), 1 }),
		.stop = SEQ({ HR(0x091B), 0 }),
		.reset_fault = SEQ({ HR(0x091E), 1 }),
		.frequency = HR(0x091A), .frequency_scale = { .per_unit = 10 },
		.output_hz = HR(0x2103), .output_hz_scale = { .per_unit = 10 },
		.current = HR(0x2104), .current_scale = { .per_unit = 10 },
		.fault = HR(0x2100), .fault_mask = 0xFFFF,
		.baud = 38400, .parity = 'O', .stop_bits = 1,
	},
	/* Hitachi WJ200: coil 0 run, coil 1 direction, coil 3 trip reset;
	 * holding 0x0001 frequency source in 0.01 Hz (FC 16); coil 0x17 alarm;
	 * 0x1001 output frequency, 0x1002 output current, both ×100. */
	{
		.name = "wj200",
		.description = "Hitachi WJ200",
		.run_forward = SEQ({ COIL(1), 0 }, { COIL(0), 1 }),
		.stop = SEQ({ COIL(0), 0 }),
		.reset_fault = SEQ({ COIL(3), 1 }),
		.frequency = HR(0x0001), .frequency_scale = { .per_unit = 100 },
		.write_multiple = true,
		.output_hz = HR(0x1001), .output_hz_scale = { .per_unit = 100 },
		.current = HR(0x1002), .current_scale = { .per_unit = 100 },
		.fault = COIL(0x17), .fault_mask = 1,
		.baud = 9600, .parity = 'N', .stop_bits = 1,
	},
	/* Toshiba VF-S11: command word 0xFA00 (0xC000 gives the link command
	 * and frequency priority, 0x0400 run, 0x2000 fault reset), 0xFA01
	 * frequency ×100; 0xFD00 output frequency ×100, 0xFD01 status (0x0002
	 * tripped), 0xFC90 trip code, 0xFE03 output current in 0.01 % of rated. */
	{
		.name = "vfs11",
		.description = "Toshiba VF-S11",
		.run_forward = SEQ({ HR(0xFA00), 0xC400 }),
		.stop = SEQ({ HR(0xFA00), 0xC000 }),
		.reset_fault = SEQ({ HR(0xFA00), 0xE000 }),
		.frequency = HR(0xFA01), .frequency_scale = { .per_unit = 100 },
		.output_hz = HR(0xFD00), .output_hz_scale = { .per_unit = 100 },
		.current = HR(0xFE03), .current_scale = { .full_scale = 10000 },
		.fault = HR(0xFD01), .fault_mask = 0x0002,
		.fault_code = HR(0xFC90),
		.baud = 19200, .parity = 'E', .stop_bits = 1,
	},
	/* Huanyang GT: control 0x1000 (1 forward run, 5 stop, 7 fault reset),
	 * frequency 0x2000 in 0.01 % of maximum; monitor 0x3000 running
	 * frequency ×100, 0x3004 output current ×10; fault code 0x5000. */
	{
		.name = "hy-gt",
		.description = "Huanyang GT",
		.run_forward = SEQ({ HR(0x1000), 1 }),
		.stop = SEQ({ HR(0x1000), 5 }),
		.reset_fault = SEQ({ HR(0x1000), 7 }),
		.frequency = HR(0x2000), .frequency_scale = { .full_scale = 10000 },
		.output_hz = HR(0x3000), .output_hz_scale = { .per_unit = 100 },
		.current = HR(0x3004), .current_scale = { .per_unit = 10 },
		.fault = HR(0x5000), .fault_mask = 0xFFFF,
		.baud = 9600, .parity = 'N', .stop_bits = 1,
	},
};

const vfd_map_t *vfd_map_builtin(const char *name)
{
	for (size_t i = 0; i < sizeof builtin_maps / sizeof builtin_maps[0]; i++)
		if (!strcasecmp(builtin_maps[i].name, name))
			return &builtin_maps[i];
	return NULL;
}

static const struct {
	const char *prefix;
	vfd_space_t space;
} space_names[] = {
	{ "hr", VFD_HOLDING }, { "ir", VFD_INPUT }, { "coil", VFD_COIL }, { "di", VFD_DISCRETE },
};

/* A 16-bit number, decimal or 0x hex, spanning exactly [s, end). */
static int parse_u16(const char *s, const char *end, uint16_t *ret)
{
	char buf[16];
	size_t n = (size_t)(end - s);
	if (n == 0 || n >= sizeof buf)
		return -EINVAL;
	memcpy(buf, s, n);
	buf[n] = 0;
	uint64_t v;
	if (parse_unsigned(buf, 0, 0, 0xFFFF, &v) < 0)
		return -EINVAL;
	*ret = (uint16_t)v;
	return 0;
}

static const char *skip_space(const char *s)
{
	while (isspace((unsigned char)*s))
		s++;
	return s;
}

/* Parses a reference spanning [s, end), whitespace trimmed. */
static int parse_ref_span(const char *s, const char *end, vfd_ref_t *ref)
{
	s = skip_space(s);
	while (end > s && isspace((unsigned char)end[-1]))
		end--;
	const char *colon = memchr(s, ':', (size_t)(end - s));
	if (!colon)
		return -EINVAL;
	for (size_t i = 0; i < sizeof space_names / sizeof space_names[0]; i++) {
		if (strlen(space_names[i].prefix) == (size_t)(colon - s) &&
		    !strncasecmp(s, space_names[i].prefix, (size_t)(colon - s))) {
			ref->space = space_names[i].space;
			return parse_u16(skip_space(colon + 1), end, &ref->addr);
		}
	}
	return -EINVAL;
}

int vfd_ref_parse(const char *text, vfd_ref_t *ref)
{
	return parse_ref_span(text, text + strlen(text), ref);
}

const char *vfd_ref_format(vfd_ref_t ref, char *buf, size_t size)
{
	const char *prefix = "none";
	for (size_t i = 0; i < sizeof space_names / sizeof space_names[0]; i++)
		if (space_names[i].space == ref.space)
			prefix = space_names[i].prefix;
	if (ref.space == VFD_NONE)
		snprintf(buf, size, "none");
	else
		snprintf(buf, size, "%s:0x%04X", prefix, ref.addr);
	return buf;
}

int vfd_sequence_parse(const char *text, vfd_sequence_t *seq, char *err, size_t errsz)
{
	vfd_sequence_t out = { .n = 0 };
	const char *s = text;
	for (;;) {
		const char *comma = strchr(s, ',');
		const char *end = comma ? comma : s + strlen(s);
		const char *eq = memchr(s, '=', (size_t)(end - s));
		if (out.n == VFD_MAX_WRITES) {
			snprintf(err, errsz, "more than %d writes", VFD_MAX_WRITES);
			return -EINVAL;
		}
		vfd_write_t *w = &out.writes[out.n];
		if (!eq || parse_ref_span(s, eq, &w->ref) < 0) {
			snprintf(err, errsz, "'%.*s' is not SPACE:ADDRESS=VALUE (SPACE hr or coil)", (int)(end - s), s);
			return -EINVAL;
		}
		const char *v = skip_space(eq + 1), *vend = end;
		while (vend > v && isspace((unsigned char)vend[-1]))
			vend--;
		if (parse_u16(v, vend, &w->value) < 0) {
			snprintf(err, errsz, "'%.*s' has no value 0..65535", (int)(end - s), s);
			return -EINVAL;
		}
		if (w->ref.space != VFD_HOLDING && w->ref.space != VFD_COIL) {
			snprintf(err, errsz, "'%.*s' writes to a read-only space (only hr and coil are writable)",
				 (int)(end - s), s);
			return -EINVAL;
		}
		if (w->ref.space == VFD_COIL && w->value > 1) {
			snprintf(err, errsz, "'%.*s' sets a coil to %u (a coil takes 0 or 1)", (int)(end - s), s,
				 w->value);
			return -EINVAL;
		}
		out.n++;
		if (!comma)
			break;
		s = comma + 1;
	}
	*seq = out;
	return 0;
}

double vfd_scale_to_raw(vfd_scale_t s, double value, double full)
{
	if (s.full_scale > 0)
		return full > 0 ? value / full * s.full_scale : 0;
	return value * s.per_unit;
}

double vfd_scale_from_raw(vfd_scale_t s, double raw, double full)
{
	if (s.full_scale > 0)
		return raw / s.full_scale * full;
	return s.per_unit > 0 ? raw / s.per_unit : 0;
}
