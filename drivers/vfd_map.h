/*
 * vfd_map.h — how one model of variable-frequency drive is spoken to over
 * Modbus, written down as data.
 *
 * Every drive pitmill knows reduces to the same few things: a short list of
 * writes that runs the motor forward, one that stops it, one that clears a
 * trip; a register that takes the frequency command in some scaling; and
 * registers (or coils) to read back the output frequency, the motor current
 * and the fault state. The built-in maps (vfd_maps.c: AutomationDirect GS2,
 * Hitachi WJ200, Toshiba VF-S11, Huanyang GT) are tables of exactly this
 * shape, and the `generic` map is the same table filled from the [spindle]
 * section of pitmill.conf, so one code path drives all of them.
 *
 * Addresses are 0-based, as libmodbus and the drive manuals' hex
 * addresses use them.
 */
#ifndef PITMILL_DRIVERS_VFD_MAP_H
#define PITMILL_DRIVERS_VFD_MAP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum vfd_space {
	VFD_NONE,         /* not present in this map */
	VFD_HOLDING,      /* holding register: read FC 3, written FC 6 or FC 16 */
	VFD_INPUT,        /* input register: read FC 4 */
	VFD_COIL,         /* coil: read FC 1, written FC 5 */
	VFD_DISCRETE,     /* discrete input: read FC 2 */
} vfd_space_t;

typedef struct vfd_ref {
	vfd_space_t space;
	uint16_t addr;
} vfd_ref_t;

typedef struct vfd_write {
	vfd_ref_t ref;
	uint16_t value;
} vfd_write_t;

#define VFD_MAX_WRITES 4

/* Writes sent in order, e.g. "direction forward" then "run". */
typedef struct vfd_sequence {
	vfd_write_t writes[VFD_MAX_WRITES];
	unsigned n;
} vfd_sequence_t;

/* A raw register value to a physical quantity. Either `per_unit` raw counts
 * per Hz (or per A), or, when `full_scale` > 0, `full_scale` counts at the
 * drive's maximum frequency (rated current): the Huanyang GT takes its
 * frequency in 0.01 % of maximum, the VF-S11 reports current in 0.01 % of
 * rated. */
typedef struct vfd_scale {
	double per_unit;
	double full_scale;
} vfd_scale_t;

typedef struct vfd_map {
	const char *name;
	const char *description;      /* the drive, for logs */
	vfd_sequence_t run_forward;   /* written after the frequency command */
	vfd_sequence_t stop;
	vfd_sequence_t reset_fault;
	vfd_ref_t frequency;          /* frequency command (holding register) */
	vfd_scale_t frequency_scale;
	bool write_multiple;          /* registers written with FC 16 instead of FC 6 */
	vfd_ref_t output_hz;          /* output frequency feedback */
	vfd_scale_t output_hz_scale;
	vfd_ref_t current;            /* motor current feedback; VFD_NONE: no load monitor */
	vfd_scale_t current_scale;
	vfd_ref_t fault;              /* tripped when (value & fault_mask) != 0 */
	uint16_t fault_mask;
	vfd_ref_t fault_code;         /* the trip code, when `fault` is only a status bit */
	/* Serial link the drive ships with. */
	unsigned baud;
	char parity;                  /* 'N', 'E', 'O' */
	unsigned stop_bits;
} vfd_map_t;

/* The built-in map called `name`, or NULL. */
const vfd_map_t *vfd_map_builtin(const char *name);

/* Parses "hr:0x091B", "ir:12", "coil:0", "di:0x17" into `ref`. */
int vfd_ref_parse(const char *text, vfd_ref_t *ref);
/* Parses "hr:0x091C=0, hr:0x091B=1" (at most VFD_MAX_WRITES writes, each to a
 * holding register or a coil; a coil takes 0 or 1). */
int vfd_sequence_parse(const char *text, vfd_sequence_t *seq, char *err, size_t errsz);
/* "hr:0x091B" for messages and logs; returns `buf`. */
const char *vfd_ref_format(vfd_ref_t ref, char *buf, size_t size);

/* Raw counts for `value` (Hz or A); `full` is max_hz or rated current. */
double vfd_scale_to_raw(vfd_scale_t s, double value, double full);
double vfd_scale_from_raw(vfd_scale_t s, double raw, double full);

#endif
