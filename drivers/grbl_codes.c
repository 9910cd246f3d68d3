/*
 * grbl_codes.c — GRBL 1.1's error and alarm tables (doc/csv/error_codes_en_US.csv
 * and alarm_codes_en_US.csv in GRBL's sources), so a person reading pitmill's
 * journal sees what went wrong rather than a number.
 */
#include "drivers/grbl.h"

#include "common/macro.h"

static const char *const error_texts[] = {
	[GRBL_ERR_EXPECTED_COMMAND_LETTER] = "G-code words consist of a letter and a value. Letter was not found.",
	[GRBL_ERR_BAD_NUMBER_FORMAT] = "Numeric value format is not valid or missing an expected value.",
	[GRBL_ERR_INVALID_STATEMENT] = "Grbl '$' system command was not recognized or supported.",
	[GRBL_ERR_NEGATIVE_VALUE] = "Negative value received for an expected positive value.",
	[GRBL_ERR_SETTING_DISABLED] = "Homing cycle is not enabled via settings.",
	[GRBL_ERR_SETTING_STEP_PULSE_MIN] = "Minimum step pulse time must be greater than 3usec.",
	[GRBL_ERR_SETTING_READ_FAIL] = "EEPROM read failed. Reset and restored to default values.",
	[GRBL_ERR_IDLE_ERROR] = "Grbl '$' command cannot be used unless Grbl is IDLE. Ensures smooth operation during a job.",
	[GRBL_ERR_SYSTEM_GC_LOCK] = "G-code locked out during alarm or jog state.",
	[GRBL_ERR_SOFT_LIMIT_ERROR] = "Soft limits cannot be enabled without homing also enabled.",
	[GRBL_ERR_OVERFLOW] = "Max characters per line exceeded. Line was not processed and executed.",
	[GRBL_ERR_MAX_STEP_RATE_EXCEEDED] = "Grbl '$' setting value exceeds the maximum step rate supported.",
	[GRBL_ERR_CHECK_DOOR] = "Safety door detected as opened and door state initiated.",
	[GRBL_ERR_LINE_LENGTH_EXCEEDED] = "Build info or startup line exceeded EEPROM line length limit.",
	[GRBL_ERR_TRAVEL_EXCEEDED] = "Jog target exceeds machine travel. Command ignored.",
	[GRBL_ERR_INVALID_JOG_COMMAND] = "Jog command with no '=' or contains prohibited g-code.",
	[GRBL_ERR_SETTING_DISABLED_LASER] = "Laser mode requires PWM output.",
	[GRBL_ERR_GCODE_UNSUPPORTED_COMMAND] = "Unsupported or invalid g-code command found in block.",
	[GRBL_ERR_GCODE_MODAL_GROUP_VIOLATION] = "More than one g-code command from same modal group found in block.",
	[GRBL_ERR_GCODE_UNDEFINED_FEED_RATE] = "Feed rate has not yet been set or is undefined.",
	[GRBL_ERR_GCODE_COMMAND_VALUE_NOT_INTEGER] = "G-code command in block requires an integer value.",
	[GRBL_ERR_GCODE_AXIS_COMMAND_CONFLICT] = "Two G-code commands that both require the use of the XYZ axis words were detected in the block.",
	[GRBL_ERR_GCODE_WORD_REPEATED] = "A G-code word was repeated in the block.",
	[GRBL_ERR_GCODE_NO_AXIS_WORDS] = "A G-code command implicitly or explicitly requires XYZ axis words in the block, but none were detected.",
	[GRBL_ERR_GCODE_INVALID_LINE_NUMBER] = "N line number value is not within the valid range of 1 - 9,999,999.",
	[GRBL_ERR_GCODE_VALUE_WORD_MISSING] = "A G-code command was sent, but is missing some required P or L value words in the line.",
	[GRBL_ERR_GCODE_UNSUPPORTED_COORD_SYS] = "Grbl supports six work coordinate systems G54-G59. G59.1, G59.2, and G59.3 are not supported.",
	[GRBL_ERR_GCODE_G53_INVALID_MOTION_MODE] = "The G53 G-code command requires either a G0 seek or G1 feed motion mode to be active. A different motion was active.",
	[GRBL_ERR_GCODE_AXIS_WORDS_EXIST] = "There are unused axis words in the block and G80 motion mode cancel is active.",
	[GRBL_ERR_GCODE_NO_AXIS_WORDS_IN_PLANE] = "A G2 or G3 arc was commanded but there are no XYZ axis words in the selected plane to trace the arc.",
	[GRBL_ERR_GCODE_INVALID_TARGET] = "The motion command has an invalid target. G2, G3, and G38.2 generates this error, if the arc is impossible to generate or if the probe target is the current position.",
	[GRBL_ERR_GCODE_ARC_RADIUS_ERROR] = "A G2 or G3 arc, traced with the radius definition, had a mathematical error when computing the arc geometry.",
	[GRBL_ERR_GCODE_NO_OFFSETS_IN_PLANE] = "A G2 or G3 arc, traced with the offset definition, is missing the IJK offset word in the selected plane to trace the arc.",
	[GRBL_ERR_GCODE_UNUSED_WORDS] = "There are unused, leftover G-code words that aren't used by any command in the block.",
	[GRBL_ERR_GCODE_G43_DYNAMIC_AXIS_ERROR] = "The G43.1 dynamic tool length offset command cannot apply an offset to an axis other than its configured axis.",
	[GRBL_ERR_GCODE_MAX_VALUE_EXCEEDED] = "Tool number greater than max supported value.",
};

static const char *const alarm_texts[] = {
	[GRBL_ALARM_HARD_LIMIT] = "Hard limit triggered. Machine position is likely lost due to sudden and immediate halt. Re-homing is highly recommended.",
	[GRBL_ALARM_SOFT_LIMIT] = "G-code motion target exceeds machine travel. Machine position safely retained. Alarm may be unlocked.",
	[GRBL_ALARM_ABORT_CYCLE] = "Reset while in motion. Grbl cannot guarantee position. Lost steps are likely. Re-homing is highly recommended.",
	[GRBL_ALARM_PROBE_FAIL_INITIAL] = "Probe fail. The probe is not in the expected initial state before starting probe cycle.",
	[GRBL_ALARM_PROBE_FAIL_CONTACT] = "Probe fail. Probe did not contact the workpiece within the programmed travel.",
	[GRBL_ALARM_HOMING_FAIL_RESET] = "Homing fail. Reset during active homing cycle.",
	[GRBL_ALARM_HOMING_FAIL_DOOR] = "Homing fail. Safety door was opened during active homing cycle.",
	[GRBL_ALARM_HOMING_FAIL_PULLOFF] = "Homing fail. Cycle failed to clear limit switch when pulling off. Try increasing pull-off setting or check wiring.",
	[GRBL_ALARM_HOMING_FAIL_APPROACH] = "Homing fail. Could not find limit switch within search distance.",
};

const char *grbl_error_text(int code)
{
	if (code > 0 && (unsigned)code < ARRAY_SIZE(error_texts) && error_texts[code])
		return error_texts[code];
	return "Unknown error code (not in GRBL 1.1's table).";
}

const char *grbl_alarm_text(int code)
{
	if (code > 0 && (unsigned)code < ARRAY_SIZE(alarm_texts) && alarm_texts[code])
		return alarm_texts[code];
	return "Unknown alarm code (not in GRBL 1.1's table).";
}
