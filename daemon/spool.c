/*
 * spool.c — see spool.h.
 */
#include "daemon/spool.h"
#include "common/fileio.h"
#include "common/log.h"
#include "common/macro.h"

#include <dirent.h>
#include <fcntl.h>
#include <limits.h>
#include <string.h>
#include <sys/stat.h>

/* The writer thread for the files rewritten as jobs and the queue change
 * (state.json, queue.json); without one (tools, tests) they are written
 * here and now. */
static durable_t *writer;

void spool_set_writer(durable_t *w)
{
	writer = w;
}

static void on_state_written(void *userdata, int result)
{
	char *path = userdata;
	if (result < 0)
		log_error(result, "%s: cannot save its state: %s; pitmilld goes on, but a restart would find this "
			  "change lost", path, strerror(-result));
	free(path);
}

/* An atomic replace of a file that is rewritten often: by the writer
 * thread when there is one. A failure is logged when it happens. */
static int save_file(const char *path, const char *text)
{
	if (!writer)
		return write_file_atomic(path, text, strlen(text), 0640);
	char *what = strdup(path);
	if (!what)
		return -ENOMEM;
	int r = durable_write_file(writer, path, text, strlen(text), 0640, on_state_written, what);
	if (r < 0)
		free(what);
	return r;
}

int spool_sync_fd(int fd, durable_done_fn done, void *userdata)
{
	if (writer)
		return durable_sync_fd(writer, fd, done, userdata);
	int r = fdatasync(fd) < 0 ? negative_errno() : 0;
	done(userdata, r);
	return 0;
}

static int mkdir_exist_ok(const char *path, mode_t mode)
{
	if (mkdir(path, mode) == 0 || errno == EEXIST)
		return 0;
	return negative_errno();
}

int spool_prepare(const char *spool, char *err, size_t errsz)
{
	char jobs[PATH_MAX];
	if ((size_t)snprintf(jobs, sizeof jobs, "%s/jobs", spool) >= sizeof jobs)
		return -ENAMETOOLONG;
	int r = mkdir_exist_ok(spool, 0750);
	if (r >= 0)
		r = mkdir_exist_ok(jobs, 0750);
	if (r < 0)
		snprintf(err, errsz, "cannot create the spool %s: %s", jobs, strerror(-r));
	return r;
}

/* A POSIX record lock (F_SETLK), not flock(): it belongs to this process
 * alone, so the planner child and the hooks, which fork from the daemon,
 * never hold it after the daemon is gone, and F_GETLK names the holder. */
int spool_lock(const char *spool, int *ret_fd, char *err, size_t errsz)
{
	char path[PATH_MAX];
	if ((size_t)snprintf(path, sizeof path, "%s/lock", spool) >= sizeof path)
		return -ENAMETOOLONG;
	_cleanup_close_ int fd = open(path, O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0640);
	if (fd < 0) {
		int r = negative_errno();
		snprintf(err, errsz, "cannot open %s: %s", path, strerror(-r));
		return r;
	}
	struct flock lock = { .l_type = F_WRLCK, .l_whence = SEEK_SET };
	if (fcntl(fd, F_SETLK, &lock) < 0) {
		int r = negative_errno();
		struct flock holder = { .l_type = F_WRLCK, .l_whence = SEEK_SET };
		if ((r == -EAGAIN || r == -EACCES) && fcntl(fd, F_GETLK, &holder) == 0 && holder.l_type != F_UNLCK)
			snprintf(err, errsz, "the spool %s is in use by another pitmilld (pid %d); stop it first, or give "
				 "this one its own [daemon] spool", spool, (int)holder.l_pid);
		else
			snprintf(err, errsz, "cannot lock %s: %s", path, strerror(-r));
		return r == -EACCES ? -EAGAIN : r;
	}
	*ret_fd = TAKE_FD(fd);
	return 0;
}

int spool_path(const char *spool, unsigned id, const char *name, char *buf, size_t bufsz)
{
	int n = name ? snprintf(buf, bufsz, "%s/jobs/%u/%s", spool, id, name)
		     : snprintf(buf, bufsz, "%s/jobs/%u", spool, id);
	return n < 0 || (size_t)n >= bufsz ? -ENAMETOOLONG : 0;
}

/* The job's file NAME from `obj` (stolen), now or through the writer. */
static int write_json(const char *spool, unsigned id, const char *name, json_t *obj, bool now)
{
	if (!obj)
		return -ENOMEM;
	_cleanup_free_ char *text = json_dumps(obj, JSON_INDENT(2) | JSON_SORT_KEYS);
	json_decref(obj);
	if (!text)
		return -ENOMEM;
	if (now)
		return spool_write(spool, id, name, text, strlen(text));
	char path[PATH_MAX];
	int r = spool_path(spool, id, name, path, sizeof path);
	return r < 0 ? r : save_file(path, text);
}

int spool_write(const char *spool, unsigned id, const char *name, const void *data, size_t len)
{
	char path[PATH_MAX];
	int r = spool_path(spool, id, name, path, sizeof path);
	return r < 0 ? r : write_file_atomic(path, data, len, 0640);
}

int spool_read(const char *spool, unsigned id, const char *name, size_t max, char **ret, size_t *ret_len)
{
	char path[PATH_MAX];
	int r = spool_path(spool, id, name, path, sizeof path);
	return r < 0 ? r : read_file_full(path, max, ret, ret_len);
}

int spool_create_job(const char *spool, const job_t *job, const void *image, size_t image_len)
{
	char dir[PATH_MAX];
	int r = spool_path(spool, job->id, NULL, dir, sizeof dir);
	if (r < 0)
		return r;
	if (mkdir(dir, 0750) < 0)
		return negative_errno();
	/* All of it on disk before the submit is answered: a submit is
	 * acknowledged with its reply, and a directory without state.json is
	 * one that never was. */
	r = spool_write(spool, job->id, SPOOL_IMAGE, image, image_len);
	if (r >= 0)
		r = write_json(spool, job->id, SPOOL_PARAMS, params_to_json(&job->params), true);
	if (r >= 0)
		r = write_json(spool, job->id, SPOOL_STATE, job_state_save_json(job), true);
	if (r >= 0)
		r = fsync_parent_dir(dir);
	if (r < 0)
		spool_remove_job(spool, job->id);
	return r;
}

int spool_save_state(const char *spool, const job_t *job)
{
	return write_json(spool, job->id, SPOOL_STATE, job_state_save_json(job), false);
}

/* Every entry goes, not only the files the spool names: a crash inside an
 * atomic write leaves its temporary file, which would keep rmdir() from
 * removing the directory (and its id from ever being free). */
int spool_remove_job(const char *spool, unsigned id)
{
	char path[PATH_MAX];
	int r = spool_path(spool, id, NULL, path, sizeof path);
	if (r < 0)
		return r;
	/* A state write still queued for the job must not land after (and in
	 * place of) its removal. Removal follows a job's last change by
	 * keep_finished, so this waits in practice never. */
	if (writer && durable_pending(writer))
		durable_sync(writer);
	DIR *d = opendir(path);
	if (d) {
		for (struct dirent *de; (de = readdir(d));)
			if (strcmp(de->d_name, ".") && strcmp(de->d_name, ".."))
				(void)unlinkat(dirfd(d), de->d_name, 0);
		closedir(d);
	}
	if (rmdir(path) < 0)
		return negative_errno();
	return fsync_parent_dir(path);
}

/* state.json is the last file spool_create_job writes before the submit is
 * answered: a directory without one is a submit that never completed (a
 * crash or power loss in the middle), which no client was told of. */
static bool job_was_acknowledged(const char *spool, unsigned id)
{
	char path[PATH_MAX];
	return spool_path(spool, id, SPOOL_STATE, path, sizeof path) < 0 || access(path, F_OK) == 0 || errno != ENOENT;
}

static json_t *read_json(const char *spool, unsigned id, const char *name, char *err, size_t errsz)
{
	_cleanup_free_ char *text = NULL;
	size_t len;
	int r = spool_read(spool, id, name, 1 << 20, &text, &len);
	if (r < 0) {
		snprintf(err, errsz, "%s: %s", name, strerror(-r));
		return NULL;
	}
	json_error_t jerr;
	json_t *obj = json_loadb(text, len, 0, &jerr);
	if (!obj)
		snprintf(err, errsz, "%s: %s", name, jerr.text);
	return obj;
}

static int load_job(const char *spool, unsigned id, job_t *job, char *err, size_t errsz)
{
	json_t *state = read_json(spool, id, SPOOL_STATE, err, errsz);
	if (!state)
		return -EINVAL;
	int r = job_state_from_json(job, state, err, errsz);
	json_decref(state);
	if (r < 0)
		return r;
	if (job->id != id) {
		snprintf(err, errsz, "state.json names job %u", job->id);
		return -EINVAL;
	}
	json_t *params = read_json(spool, id, SPOOL_PARAMS, err, errsz);
	if (!params)
		return -EINVAL;
	params_defaults(&job->params);
	r = params_from_json(&job->params, params, err, errsz);
	json_decref(params);
	return r;
}

int spool_load_jobs(const char *spool, job_t ***ret, size_t *ret_n, unsigned *ret_highest_id)
{
	*ret_highest_id = 0;
	char path[PATH_MAX];
	if ((size_t)snprintf(path, sizeof path, "%s/jobs", spool) >= sizeof path)
		return -ENAMETOOLONG;
	DIR *d = opendir(path);
	if (!d)
		return negative_errno();
	job_t **jobs = NULL;
	size_t n = 0;
	int r = 0;
	for (struct dirent *de; (de = readdir(d));) {
		char *end;
		unsigned long id = strtoul(de->d_name, &end, 10);
		if (de->d_name[0] < '1' || de->d_name[0] > '9' || *end || id > UINT32_MAX)
			continue;
		/* The id is taken even if the job cannot be loaded: a new job must
		 * never be given a directory that exists. */
		*ret_highest_id = MAX(*ret_highest_id, (unsigned)id);
		if (!job_was_acknowledged(spool, (unsigned)id)) {
			log_notice("spool: removing job %lu's directory: its submit never completed (no state.json), "
				   "so no client was told of it", id);
			int k = spool_remove_job(spool, (unsigned)id);
			if (k < 0)
				log_warning(k, "spool: cannot remove job %lu's directory: %s", id, strerror(-k));
			continue;
		}
		job_t *job = calloc(1, sizeof *job);
		job_t **grown = job ? realloc(jobs, (n + 1) * sizeof *jobs) : NULL;
		if (!grown) {
			free(job);
			r = -ENOMEM;
			break;
		}
		jobs = grown;
		char err[256];
		if (load_job(spool, (unsigned)id, job, err, sizeof err) < 0) {
			log_warning(0, "spool: skipping job %lu: %s", id, err);
			free(job);
			continue;
		}
		jobs[n++] = job;
	}
	closedir(d);
	if (r < 0) {
		for (size_t i = 0; i < n; i++)
			free(jobs[i]);
		free(jobs);
		return r;
	}
	*ret = jobs;
	*ret_n = n;
	return 0;
}

int spool_save_queue(const char *spool, const unsigned *ids, size_t n, bool paused, const char *pause_reason,
		     unsigned plate_used_by)
{
	json_t *order = json_array();
	for (size_t i = 0; order && i < n; i++)
		json_array_append_new(order, json_integer(ids[i]));
	json_t *q = json_pack("{s:o,s:b,s:s,s:I}", "order", order, "paused", paused, "pause_reason", pause_reason,
			      "plate_used_by", (json_int_t)plate_used_by);
	if (!q)
		return -ENOMEM;
	_cleanup_free_ char *text = json_dumps(q, JSON_INDENT(2));
	json_decref(q);
	if (!text)
		return -ENOMEM;
	char path[PATH_MAX];
	if ((size_t)snprintf(path, sizeof path, "%s/queue.json", spool) >= sizeof path)
		return -ENAMETOOLONG;
	return save_file(path, text);
}

int spool_load_queue(const char *spool, unsigned **ids, size_t *n, bool *paused, char *reason, size_t reasonsz,
		     unsigned *plate_used_by)
{
	char path[PATH_MAX];
	if ((size_t)snprintf(path, sizeof path, "%s/queue.json", spool) >= sizeof path)
		return -ENAMETOOLONG;
	*ids = NULL;
	*n = 0;
	*paused = false;
	reason[0] = 0;
	*plate_used_by = 0;
	_cleanup_free_ char *text = NULL;
	size_t len;
	int r = read_file_full(path, 16 << 20, &text, &len);
	if (r == -ENOENT)
		return 0;
	if (r < 0)
		return r;
	json_t *q = json_loadb(text, len, 0, NULL);
	json_t *order = json_object_get(q, "order");
	if (!json_is_array(order)) {
		json_decref(q);
		return -EINVAL;
	}
	*paused = json_is_true(json_object_get(q, "paused"));
	const char *why = json_string_value(json_object_get(q, "pause_reason"));
	snprintf(reason, reasonsz, "%s", why ? why : "");
	json_int_t plate = json_integer_value(json_object_get(q, "plate_used_by"));
	*plate_used_by = plate > 0 && plate <= UINT32_MAX ? (unsigned)plate : 0;
	unsigned *list = calloc(json_array_size(order) + 1, sizeof *list);
	if (!list) {
		json_decref(q);
		return -ENOMEM;
	}
	size_t k = 0;
	for (size_t i = 0; i < json_array_size(order); i++) {
		json_int_t v = json_integer_value(json_array_get(order, i));
		if (v > 0 && v <= UINT32_MAX)
			list[k++] = (unsigned)v;
	}
	json_decref(q);
	*ids = list;
	*n = k;
	return 0;
}

size_t spool_journaled_pits(const char *spool, unsigned id)
{
	_cleanup_free_ char *text = NULL;
	size_t len, n = 0;
	if (spool_read(spool, id, SPOOL_PITLOG, 256u << 20, &text, &len) < 0)
		return 0;
	for (size_t i = 0; i < len; i++)
		n += text[i] == '\n';
	return n;
}
