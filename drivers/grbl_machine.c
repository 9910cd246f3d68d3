/*
 * grbl_machine.c — machine control outside a program.
 *
 * A single command (mill_command, `$H`, `$X`) is queued like a line, ahead
 * of any program line, and answered by COMMAND_DONE when GRBL answers it:
 * code 0 for `ok`, else GRBL's error with its text. A G10 that sets an
 * offset has `$#` read again after its `ok`, so mill_info_t follows it.
 */
#include "drivers/grbl_internal.h"

int grbl_command(mill_t *m, const char *line)
{
	grbl_t *g = grbl_connected(m);
	if (!g)
		return -ENOTCONN;
	char buf[LINE_MAX_BYTES];
	size_t n = gcode_compact(line, buf, sizeof buf);
	if (n == 0)
		return -EINVAL;
	if (n > grbl_line_chars_max(m))
		return -EMSGSIZE;
	int r = grbl_queue_command(m, buf, ORIGIN_USER);
	if (r < 0)
		return r;
	grbl_fill_window(m);
	return 0;
}

/* GRBL answered a single command: COMMAND_DONE with its code, and what the
 * command changed follows (a setting into mill_info_t, an offset by `$#`). */
void grbl_command_answered(mill_t *m, const struct sent *line, int code)
{
	char text[256];
	if (code == 0 && line->setting[0])
		grbl_setting_acknowledged(m, line->setting);
	if (code == 0 && line->sets_offset)
		grbl_queue_command(m, "$#", ORIGIN_OFFSETS);  /* mill_info_t follows the new offset */
	if (code) {
		snprintf(text, sizeof text, "command rejected: error:%d: %s", code, grbl_error_text(code));
		mill_emit(m, MILL_EVENT_LINE_ERROR, SIZE_MAX, code, text);
	}
	mill_emit(m, MILL_EVENT_COMMAND_DONE, SIZE_MAX, code, code ? text : "ok");
}
