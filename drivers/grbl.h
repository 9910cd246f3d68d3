/*
 * grbl.h — GRBL 1.1's numbers: its error and alarm codes with the messages
 * GRBL's own tables give them, the real-time command bytes, and the status
 * report mask bits. Shared by the GRBL driver and pitmill-sim, so both sides
 * of the wire agree on what a number means.
 */
#ifndef PITMILL_DRIVERS_GRBL_H
#define PITMILL_DRIVERS_GRBL_H

enum grbl_error {
	GRBL_ERR_EXPECTED_COMMAND_LETTER = 1,
	GRBL_ERR_BAD_NUMBER_FORMAT = 2,
	GRBL_ERR_INVALID_STATEMENT = 3,
	GRBL_ERR_NEGATIVE_VALUE = 4,
	GRBL_ERR_SETTING_DISABLED = 5,
	GRBL_ERR_SETTING_STEP_PULSE_MIN = 6,
	GRBL_ERR_SETTING_READ_FAIL = 7,
	GRBL_ERR_IDLE_ERROR = 8,
	GRBL_ERR_SYSTEM_GC_LOCK = 9,
	GRBL_ERR_SOFT_LIMIT_ERROR = 10,
	GRBL_ERR_OVERFLOW = 11,
	GRBL_ERR_MAX_STEP_RATE_EXCEEDED = 12,
	GRBL_ERR_CHECK_DOOR = 13,
	GRBL_ERR_LINE_LENGTH_EXCEEDED = 14,
	GRBL_ERR_TRAVEL_EXCEEDED = 15,
	GRBL_ERR_INVALID_JOG_COMMAND = 16,
	GRBL_ERR_SETTING_DISABLED_LASER = 17,
	GRBL_ERR_GCODE_UNSUPPORTED_COMMAND = 20,
	GRBL_ERR_GCODE_MODAL_GROUP_VIOLATION = 21,
	GRBL_ERR_GCODE_UNDEFINED_FEED_RATE = 22,
	GRBL_ERR_GCODE_COMMAND_VALUE_NOT_INTEGER = 23,
	GRBL_ERR_GCODE_AXIS_COMMAND_CONFLICT = 24,
	GRBL_ERR_GCODE_WORD_REPEATED = 25,
	GRBL_ERR_GCODE_NO_AXIS_WORDS = 26,
	GRBL_ERR_GCODE_INVALID_LINE_NUMBER = 27,
	GRBL_ERR_GCODE_VALUE_WORD_MISSING = 28,
	GRBL_ERR_GCODE_UNSUPPORTED_COORD_SYS = 29,
	GRBL_ERR_GCODE_G53_INVALID_MOTION_MODE = 30,
	GRBL_ERR_GCODE_AXIS_WORDS_EXIST = 31,
	GRBL_ERR_GCODE_NO_AXIS_WORDS_IN_PLANE = 32,
	GRBL_ERR_GCODE_INVALID_TARGET = 33,
	GRBL_ERR_GCODE_ARC_RADIUS_ERROR = 34,
	GRBL_ERR_GCODE_NO_OFFSETS_IN_PLANE = 35,
	GRBL_ERR_GCODE_UNUSED_WORDS = 36,
	GRBL_ERR_GCODE_G43_DYNAMIC_AXIS_ERROR = 37,
	GRBL_ERR_GCODE_MAX_VALUE_EXCEEDED = 38,
};

enum grbl_alarm {
	GRBL_ALARM_HARD_LIMIT = 1,
	GRBL_ALARM_SOFT_LIMIT = 2,
	GRBL_ALARM_ABORT_CYCLE = 3,
	GRBL_ALARM_PROBE_FAIL_INITIAL = 4,
	GRBL_ALARM_PROBE_FAIL_CONTACT = 5,
	GRBL_ALARM_HOMING_FAIL_RESET = 6,
	GRBL_ALARM_HOMING_FAIL_DOOR = 7,
	GRBL_ALARM_HOMING_FAIL_PULLOFF = 8,
	GRBL_ALARM_HOMING_FAIL_APPROACH = 9,
};

/* Real-time commands: acted on the moment they arrive, never queued. */
enum {
	GRBL_RT_STATUS = '?',
	GRBL_RT_FEED_HOLD = '!',
	GRBL_RT_CYCLE_START = '~',
	GRBL_RT_RESET = 0x18,
	GRBL_RT_JOG_CANCEL = 0x85,     /* ends a jog: decelerate, flush the jog blocks, Idle */
	GRBL_RT_SPINDLE_STOP = 0x9e,   /* spindle stop override: toggles the spindle, only in Hold */
};

/* $10 status report mask. */
enum {
	GRBL_REPORT_MPOS = 1,    /* MPos (else WPos) */
	GRBL_REPORT_BUFFER = 2,  /* Bf:blocks,bytes */
};

#define GRBL_BANNER_PREFIX "Grbl "
/* LINE_BUFFER_SIZE: a line of at most 79 characters (after GRBL dropped
 * spaces and comments) and its terminator; a longer one is error:11. */
#define GRBL_LINE_BUFFER_SIZE 80

/* GRBL's message for error:N / ALARM:N; a generic text for unknown codes. */
const char *grbl_error_text(int code);
const char *grbl_alarm_text(int code);
/* True for bytes GRBL acts on at arrival: ? ! ~ ^X and everything >= 0x80. */
static inline int grbl_is_realtime(unsigned char c)
{
	return c == GRBL_RT_STATUS || c == GRBL_RT_FEED_HOLD || c == GRBL_RT_CYCLE_START ||
	       c == GRBL_RT_RESET || c >= 0x80;
}

#endif
