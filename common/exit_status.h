/*
 * exit_status.h — what every pitmill program's exit status means
 * (docs/man/pitmill.1, "EXIT STATUS").
 *
 * `pitmill` runs the planner commands by executing `pitmill-planner`, so an
 * exit status travels through unchanged from whichever program produced it:
 * both must speak the same numbers, and this is the one place they are
 * defined.
 */
#ifndef PITMILL_COMMON_EXIT_STATUS_H
#define PITMILL_COMMON_EXIT_STATUS_H

enum {
	EXIT_OK = 0,          /* done */
	EXIT_FAILED = 1,      /* the operation failed (message on stderr) */
	EXIT_USAGE = 2,       /* bad command line */
	EXIT_NO_DAEMON = 3,   /* cannot reach pitmilld */
	EXIT_DENIED = 4,      /* pitmilld refused: not permitted */
	EXIT_JOB_FAILED = 5,  /* with --wait / watch ID: the job failed */
	EXIT_INTERRUPTED = 6, /* stopped by the user (Ctrl-C), machine left safe */
	EXIT_JOB_STOPPED = 7, /* with --wait / watch ID: the job stopped on a fault; it waits for `resume` */
	EXIT_JOB_CANCELLED = 8, /* with --wait / watch ID: the job was cancelled */
	EXIT_JOB_WAITING = 9, /* with --wait / watch ID: the job waits for a person (approval, no machine) */
};

#endif
