/*
 * spool.h — the daemon's durable state: one directory per job under
 * SPOOL/jobs/ID/, and SPOOL/queue.json for the order of the queue.
 *
 *   image         the source image, exactly as submitted
 *   params.json   the plan parameters (written once)
 *   state.json    the job's state (rewritten on every change)
 *   plan.json     PLAN.json of the ordered plan
 *   program.nc    the G-code streamed to the mill
 *   pitmap.json   pit index -> the program line that completes it
 *   preview.png   what the plate will look like
 *   pitmap.png    the pits shaded by depth
 *   metrics.json  planner and toolpath figures
 *   pits.log      one line per pit confirmed as drilled (the journal)
 *
 * Every file is written with write_file_atomic (temp, fsync, rename, fsync
 * the directory), so a power cut leaves either the old or the new file.
 * The files rewritten as jobs and the queue change — state.json and
 * queue.json — go through the daemon's writer thread (durable.h) once it is
 * set, so the loop never waits for the disk; what must be on disk before a
 * reply (a new job's files) is written at once, and a reply that
 * acknowledges a change waits for a barrier (server.c).
 * The daemon only ever opens paths it built itself from a job id and one of
 * these names; no path from a client reaches this module.
 */
#ifndef PITMILL_DAEMON_SPOOL_H
#define PITMILL_DAEMON_SPOOL_H

#include "daemon/durable.h"
#include "daemon/job.h"

#include <stddef.h>

#define SPOOL_IMAGE "image"
#define SPOOL_PARAMS "params.json"
#define SPOOL_STATE "state.json"
#define SPOOL_PLAN "plan.json"
#define SPOOL_PROGRAM "program.nc"
#define SPOOL_PITMAP "pitmap.json"
#define SPOOL_PREVIEW "preview.png"
#define SPOOL_PITMAP_PNG "pitmap.png"
#define SPOOL_METRICS "metrics.json"
#define SPOOL_PITLOG "pits.log"

/* state.json and queue.json through this writer from now on (NULL: at once). */
void spool_set_writer(durable_t *w);
/* fdatasync of a spool file the loop appends to (the journal): queued to
 * the writer with `done` to follow, or done now (and `done` called) without one. */
int spool_sync_fd(int fd, durable_done_fn done, void *userdata);
/* Creates SPOOL and SPOOL/jobs if missing. */
int spool_prepare(const char *spool, char *err, size_t errsz);
/* One daemon per spool: locks SPOOL/lock for as long as *ret_fd stays open;
 * -EAGAIN (and err naming the holder's pid) if another process has it. */
int spool_lock(const char *spool, int *ret_fd, char *err, size_t errsz);
/* SPOOL/jobs/ID[/NAME] into buf (NAME may be NULL). */
int spool_path(const char *spool, unsigned id, const char *name, char *buf, size_t bufsz);
/* Creates the job's directory with its image, params.json and state.json. */
int spool_create_job(const char *spool, const job_t *job, const void *image, size_t image_len);
/* Queues the job's state.json (at once without a writer); a failure of the
 * queued write is logged when it happens. */
int spool_save_state(const char *spool, const job_t *job);
int spool_write(const char *spool, unsigned id, const char *name, const void *data, size_t len);
int spool_read(const char *spool, unsigned id, const char *name, size_t max, char **ret, size_t *ret_len);
/* The pits confirmed in the job's journal (pits.log): the first pit a
 * stopped job has not drilled for certain. 0 without a journal. */
size_t spool_journaled_pits(const char *spool, unsigned id);
/* Removes the job's directory and everything in it. */
int spool_remove_job(const char *spool, unsigned id);

/* Loads every job (unordered). Jobs whose files are unreadable are skipped
 * with a warning, never fatal: one bad directory must not stop the daemon;
 * a directory of a submit that never completed is removed. The highest id
 * of any job directory, loadable or not, goes to *ret_highest_id. */
int spool_load_jobs(const char *spool, job_t ***ret, size_t *ret_n, unsigned *ret_highest_id);

/* queue.json: {"order":[ids...],"paused":bool,"pause_reason":"...","plate_used_by":id}; plate_used_by
 * is the job that cut the plate on the machine, 0 while a fresh one is loaded. */
int spool_save_queue(const char *spool, const unsigned *ids, size_t n, bool paused, const char *pause_reason,
		     unsigned plate_used_by);
int spool_load_queue(const char *spool, unsigned **ids, size_t *n, bool *paused, char *reason, size_t reasonsz,
		     unsigned *plate_used_by);

#endif
