/*
 * mill_driver.h — what a mill driver implements, and the shared part of
 * every mill_t. Private to drivers/: callers only see drivers/mill.h.
 *
 * drivers/mill.c owns the public functions. It finds the driver named by
 * cfg->driver in its table of `struct mill_ops`, allocates a mill_t, and
 * forwards every call through the ops. A driver keeps its own state behind
 * `priv` and reports through mill_emit(), which fills in the status and
 * progress every event carries. A driver is one ops table and one line in
 * drivers/mill.c (grbl.c, file.c, linuxcnc.c).
 */
#ifndef PITMILL_DRIVERS_MILL_DRIVER_H
#define PITMILL_DRIVERS_MILL_DRIVER_H

#include "drivers/mill.h"

struct mill_ops {
	const char *name;
	int (*open)(mill_t *m);
	void (*close)(mill_t *m);
	int (*fd)(const mill_t *m);
	short (*poll_events)(const mill_t *m);
	uint64_t (*next_deadline)(const mill_t *m);
	int (*dispatch)(mill_t *m, uint64_t now_usec);
	int (*start)(mill_t *m, const char *const *lines, size_t n_lines);
	int (*hold)(mill_t *m);
	int (*resume)(mill_t *m);
	int (*cancel)(mill_t *m);
	int (*command)(mill_t *m, const char *line, mill_request_t request);
	int (*jog)(mill_t *m, const double target[3], unsigned axes_mask, bool relative, double feed_mm_min);
	int (*jog_cancel)(mill_t *m);
	int (*probe)(mill_t *m, double max_travel_mm, double feed_mm_min, double retract_mm);
	int (*set_work_zero)(mill_t *m, unsigned axes_mask, const double value[3]);
	int (*spindle_stop)(mill_t *m);
};

struct mill {
	const struct mill_ops *ops;
	mill_config_t cfg;        /* cfg.device points at `device` */
	char *device;
	mill_event_fn on_event;
	void *userdata;
	mill_status_t status;
	mill_info_t info;
	size_t lines_executed;
	void *priv;
};

extern const struct mill_ops mill_grbl_ops;
extern const struct mill_ops mill_file_ops;
extern const struct mill_ops mill_linuxcnc_ops;

/* Reports one event with the current status and progress. */
void mill_emit(mill_t *m, mill_event_kind_t kind, size_t line, int code, const char *text);
/* Reports `ev` (its request, probe point, code and text set by the caller)
 * with the current status and progress filled in. */
void mill_emit_event(mill_t *m, mill_event_t *ev);
/* Moves the executed-lines counter forward (never back) and reports PROGRESS. */
void mill_set_executed(mill_t *m, size_t executed);

uint64_t mill_now_usec(void);

#endif
