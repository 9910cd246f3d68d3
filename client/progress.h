/*
 * progress.h — one line of progress on a terminal, redrawn in place:
 *
 *   job 7 running  [##########----------]  1204/2400 pits  3.1 pits/s  ETA 6:25
 *
 * Drawn only when stderr is a terminal. Without one (a script, a log of a
 * night's run) a timestamped line goes to stdout instead, at every state
 * change and every 5% of the job's pits, with the ETA:
 *
 *   2026-12-20 02:14:07  job 7 running  1204/2400 pits (50%)  3.1 pits/s  ETA 6:25
 */
#ifndef PITMILL_CLIENT_PROGRESS_H
#define PITMILL_CLIENT_PROGRESS_H

#include <jansson.h>
#include <stdbool.h>

typedef struct progress_bar {
	bool enabled;           /* a bar on the terminal */
	bool lines;             /* timestamped lines on stdout */
	bool drawn;
	char last_state[32];    /* lines: the state and 5% step last printed */
	int last_step;
} progress_bar_t;

/* `lines`: print timestamped lines when stderr is no terminal. */
void progress_init(progress_bar_t *p, bool lines);
/* Draws from a job's state and its "progress" object (see docs/protocol.md). */
void progress_draw(progress_bar_t *p, unsigned job, const char *state, const json_t *progress);
/* Ends the line so later output starts on a fresh one. */
void progress_finish(progress_bar_t *p);
/* "1:02:03" / "6:25" */
void format_duration(double seconds, char *buf, size_t bufsz);

#endif
