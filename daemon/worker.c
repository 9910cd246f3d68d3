/*
 * worker.c — see worker.h.
 *
 * The pipe carries lines: "progress STAGE FRACTION" while the child works,
 * "error MESSAGE" once if it fails. The child's exit status is the verdict;
 * the last error line is its explanation. SIGCHLD must be blocked in the
 * daemon (sd-event's child sources require it); the child unblocks it.
 */
#include "daemon/worker.h"
#include "common/log.h"
#include "common/macro.h"

#include <fcntl.h>
#include <signal.h>
#include <stdbool.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>

struct worker {
	pid_t pid;
	int pipe_fd;
	sd_event_source *child_source, *pipe_source, *timer_source;
	worker_progress_fn on_progress;
	worker_done_fn on_done;
	void *userdata;
	uint64_t timeout_usec;
	bool cancelled, timed_out;
	char buf[4096];
	size_t len;
	char error[512];
};

void worker_report_progress(int report_fd, const char *stage, double fraction)
{
	char line[128];
	int n = snprintf(line, sizeof line, "progress %s %.4f\n", stage, fraction);
	if (n > 0 && (size_t)n < sizeof line)
		(void)!write(report_fd, line, (size_t)n);
}

static void report_error(int fd, const char *msg)
{
	char line[600];
	int n = snprintf(line, sizeof line, "error %s", msg);
	for (int i = 6; i < n; i++)
		if (line[i] == '\n')
			line[i] = ' ';
	if (n > 0 && (size_t)n < sizeof line - 1) {
		line[n++] = '\n';
		(void)!write(fd, line, (size_t)n);
	}
}

_noreturn_ static void child_main(int fd, const worker_limits_t *limits, worker_fn fn, void *ctx)
{
	sigset_t all;
	sigemptyset(&all);
	sigprocmask(SIG_SETMASK, &all, NULL);
	for (int s = 1; s < NSIG; s++)
		if (s != SIGKILL && s != SIGSTOP)
			signal(s, SIG_DFL);
	if (dup2(fd, 3) < 0)
		_exit(120);
	close_range(4, ~0u, 0);
#if !defined(__SANITIZE_ADDRESS__) /* ASan's shadow memory alone is terabytes of address space */
	if (limits->address_space) {
		struct rlimit rl = { limits->address_space, limits->address_space };
		setrlimit(RLIMIT_AS, &rl);
	}
#endif
	if (limits->cpu_seconds) {
		/* The soft limit sends SIGXCPU, the hard one a second later SIGKILL. */
		struct rlimit rl = { limits->cpu_seconds, limits->cpu_seconds + 1 };
		setrlimit(RLIMIT_CPU, &rl);
	}
	char err[512] = "";
	int r = fn(ctx, 3, err, sizeof err);
	if (r < 0) {
		if (!err[0])
			snprintf(err, sizeof err, "%s", strerror(-r));
		report_error(3, err);
		_exit(r == -ENOMEM ? 3 : 1);
	}
	_exit(0);
}

static void parse_lines(worker_t *w)
{
	char *p = w->buf, *nl;
	while ((nl = memchr(p, '\n', w->len - (size_t)(p - w->buf)))) {
		*nl = 0;
		char stage[32];
		double fraction;
		if (!strncmp(p, "error ", 6))
			snprintf(w->error, sizeof w->error, "%s", p + 6);
		else if (sscanf(p, "progress %31s %lf", stage, &fraction) == 2 && w->on_progress)
			w->on_progress(w->userdata, stage, CLAMP(fraction, 0.0, 1.0));
		p = nl + 1;
	}
	w->len -= (size_t)(p - w->buf);
	memmove(w->buf, p, w->len);
	if (w->len == sizeof w->buf) /* a line longer than the buffer: drop it */
		w->len = 0;
}

static void drain_pipe(worker_t *w)
{
	while (w->pipe_fd >= 0) {
		ssize_t n = read(w->pipe_fd, w->buf + w->len, sizeof w->buf - w->len);
		if (n <= 0) {
			if (n < 0 && errno == EINTR)
				continue;
			if (n == 0 || errno != EAGAIN) {
				w->pipe_source = sd_event_source_disable_unref(w->pipe_source);
				close(w->pipe_fd);
				w->pipe_fd = -1;
			}
			return;
		}
		w->len += (size_t)n;
		parse_lines(w);
	}
}

static int on_pipe(sd_event_source *s, int fd, uint32_t revents, void *userdata)
{
	drain_pipe(userdata);
	return 0;
}

static void describe_exit(worker_t *w, const siginfo_t *si, int *status, char *reason, size_t reasonsz)
{
	*status = 0;
	reason[0] = 0;
	if (w->cancelled) {
		*status = -ECANCELED;
		snprintf(reason, reasonsz, "cancelled");
	} else if (w->timed_out) {
		*status = -ETIMEDOUT;
		snprintf(reason, reasonsz, "the planner timed out after %llu s",
			 (unsigned long long)(w->timeout_usec / 1000000));
	} else if (si->si_code == CLD_EXITED && si->si_status == 0) {
		return;
	} else if (si->si_code == CLD_EXITED) {
		*status = si->si_status == 3 ? -ENOMEM : -EIO;
		snprintf(reason, reasonsz, "%s", w->error[0] ? w->error : "the planner failed without a message");
	} else if (si->si_status == SIGXCPU || (si->si_status == SIGKILL && !w->error[0])) {
		*status = -ETIME;
		snprintf(reason, reasonsz, "the planner was killed by its CPU time limit (planner_cpu_seconds)");
	} else {
		*status = -EIO;
		snprintf(reason, reasonsz, "the planner crashed (signal %d, %s)%s", si->si_status,
			 strsignal(si->si_status),
			 si->si_status == SIGSEGV || si->si_status == SIGABRT
				 ? "; the image may be hostile, or planner_address_space too small"
				 : "");
	}
}

static int on_child(sd_event_source *s, const siginfo_t *si, void *userdata)
{
	worker_t *w = userdata;
	drain_pipe(w);
	int status;
	char reason[600];
	describe_exit(w, si, &status, reason, sizeof reason);
	w->pid = 0;
	w->child_source = sd_event_source_disable_unref(w->child_source);
	w->timer_source = sd_event_source_disable_unref(w->timer_source);
	w->on_done(w->userdata, status, reason);
	return 0;
}

static int on_timeout(sd_event_source *s, uint64_t usec, void *userdata)
{
	worker_t *w = userdata;
	w->timed_out = true;
	if (w->pid > 0)
		kill(w->pid, SIGKILL);
	return 0;
}

pid_t fork_with_pipe(int fds[2])
{
	if (pipe2(fds, O_CLOEXEC) < 0)
		return negative_errno();
	/* Flush stdio so the child does not write our buffered output twice. */
	fflush(stdout);
	fflush(stderr);
	pid_t pid = fork();
	if (pid < 0) {
		int r = negative_errno();
		close(fds[0]);
		close(fds[1]);
		return r;
	}
	return pid;
}

int worker_start(sd_event *e, const worker_limits_t *limits, worker_fn fn, void *ctx,
		 worker_progress_fn on_progress, worker_done_fn on_done, void *userdata, worker_t **ret)
{
	worker_t *w = calloc(1, sizeof *w);
	if (!w)
		return -ENOMEM;
	*w = (worker_t){ .pipe_fd = -1, .on_progress = on_progress, .on_done = on_done, .userdata = userdata,
			 .timeout_usec = limits->timeout_usec };
	int fds[2];
	pid_t pid = fork_with_pipe(fds);
	if (pid < 0) {
		free(w);
		return pid;
	}
	if (pid == 0) {
		close(fds[0]);
		child_main(fds[1], limits, fn, ctx);
	}
	close(fds[1]);
	w->pid = pid;
	w->pipe_fd = fds[0];
	fcntl(w->pipe_fd, F_SETFL, O_NONBLOCK);
	int r = sd_event_add_child(e, &w->child_source, pid, WEXITED, on_child, w);
	if (r >= 0)
		r = sd_event_add_io(e, &w->pipe_source, w->pipe_fd, EPOLLIN, on_pipe, w);
	if (r >= 0 && limits->timeout_usec) {
		uint64_t now;
		sd_event_now(e, CLOCK_MONOTONIC, &now);
		r = sd_event_add_time(e, &w->timer_source, CLOCK_MONOTONIC, now + limits->timeout_usec, 0,
				      on_timeout, w);
	}
	if (r < 0) {
		worker_free(w);
		return r;
	}
	*ret = w;
	return 0;
}

void worker_cancel(worker_t *w)
{
	if (!w || w->pid <= 0)
		return;
	w->cancelled = true;
	kill(w->pid, SIGKILL);
}

void worker_free(worker_t *w)
{
	if (!w)
		return;
	if (w->pid > 0) {
		kill(w->pid, SIGKILL);
		(void)waitpid(w->pid, NULL, 0);
	}
	sd_event_source_disable_unref(w->child_source);
	sd_event_source_disable_unref(w->pipe_source);
	sd_event_source_disable_unref(w->timer_source);
	if (w->pipe_fd >= 0)
		close(w->pipe_fd);
	free(w);
}
