/*
 * progress.h — one line of progress on a terminal, redrawn in place:
 *
 *   job 7 running  [##########----------]  1204/2400 pits  3.1 pits/s  ETA 6:25
 *
 * Drawn only when stderr is a terminal; scripts get nothing (or --json).
 */
#ifndef PITMILL_CLIENT_PROGRESS_H
#define PITMILL_CLIENT_PROGRESS_H

#include <jansson.h>
#include <stdbool.h>

typedef struct progress_bar {
	bool enabled;
	bool drawn;
} progress_bar_t;

void progress_init(progress_bar_t *p);
/* Draws from a job's state and its "progress" object (see docs/protocol.md). */
void progress_draw(progress_bar_t *p, unsigned job, const char *state, const json_t *progress);
/* Ends the line so later output starts on a fresh one. */
void progress_finish(progress_bar_t *p);
/* "1:02:03" / "6:25" */
void format_duration(double seconds, char *buf, size_t bufsz);

#endif
