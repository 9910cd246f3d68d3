/*
 * commands.c — the handlers behind every protocol command.
 *
 * A handler reads its arguments with the typed getters of
 * protocol/message.h, acts on the daemon, and either fills `reply` (sent as
 * {"ok":true,...}) or returns a negative errno with an error code and a
 * message. Arguments a handler does not know are refused, so a typo in a
 * client never silently means a default.
 */
#include "daemon/commands.h"
#include "daemon/commands_machine.h"
#include "daemon/session.h"
#include "daemon/spool.h"
#include "common/log.h"
#include "common/macro.h"
#include "protocol/base64.h"

#include <inttypes.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

enum role { ROLE_ANYONE, ROLE_SUBMIT, ROLE_OPERATE };

typedef struct command_ctx {
	daemon_t *d;
	client_t *c;
	const json_t *args;       /* the request object */
	json_t *reply;            /* members of the success reply */
	const char *code;         /* error code on failure */
	char err[1024];
} command_ctx_t;

typedef int (*command_fn)(command_ctx_t *ctx);

static int fail(command_ctx_t *ctx, const char *code, const char *fmt, ...) _printf_(3, 4);
static int fail(command_ctx_t *ctx, const char *code, const char *fmt, ...)
{
	/* Through a copy: callers often pass ctx->err itself as the argument. */
	char msg[sizeof ctx->err];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	ctx->code = code;
	memcpy(ctx->err, msg, sizeof msg);
	return -EINVAL;
}

/* A typed getter's refusal (protocol/message.h): bad_request for a missing
 * member or a wrong JSON type, invalid_argument for a value out of range. */
static int arg_fail(command_ctx_t *ctx, int r)
{
	return fail(ctx, proto_error_code(r), "%s", ctx->err);
}

/* Every member must be one the command knows. */
static int only_members(command_ctx_t *ctx, const char *const *known)
{
	const char *key;
	json_t *v;
	json_object_foreach((json_t *)ctx->args, key, v) {
		if (!strcmp(key, "id") || !strcmp(key, "cmd"))
			continue;
		bool ok = false;
		for (const char *const *k = known; *k && !ok; k++)
			ok = !strcmp(key, *k);
		if (!ok)
			return fail(ctx, PROTO_E_BAD_REQUEST, "unknown member \"%s\" for this command", key);
	}
	return 0;
}

/* The job named by the "job" member. Ids are 1..UINT32_MAX: a value
 * outside that is invalid_argument; 0, which no job ever has, and an id
 * not in the queue (any more) are no_such_job. */
static int get_job(command_ctx_t *ctx, bool required, job_t **ret)
{
	int64_t id;
	*ret = NULL;
	int r = proto_get_int(ctx->args, "job", required, INT64_MIN, INT64_MAX, &id, ctx->err, sizeof ctx->err);
	if (r < 0)
		return arg_fail(ctx, r);
	if (r > 0)
		return 0;
	if (id < 0 || id > UINT32_MAX)
		return fail(ctx, PROTO_E_INVALID, "\"job\" is %" PRId64 "; job ids are 1..%u", id, UINT32_MAX);
	*ret = queue_find(&ctx->d->queue, (unsigned)id);
	if (!*ret)
		return fail(ctx, PROTO_E_NO_SUCH_JOB, "there is no job %" PRId64 "%s", id,
			    id == 0 ? "; job ids start at 1" : "");
	return 0;
}

/* The members check and the "job" member, the start of most commands. */
static int job_args(command_ctx_t *ctx, const char *const *known, bool required, job_t **ret)
{
	int r = only_members(ctx, known);
	return r < 0 ? r : get_job(ctx, required, ret);
}

static int job_or_machine_job(command_ctx_t *ctx, const char *const *known, job_t **ret)
{
	int r = job_args(ctx, known, false, ret);
	if (r < 0)
		return r;
	if (!*ret)
		*ret = queue_on_machine(&ctx->d->queue);
	if (!*ret)
		return fail(ctx, PROTO_E_BAD_STATE, "no job is on the machine");
	return 0;
}

static int read_passed_image(command_ctx_t *ctx, char **data, size_t *len)
{
	_cleanup_close_ int fd = client_take_fd(ctx->c);
	if (fd < 0)
		return fail(ctx, PROTO_E_BAD_REQUEST,
			    "\"image_fd\" is true but no file descriptor came with the request (SCM_RIGHTS)");
	struct stat st;
	if (fstat(fd, &st) < 0 || !S_ISREG(st.st_mode))
		return fail(ctx, PROTO_E_INVALID,
			    "the passed descriptor is not a regular file; pass an open image file or a memfd");
	if ((uint64_t)st.st_size > ctx->d->cfg.max_image)
		return fail(ctx, PROTO_E_INVALID, "the image is %lld bytes; the limit is %" PRIu64 " (max_image)",
			    (long long)st.st_size, ctx->d->cfg.max_image);
	/* From offset 0 whatever the sender's file position, never past max_image. */
	_cleanup_free_ char *buf = malloc((size_t)st.st_size + 1);
	if (!buf)
		return fail(ctx, PROTO_E_INTERNAL, "out of memory");
	size_t got = 0;
	while (got < (size_t)st.st_size) {
		ssize_t n = pread(fd, buf + got, (size_t)st.st_size - got, (off_t)got);
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0)
			return fail(ctx, PROTO_E_INVALID, "cannot read the passed image: %s", strerror(errno));
		if (n == 0)
			break;
		got += (size_t)n;
	}
	*data = TAKE_PTR(buf);
	*len = got;
	return 0;
}

static int read_inline_image(command_ctx_t *ctx, const char *text, char **data, size_t *len)
{
	size_t bad_at;
	void *bytes;
	int r = base64_decode(text, strlen(text), &bytes, len, &bad_at);
	if (r == -ENOMEM)
		return fail(ctx, PROTO_E_INTERNAL, "out of memory");
	if (r < 0)
		return fail(ctx, PROTO_E_INVALID, "\"image_base64\" is not valid base64 (at character %zu)", bad_at);
	if (*len > ctx->d->cfg.max_image) {
		free(bytes);
		return fail(ctx, PROTO_E_INVALID, "the image is %zu bytes; the limit is %" PRIu64 " (max_image)", *len,
			    ctx->d->cfg.max_image);
	}
	*data = bytes;
	return 0;
}

static uint64_t now_realtime(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (uint64_t)ts.tv_sec * 1000000 + (uint64_t)ts.tv_nsec / 1000;
}

static int cmd_submit(command_ctx_t *ctx)
{
	static const char *const known[] = { "name", "image_fd", "image_base64", "material", "size", "pits",
					     "lambda", "method", "seed", "options", NULL };
	daemon_t *d = ctx->d;
	int r = only_members(ctx, known);
	if (r < 0)
		return r;
	const char *name = "", *inline_image = NULL;
	bool use_fd = false;
	if ((r = proto_get_string(ctx->args, "name", false, &name, ctx->err, sizeof ctx->err)) < 0 ||
	    (r = proto_get_bool(ctx->args, "image_fd", false, &use_fd, ctx->err, sizeof ctx->err)) < 0 ||
	    (r = proto_get_string(ctx->args, "image_base64", false, &inline_image, ctx->err, sizeof ctx->err)) < 0)
		return arg_fail(ctx, r);
	if (strlen(name) >= sizeof ((job_t *)0)->name)
		return fail(ctx, PROTO_E_INVALID, "\"name\" is longer than %zu bytes", sizeof ((job_t *)0)->name - 1);
	if (use_fd == (inline_image != NULL))
		return fail(ctx, PROTO_E_BAD_REQUEST,
			    "give the image either as a passed descriptor (\"image_fd\":true) or inline (\"image_base64\"), exactly one");
	size_t n_fds = client_line_fds(ctx->c);
	if (n_fds > (use_fd ? 1u : 0u))
		return fail(ctx, PROTO_E_BAD_REQUEST, "%zu file descriptors came with the submit; pass %s", n_fds,
			    use_fd ? "exactly one, the image" : "none with \"image_base64\"");
	_cleanup_free_ job_t *job = calloc(1, sizeof *job);
	if (!job)
		return fail(ctx, PROTO_E_INTERNAL, "out of memory");
	job->params = d->cfg.job;
	if ((r = params_from_json(&job->params, ctx->args, ctx->err, sizeof ctx->err)) < 0)
		return arg_fail(ctx, r);
	if ((r = params_check_material(job->params.material, ctx->err, sizeof ctx->err)) < 0)
		return fail(ctx, PROTO_E_INVALID, "%s", ctx->err);
	if (queue_count_unfinished(&d->queue) >= d->cfg.max_queued)
		return fail(ctx, PROTO_E_BUSY, "%" PRIu64 " jobs are waiting already (max_queued)", d->cfg.max_queued);

	_cleanup_free_ char *image = NULL;
	size_t image_len = 0;
	r = use_fd ? read_passed_image(ctx, &image, &image_len) : read_inline_image(ctx, inline_image, &image, &image_len);
	if (r < 0)
		return r;
	if (image_len == 0)
		return fail(ctx, PROTO_E_INVALID, "the image is empty");

	snprintf(job->name, sizeof job->name, "%s", name);
	job->owner = ctx->c->uid;
	job->state = JOB_QUEUED;
	job->created_usec = job->updated_usec = now_realtime();
	/* An id whose directory exists (put there by hand, or by a crash the
	 * restart could not clean up) is skipped, never reused. */
	for (unsigned tries = 0;; tries++) {
		job->id = d->queue.next_id;
		r = spool_create_job(d->cfg.spool_dir, job, image, image_len);
		if (r != -EEXIST || tries == 1000)
			break;
		log_warning(r, "spool: job %u's directory exists already; skipping that id", job->id);
		d->queue.next_id++;
	}
	if (r < 0)
		return fail(ctx, PROTO_E_INTERNAL, "cannot write the job to the spool: %s; ask the operator to make room "
			    "there, then submit again", strerror(-r));
	if (queue_append(&d->queue, job) < 0) {
		spool_remove_job(d->cfg.spool_dir, job->id);
		return fail(ctx, PROTO_E_INTERNAL, "out of memory");
	}
	job_t *added = TAKE_PTR(job);
	log_notice("job %u: submitted by uid %u (%zu bytes, %s)", added->id, (unsigned)added->owner, image_len,
		   use_fd ? "passed descriptor" : "inline");
	daemon_save_queue(d);
	json_object_set_new(ctx->reply, "job", json_integer(added->id));
	daemon_emit(d, "job", json_pack("{s:o}", "job", job_to_json(added)));
	daemon_schedule(d);
	return 0;
}

static json_t *job_summary(daemon_t *d, const job_t *job)
{
	json_t *o = job_to_json(job);
	if (o) {
		json_object_set_new(o, "position", json_integer((json_int_t)queue_position(&d->queue, job)));
		json_object_set_new(o, "progress", daemon_job_progress(d, job));
	}
	return o;
}

static int cmd_jobs(command_ctx_t *ctx)
{
	static const char *const known[] = { NULL };
	int r = only_members(ctx, known);
	if (r < 0)
		return r;
	json_t *list = json_array();
	for (size_t i = 0; i < ctx->d->queue.n; i++)
		json_array_append_new(list, job_summary(ctx->d, ctx->d->queue.jobs[i]));
	json_object_set_new(ctx->reply, "jobs", list);
	return 0;
}

static int cmd_job(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", NULL };
	job_t *job;
	int r = job_args(ctx, known, true, &job);
	if (r < 0)
		return r;
	json_t *o = job_summary(ctx->d, job);
	_cleanup_free_ char *metrics = NULL;
	size_t len;
	if (spool_read(ctx->d->cfg.spool_dir, job->id, SPOOL_METRICS, 1 << 20, &metrics, &len) == 0)
		json_object_set_new(o, "metrics", json_loadb(metrics, len, 0, NULL));
	json_object_set_new(ctx->reply, "job", o);
	return 0;
}

/* The client states the protocol it speaks; the reply is the daemon's hello
 * again. A minor version above the daemon's is fine (minor versions only
 * add); another major version is refused, before the client relies on it. */
static int cmd_hello(command_ctx_t *ctx)
{
	static const char *const known[] = { "version", NULL };
	int r = only_members(ctx, known);
	if (r < 0)
		return r;
	json_t *v = json_object_get(ctx->args, "version");
	if (!v)
		return fail(ctx, PROTO_E_BAD_REQUEST, "missing \"version\": the [major, minor] the client speaks, e.g. [%d,%d]",
			    PROTOCOL_VERSION_MAJOR, PROTOCOL_VERSION_MINOR);
	if (!json_is_array(v) || json_array_size(v) != 2 || !json_is_integer(json_array_get(v, 0)) ||
	    !json_is_integer(json_array_get(v, 1)))
		return fail(ctx, PROTO_E_BAD_REQUEST, "\"version\" must be an array of two integers [major, minor], e.g. [%d,%d]",
			    PROTOCOL_VERSION_MAJOR, PROTOCOL_VERSION_MINOR);
	json_int_t major = json_integer_value(json_array_get(v, 0)), minor = json_integer_value(json_array_get(v, 1));
	if (major != PROTOCOL_VERSION_MAJOR || minor < 0)
		return fail(ctx, PROTO_E_VERSION,
			    "this pitmilld speaks protocol version %d.%d; version %" JSON_INTEGER_FORMAT ".%" JSON_INTEGER_FORMAT
			    " is not spoken here: use a client of protocol version %d",
			    PROTOCOL_VERSION_MAJOR, PROTOCOL_VERSION_MINOR, major, minor, PROTOCOL_VERSION_MAJOR);
	json_object_update_new(ctx->reply, client_hello_fields(ctx->c));
	return 0;
}

static int cmd_status(command_ctx_t *ctx)
{
	static const char *const known[] = { NULL };
	int r = only_members(ctx, known);
	if (r < 0)
		return r;
	json_object_update_new(ctx->reply, daemon_status(ctx->d));
	return 0;
}

static int cmd_watch(command_ctx_t *ctx)
{
	static const char *const known[] = { NULL };
	int r = only_members(ctx, known);
	if (r < 0)
		return r;
	ctx->c->watching = true;
	json_object_set_new(ctx->reply, "status", daemon_status(ctx->d));
	return 0;
}

static int cmd_hold(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", NULL };
	job_t *job;
	int r = job_or_machine_job(ctx, known, &job);
	if (r < 0)
		return r;
	if (job->state == JOB_HELD)
		return 0;
	if (job->state != JOB_RUNNING)
		return fail(ctx, PROTO_E_BAD_STATE, "job %u is %s; only a running job can be held", job->id,
			    job_state_name(job->state));
	r = session_hold(ctx->d, ctx->err, sizeof ctx->err);
	if (r < 0)
		return fail(ctx, PROTO_E_BAD_STATE, "%s", ctx->err);
	json_object_set_new(ctx->reply, "job", json_integer(job->id));
	return 0;
}

static int cmd_resume(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", "machine_unmoved", NULL };
	daemon_t *d = ctx->d;
	job_t *job;
	int r = job_args(ctx, known, false, &job);
	if (r < 0)
		return r;
	bool unmoved = false;
	if ((r = proto_get_bool(ctx->args, "machine_unmoved", false, &unmoved, ctx->err, sizeof ctx->err)) < 0)
		return arg_fail(ctx, r);
	if (!job)
		job = queue_on_machine(&d->queue);
	if (job && job->state == JOB_HELD) {
		if (session_resume(d, ctx->err, sizeof ctx->err) < 0)
			return fail(ctx, PROTO_E_BAD_STATE, "%s", ctx->err);
	} else if (job && job->state == JOB_STOPPED) {
		if (session_restart(d, job, unmoved, ctx->err, sizeof ctx->err) < 0)
			return fail(ctx, PROTO_E_BAD_STATE, "%s", ctx->err);
	} else if (job && job->state != JOB_PLANNED) {
		return fail(ctx, PROTO_E_BAD_STATE, "job %u is %s; resume applies to a held, stopped or planned job",
			    job->id, job_state_name(job->state));
	} else if (job && (r = session_can_start(d, ctx->err, sizeof ctx->err)) != 0) {
		if (r < 0)
			return fail(ctx, PROTO_E_BAD_STATE, "job %u cannot start: %s", job->id, ctx->err);
		json_object_set_new(ctx->reply, "waiting", json_string(ctx->err));
	} else if (!job && !d->queue.paused) {
		return fail(ctx, PROTO_E_BAD_STATE, "nothing to resume: no job is held or stopped on the machine and the "
			    "queue is not paused");
	}
	/* Resuming also releases a paused queue: the operator has looked. */
	char who[32];
	snprintf(who, sizeof who, "by uid %u", (unsigned)ctx->c->uid);
	daemon_unpause_queue(d, who);
	if (!job || job->state == JOB_PLANNED)
		session_start_next(d, job, true);
	if (job)
		json_object_set_new(ctx->reply, "job", json_integer(job->id));
	return 0;
}

static int cmd_cancel(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", NULL };
	job_t *job;
	int r = job_args(ctx, known, true, &job);
	if (r < 0)
		return r;
	if (job_state_finished(job->state))
		return fail(ctx, PROTO_E_BAD_STATE, "job %u is already %s", job->id, job_state_name(job->state));
	if (daemon_cancel_job(ctx->d, job, ctx->err, sizeof ctx->err) < 0)
		return fail(ctx, PROTO_E_BAD_STATE, "%s", ctx->err);
	json_object_set_new(ctx->reply, "job", json_integer(job->id));
	json_object_set_new(ctx->reply, "state", json_string(job_state_name(job->state)));
	return 0;
}

static int cmd_approve(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", NULL };
	job_t *job;
	int r = job_args(ctx, known, true, &job);
	if (r < 0)
		return r;
	if (job->state != JOB_AWAITING_APPROVAL)
		return fail(ctx, PROTO_E_BAD_STATE, "job %u is %s; only a job awaiting approval can be approved",
			    job->id, job_state_name(job->state));
	job->approved = true;
	daemon_set_state(ctx->d, job, JOB_PLANNED, "approved by uid %u", (unsigned)ctx->c->uid);
	json_object_set_new(ctx->reply, "job", json_integer(job->id));
	return 0;
}

static int cmd_move(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", "position", NULL };
	job_t *job;
	int64_t pos;
	int r = job_args(ctx, known, true, &job);
	if (r < 0)
		return r;
	if ((r = proto_get_int(ctx->args, "position", true, 1, UINT32_MAX, &pos, ctx->err, sizeof ctx->err)) < 0)
		return arg_fail(ctx, r);
	if (job_state_finished(job->state) || job_state_on_machine(job->state))
		return fail(ctx, PROTO_E_BAD_STATE, "job %u is %s; only waiting jobs can be moved", job->id,
			    job_state_name(job->state));
	queue_move(&ctx->d->queue, job, (size_t)pos);
	daemon_save_queue(ctx->d);
	size_t now = queue_position(&ctx->d->queue, job);
	json_object_set_new(ctx->reply, "job", json_integer(job->id));
	json_object_set_new(ctx->reply, "position", json_integer((json_int_t)now));
	daemon_emit(ctx->d, "queue", json_pack("{s:b,s:i,s:i}", "paused", ctx->d->queue.paused, "moved",
					       (json_int_t)job->id, "position", (json_int_t)now));
	return 0;
}

static int cmd_preview(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", NULL };
	job_t *job;
	int r = job_args(ctx, known, true, &job);
	if (r < 0)
		return r;
	_cleanup_free_ char *png = NULL;
	size_t len;
	r = spool_read(ctx->d->cfg.spool_dir, job->id, SPOOL_PREVIEW, ctx->d->cfg.max_output / 2, &png, &len);
	if (r == -ENOENT)
		return fail(ctx, PROTO_E_BAD_STATE, "job %u has no preview yet (it is %s)", job->id,
			    job_state_name(job->state));
	if (r < 0)
		return fail(ctx, PROTO_E_INTERNAL, "cannot read the preview: %s", strerror(-r));
	_cleanup_free_ char *b64 = NULL;
	if (base64_encode(png, len, &b64, NULL) < 0)
		return fail(ctx, PROTO_E_INTERNAL, "out of memory");
	json_object_set_new(ctx->reply, "job", json_integer(job->id));
	json_object_set_new(ctx->reply, "bytes", json_integer((json_int_t)len));
	json_object_set_new(ctx->reply, "png_base64", json_string(b64));
	return 0;
}

/* The job's plan (plan.json), for a client that draws the plate: the
 * daemon reads its own spool, a client never does. */
static int cmd_plan(command_ctx_t *ctx)
{
	static const char *const known[] = { "job", NULL };
	job_t *job;
	int r = job_args(ctx, known, true, &job);
	if (r < 0)
		return r;
	_cleanup_free_ char *text = NULL;
	size_t len;
	r = spool_read(ctx->d->cfg.spool_dir, job->id, SPOOL_PLAN, ctx->d->cfg.max_output / 2, &text, &len);
	if (r == -ENOENT)
		return fail(ctx, PROTO_E_BAD_STATE, "job %u has no plan yet (it is %s)", job->id, job_state_name(job->state));
	if (r == -EFBIG)
		return fail(ctx, PROTO_E_INTERNAL, "job %u's plan is larger than half of max_output (%" PRIu64 " bytes)",
			    job->id, ctx->d->cfg.max_output);
	json_t *plan = r < 0 ? NULL : json_loadb(text, len, 0, NULL);
	if (!plan)
		return fail(ctx, PROTO_E_INTERNAL, "cannot read job %u's plan: %s", job->id, r < 0 ? strerror(-r) : "not JSON");
	json_object_set_new(ctx->reply, "job", json_integer(job->id));
	json_object_set_new(ctx->reply, "plan", plan);
	return 0;
}

static const struct command {
	const char *name;
	enum role role;
	bool changes;             /* acts on jobs or the machine (logged at info) */
	command_fn fn;
} commands[] = {
	{ "hello", ROLE_ANYONE, false, cmd_hello },
	{ "submit", ROLE_SUBMIT, true, cmd_submit },   { "jobs", ROLE_SUBMIT, false, cmd_jobs },
	{ "job", ROLE_SUBMIT, false, cmd_job },        { "status", ROLE_SUBMIT, false, cmd_status },
	{ "watch", ROLE_SUBMIT, false, cmd_watch },    { "preview", ROLE_SUBMIT, false, cmd_preview },
	{ "plan", ROLE_SUBMIT, false, cmd_plan },
	{ "hold", ROLE_OPERATE, true, cmd_hold },      { "resume", ROLE_OPERATE, true, cmd_resume },
	{ "cancel", ROLE_OPERATE, true, cmd_cancel },  { "approve", ROLE_OPERATE, true, cmd_approve },
	{ "move", ROLE_OPERATE, true, cmd_move },
};

void commands_dispatch(daemon_t *d, client_t *c, const proto_request_t *req)
{
	if (commands_machine_dispatch(d, c, req))
		return;
	const struct command *cmd = NULL;
	for (size_t i = 0; i < ARRAY_SIZE(commands) && !cmd; i++)
		if (!strcmp(req->cmd, commands[i].name))
			cmd = &commands[i];
	if (!cmd) {
		client_log_refusal(c, LOG_LEVEL_INFO, "unknown command \"%.64s\"", req->cmd);
		client_error(c, req->id, PROTO_E_UNKNOWN_CMD,
			     "unknown command \"%.64s\"; known: hello, submit, jobs, job, status, watch, hold, resume, "
			     "cancel, approve, move, preview, plan, ready, machine",
			     req->cmd);
		return;
	}
	bool allowed = cmd->role == ROLE_ANYONE ||
		       (cmd->role == ROLE_OPERATE ? client_may_operate(c, &d->cfg) : client_may_submit(c, &d->cfg));
	if (!allowed) {
		const char *group = cmd->role == ROLE_OPERATE ? d->cfg.operator_group : d->cfg.submit_group;
		client_log_refusal(c, LOG_LEVEL_NOTICE, "%s refused (not permitted)", cmd->name);
		client_error(c, req->id, PROTO_E_DENIED,
			     "uid %u may not %s: that needs root or membership of group \"%s\"%s", (unsigned)c->uid,
			     cmd->name, group, cmd->role == ROLE_OPERATE ? "" : " (or the operator group)");
		return;
	}
	command_ctx_t ctx = { .d = d, .c = c, .args = req->root, .reply = json_object() };
	size_t n_fds = client_line_fds(c);
	int r = !ctx.reply ? fail(&ctx, PROTO_E_INTERNAL, "out of memory")
		: n_fds > 0 && cmd->fn != cmd_submit
			? fail(&ctx, PROTO_E_BAD_REQUEST, "%zu file descriptor%s came with a %s request, which takes none",
			       n_fds, n_fds == 1 ? "" : "s", cmd->name)
			: cmd->fn(&ctx);
	if (r < 0) {
		client_log_refusal(c, LOG_LEVEL_INFO, "%s failed: %s", cmd->name, ctx.err);
		client_error(c, req->id, ctx.code, "%s", ctx.err);
		json_decref(ctx.reply);
		return;
	}
	/* What changes something is told at info with who asked; reading
	 * (status, jobs, ...), which a client may repeat at will, at debug. */
	log_at(cmd->changes ? LOG_LEVEL_INFO : LOG_LEVEL_DEBUG, 0, "uid %u: %s", (unsigned)c->uid, cmd->name);
	/* Nothing acknowledged is lost: a change is told once it is on disk. */
	if (cmd->changes)
		client_reply_durable(c, req->id, ctx.reply);
	else
		client_reply(c, req->id, ctx.reply);
}
