/*
 * hooks.c — see hooks.h.
 *
 * A hook is forked and exec'd directly (no shell: the reason text, which
 * may quote a controller or a client, can never become a command). Every
 * running hook is one `struct hook_run` held by a floating sd-event child
 * source: it lives until the program exits, or until the loop is freed at
 * daemon exit, and frees itself then. The program's output arrives over a
 * pipe and is logged a line at a time, prefixed with the event and pid, so
 * the journal shows what the hook said next to what pitmilld did. On
 * timeout the process group gets SIGKILL: a hook that started a child of
 * its own (a shell script's `sleep`, `curl`) does not outlive it either.
 */
#include "daemon/hooks.h"
#include "daemon/params.h"
#include "daemon/worker.h"
#include "common/log.h"
#include "common/macro.h"

#include <fcntl.h>
#include <signal.h>
#include <stdbool.h>
#include <string.h>
#include <sys/wait.h>

#define HOOK_DEFAULT_TIMEOUT_USEC (30ull * 1000000)
#define HOOK_MIN_TIMEOUT_USEC 1000000ull
#define HOOK_MAX_TIMEOUT_USEC (3600ull * 1000000)

static const char *const event_names[_HOOK_EVENT_MAX] = {
	[HOOK_COMPLETED] = "completed", [HOOK_FAILED] = "failed",
	[HOOK_STOPPED] = "stopped",     [HOOK_ALARM] = "alarm",
	[HOOK_DISCONNECTED] = "disconnected",
};

void hooks_config_init(hooks_config_t *hc)
{
	*hc = (hooks_config_t){ .timeout_usec = HOOK_DEFAULT_TIMEOUT_USEC };
}

void hooks_config_free(hooks_config_t *hc)
{
	for (size_t i = 0; i < _HOOK_EVENT_MAX; i++)
		free(hc->program[i]);
	hooks_config_init(hc);
}

int hooks_config_set(hooks_config_t *hc, const char *key, const char *value, char *msg, size_t msgsz)
{
	if (!strcmp(key, "timeout")) {
		uint64_t usec;
		if (parse_duration(value, &usec) < 0 || usec < HOOK_MIN_TIMEOUT_USEC || usec > HOOK_MAX_TIMEOUT_USEC) {
			snprintf(msg, msgsz, "timeout = \"%s\" is not valid; allowed: a duration 1s..1h (e.g. 30s, 5m)",
				 value);
			return -EINVAL;
		}
		hc->timeout_usec = usec;
		return 0;
	}
	for (size_t i = 0; i < _HOOK_EVENT_MAX; i++) {
		if (strcmp(key, event_names[i]))
			continue;
		if (value[0] != '/') {
			snprintf(msg, msgsz, "%s = \"%s\" is not valid; allowed: an absolute path of a program "
					     "(it runs without a shell)", key, value);
			return -EINVAL;
		}
		char *copy = strdup(value);
		if (!copy)
			return -ENOMEM;
		free(hc->program[i]);
		hc->program[i] = copy;
		return 0;
	}
	snprintf(msg, msgsz, "unknown key \"%s\"; known: completed, failed, stopped, alarm, disconnected, timeout", key);
	return -EINVAL;
}

/* ---------------------------------------------------------------- one running hook */

struct hook_run {
	pid_t pid;
	int fd;                      /* read end of the program's stdout/stderr */
	sd_event_source *io, *timer;
	const char *event;
	bool timed_out;
	uint64_t timeout_usec;
	char buf[1024];
	size_t len;
};

static void log_output(struct hook_run *h, bool flush)
{
	char *p = h->buf, *nl;
	while ((nl = memchr(p, '\n', h->len - (size_t)(p - h->buf)))) {
		log_notice("hook %s[%d]: %.*s", h->event, (int)h->pid, (int)(nl - p), p);
		p = nl + 1;
	}
	h->len -= (size_t)(p - h->buf);
	memmove(h->buf, p, h->len);
	if (h->len && (flush || h->len == sizeof h->buf)) { /* no newline at the end, or a very long line */
		log_notice("hook %s[%d]: %.*s", h->event, (int)h->pid, (int)h->len, h->buf);
		h->len = 0;
	}
}

static void drain(struct hook_run *h)
{
	while (h->fd >= 0) {
		ssize_t n = read(h->fd, h->buf + h->len, sizeof h->buf - h->len);
		if (n < 0 && errno == EINTR)
			continue;
		if (n < 0 && errno == EAGAIN)
			return;
		if (n <= 0) {
			h->io = sd_event_source_disable_unref(h->io);
			close(h->fd);
			h->fd = -1;
			log_output(h, true);
			return;
		}
		h->len += (size_t)n;
		log_output(h, false);
	}
}

static int on_output(sd_event_source *s, int fd, uint32_t revents, void *userdata)
{
	drain(userdata);
	return 0;
}

static int on_timeout(sd_event_source *s, uint64_t usec, void *userdata)
{
	struct hook_run *h = userdata;
	h->timed_out = true;
	log_warning(-ETIMEDOUT, "hook %s[%d] still runs after %llu s ([hooks] timeout); killing it", h->event,
		    (int)h->pid, (unsigned long long)(h->timeout_usec / 1000000));
	kill(-h->pid, SIGKILL);
	return 0;
}

static unsigned n_running;  /* hooks started and not yet reaped */

unsigned hooks_running(void) { return n_running; }

static void free_run(void *userdata)
{
	struct hook_run *h = userdata;
	n_running--;
	sd_event_source_disable_unref(h->io);
	sd_event_source_disable_unref(h->timer);
	if (h->fd >= 0)
		close(h->fd);
	free(h);
}

static int on_exit_of_hook(sd_event_source *s, const siginfo_t *si, void *userdata)
{
	struct hook_run *h = userdata;
	drain(h);
	if (h->timed_out)
		log_warning(0, "hook %s[%d] was killed after its timeout", h->event, (int)h->pid);
	else if (si->si_code == CLD_EXITED && si->si_status == 0)
		log_notice("hook %s[%d] finished", h->event, (int)h->pid);
	else if (si->si_code == CLD_EXITED)
		log_warning(0, "hook %s[%d] exited with status %d%s", h->event, (int)h->pid, si->si_status,
			    si->si_status == 127 ? " (it could not be executed)" : "");
	else
		log_warning(0, "hook %s[%d] was killed by signal %d (%s)", h->event, (int)h->pid, si->si_status,
			    strsignal(si->si_status));
	kill(-h->pid, SIGKILL); /* what it left behind in its group */
	/* The loop holds the only reference (floating); giving it up frees the
	 * source, and free_run with it. */
	sd_event_source_set_enabled(s, SD_EVENT_OFF);
	sd_event_source_set_floating(s, 0);
	return 0;
}

/* In the forked child: only async-signal-safe calls until exec. */
_noreturn_ static void exec_hook(int out_fd, const char *program, char *const argv[])
{
	sigset_t none;
	sigemptyset(&none);
	sigprocmask(SIG_SETMASK, &none, NULL);
	for (int sig = 1; sig < NSIG; sig++)
		if (sig != SIGKILL && sig != SIGSTOP)
			signal(sig, SIG_DFL);
	setpgid(0, 0);
	int null_fd = open("/dev/null", O_RDONLY);
	if (null_fd < 0 || dup2(null_fd, 0) < 0 || dup2(out_fd, 1) < 0 || dup2(out_fd, 2) < 0)
		_exit(126);
	close_range(3, ~0u, 0);
	execv(program, argv);
	_exit(127);
}

int hooks_run(sd_event *e, const hooks_config_t *hc, hook_event_t ev, unsigned job, const char *state,
	      const char *reason)
{
	const char *program = ev < _HOOK_EVENT_MAX ? hc->program[ev] : NULL;
	if (!program)
		return 0;
	if (access(program, X_OK) < 0) {
		int r = negative_errno();
		return log_error(r, "hook %s: cannot run %s: %s; fix [hooks] %s in pitmill.conf", event_names[ev],
				 program, strerror(-r), event_names[ev]);
	}
	char job_arg[16];
	if (job)
		snprintf(job_arg, sizeof job_arg, "%u", job);
	else
		snprintf(job_arg, sizeof job_arg, "-");
	char *const argv[] = { (char *)program, job_arg, (char *)state, (char *)event_names[ev],
			       (char *)(reason ? reason : ""), NULL };
	int fds[2];
	pid_t pid = fork_with_pipe(fds);
	if (pid < 0)
		return log_error(pid, "hook %s: cannot start %s: %s", event_names[ev], program, strerror(-pid));
	if (pid == 0)
		exec_hook(fds[1], program, argv);
	close(fds[1]);
	setpgid(pid, pid); /* also in the parent: the timeout's kill must find the group */
	struct hook_run *h = calloc(1, sizeof *h);
	if (!h) {
		close(fds[0]);
		kill(pid, SIGKILL);
		waitpid(pid, NULL, 0);
		return log_error(-ENOMEM, "hook %s: out of memory", event_names[ev]);
	}
	*h = (struct hook_run){ .pid = pid, .fd = fds[0], .event = event_names[ev], .timeout_usec = hc->timeout_usec };
	fcntl(h->fd, F_SETFL, O_NONBLOCK);
	n_running++;  /* free_run() counts it out */
	sd_event_source *child = NULL;
	int r = sd_event_add_child(e, &child, pid, WEXITED, on_exit_of_hook, h);
	if (r < 0) {
		kill(-pid, SIGKILL);
		waitpid(pid, NULL, 0);
		free_run(h);
		return log_error(r, "hook %s: cannot watch pid %d: %s", event_names[ev], (int)pid, strerror(-r));
	}
	sd_event_source_set_destroy_callback(child, free_run);
	sd_event_source_set_floating(child, 1);
	sd_event_source_unref(child);
	if (sd_event_add_io(e, &h->io, h->fd, EPOLLIN, on_output, h) < 0)
		log_warning(0, "hook %s[%d]: its output is not logged", event_names[ev], (int)pid);
	uint64_t now;
	sd_event_now(e, CLOCK_MONOTONIC, &now);
	if (sd_event_add_time(e, &h->timer, CLOCK_MONOTONIC, now + hc->timeout_usec, 0, on_timeout, h) < 0)
		log_warning(0, "hook %s[%d]: no timeout could be set", event_names[ev], (int)pid);
	log_notice("hook %s[%d]: %s %s %s %s", event_names[ev], (int)pid, program, job_arg, state, event_names[ev]);
	return 0;
}

void hooks_job_changed(sd_event *e, const hooks_config_t *hc, const job_t *job)
{
	hook_event_t ev = job->state == JOB_COMPLETED ? HOOK_COMPLETED
			: job->state == JOB_FAILED    ? HOOK_FAILED
			: job->state == JOB_STOPPED   ? HOOK_STOPPED
						      : _HOOK_EVENT_MAX;
	if (ev != _HOOK_EVENT_MAX)
		hooks_run(e, hc, ev, job->id, job_state_name(job->state), job->reason);
}
