/*
 * cmd_send.c — `pitmill send PROGRAM.nc --device TTY`: stream one program
 * straight to a GRBL controller, without the daemon.
 *
 * It is the same driver code pitmilld uses (drivers/mill.h), run on a plain
 * poll() loop: the port and a signalfd for Ctrl-C. Ctrl-C is a safe stop —
 * feed hold, wait until the machine has stopped, soft reset (position kept)
 * — never an abrupt one; a second Ctrl-C leaves at once. A rejected line, an
 * alarm, a reset of the controller, a stall or a lost connection end the run
 * with a message; a stall or a rejected line also stop the machine safely.
 * A controller that stops answering cannot keep it waiting: the driver ends
 * a cancel whose steps go unanswered, and the stop is bounded here too.
 * At the end it prints lines, errors, alarms and the elapsed time.
 */
#include "client/commands.h"
#include "client/interrupt.h"
#include "drivers/mill.h"

#include "common/fileio.h"
#include "common/log.h"

#include <getopt.h>
#include <inttypes.h>
#include <signal.h>
#include <stdarg.h>
#include <string.h>
#include <sys/signalfd.h>
#include <time.h>

#define PROGRAM_MAX (256u << 20)
/* The driver ends a cancel whose steps go unanswered; this bounds the wait
 * for the stop even if it did not. */
#define STOP_WAIT_USEC (30u * 1000000u)

struct send {
	mill_t *mill;
	const char **lines;
	size_t n_lines;
	bool quiet, bar;
	bool started, finished, ok, interrupted, stopping;
	bool checking;           /* the check-mode dry run has not reported yet */
	size_t errors, alarms, executed;
	uint64_t begin, last_draw, stop_deadline;
	const char *failure;
};

static uint64_t now_usec(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

static void clear_bar(struct send *s)
{
	if (s->bar)
		fprintf(stderr, "\r\033[K");
}

static void draw_bar(struct send *s, const mill_status_t *st, bool force)
{
	uint64_t now = now_usec();
	if (!s->bar || (!force && now - s->last_draw < 100000))
		return;
	s->last_draw = now;
	double frac = s->n_lines ? (double)s->executed / (double)s->n_lines : 1;
	int width = 30, filled = (int)(frac * width);
	fprintf(stderr, "\r[%.*s%.*s] %3.0f%% %zu/%zu lines  %-6s %.1f s\033[K", filled,
		"##############################", width - filled, "------------------------------",
		frac * 100, s->executed, s->n_lines, mill_state_name(st->state), (double)(now - s->begin) / 1e6);
}

static void say(struct send *s, const char *fmt, ...) _printf_(2, 3);
static void say(struct send *s, const char *fmt, ...)
{
	va_list ap;
	clear_bar(s);
	va_start(ap, fmt);
	vfprintf(stderr, fmt, ap);
	va_end(ap);
	fputc('\n', stderr);
}

static void safe_stop(struct send *s, const char *why)
{
	if (!s->failure)
		s->failure = why;
	if (s->stopping)
		return;
	s->stopping = true;
	s->stop_deadline = now_usec() + STOP_WAIT_USEC;
	if (mill_cancel(s->mill) < 0)
		s->finished = true;
}

static void on_event(void *userdata, const mill_event_t *ev)
{
	struct send *s = userdata;
	s->executed = ev->lines_executed;
	switch (ev->kind) {
	case MILL_EVENT_CONNECTED:
		if (s->started)
			break;
		s->started = true;
		if (!s->quiet)
			say(s, "connected: %s", ev->text);
		int r = mill_start(s->mill, s->lines, s->n_lines);
		if (r < 0) {
			say(s, "cannot start the program: %s%s", strerror(-r),
			    r == -EBUSY ? " (the controller is not idle: clear its alarm with $X or home it with $H)" : "");
			s->failure = "not started";
			s->finished = true;
		}
		break;
	case MILL_EVENT_LINE_ERROR:
		s->errors++;
		say(s, "%s", ev->text);
		if (!s->checking)
			safe_stop(s, "a line was rejected");
		break;
	case MILL_EVENT_CHECK_DONE:
		s->checking = false;
		if (ev->code != 0) {
			say(s, "%s: nothing was cut", ev->text);
			s->failure = "the check found errors";
			s->finished = true;
		} else if (!s->quiet)
			say(s, "check mode: no errors; cutting");
		break;
	case MILL_EVENT_ALARM:
		s->alarms++;
		say(s, "ALARM:%d: %s", ev->code, ev->text);
		s->failure = "alarm";
		s->finished = true;
		break;
	case MILL_EVENT_RESET:
		say(s, "%s", ev->text);
		s->failure = "the controller reset";
		s->finished = true;
		break;
	case MILL_EVENT_STALLED:
		say(s, "%s; stopping safely", ev->text);
		safe_stop(s, "stalled");
		break;
	case MILL_EVENT_DISCONNECTED:
		say(s, "%s", ev->text);
		s->failure = "disconnected";
		s->finished = true;
		break;
	case MILL_EVENT_CANCELLED:
		say(s, "%s", ev->text);
		if (ev->code == -ETIMEDOUT)
			s->failure = "the controller is not answering";
		s->finished = true;
		break;
	case MILL_EVENT_DONE:
		s->ok = true;
		s->finished = true;
		break;
	case MILL_EVENT_MESSAGE:
		if (!s->quiet)
			say(s, "[MSG:%s]", ev->text);
		break;
	case MILL_EVENT_PROGRESS:
	case MILL_EVENT_STATE:
		draw_bar(s, &ev->status, false);
		break;
	case MILL_EVENT_COMMAND_DONE:  /* send streams a program; it issues no commands */
	case MILL_EVENT_PROBE:
		break;
	}
}

static void usage(FILE *f)
{
	fprintf(f, "usage: pitmill send PROGRAM.nc --device TTY [--baud B] [--check] [--protocol counting|response] [--quiet]\n"
		   "Streams a G-code program to a GRBL controller. Ctrl-C stops safely (feed hold, then reset).\n");
}

/* Splits `text` in place into lines (CR LF or LF). */
static int split_lines(char *text, const char ***ret, size_t *ret_n)
{
	size_t n = 0, cap = 1024;
	const char **lines = malloc(cap * sizeof *lines);
	if (!lines)
		return -ENOMEM;
	for (char *rest = text, *line; (line = strsep(&rest, "\n"));) {
		if (!rest && !line[0])
			break;  /* the newline at the end of the file */
		size_t len = strlen(line);
		if (len && line[len - 1] == '\r')
			line[len - 1] = 0;
		if (n == cap) {
			const char **p = realloc(lines, (cap *= 2) * sizeof *lines);
			if (!p) {
				free(lines);
				return -ENOMEM;
			}
			lines = p;
		}
		lines[n++] = line;
	}
	*ret = lines;
	*ret_n = n;
	return 0;
}

static int run(struct send *s, int sfd)
{
	while (!s->finished) {
		int ready = mill_poll_once(s->mill, sfd, 1000);
		if (ready < 0)
			return log_error(ready, "poll: %s", strerror(-ready));
		struct signalfd_siginfo si;
		while (ready && read(sfd, &si, sizeof si) == sizeof si) {
			if (s->interrupted) {
				say(s, "second interrupt: leaving without waiting for the machine to stop");
				return -EINTR;
			}
			s->interrupted = true;
			say(s, "interrupted: stopping safely (feed hold, then reset; Ctrl-C again to leave at once)");
			safe_stop(s, "interrupted");
		}
		if (s->stopping && !s->finished && now_usec() > s->stop_deadline) {
			say(s, "the controller did not confirm the stop within %u s; leaving: check the machine",
			    STOP_WAIT_USEC / 1000000u);
			s->failure = "the controller is not answering";
			s->finished = true;
		}
		if (mill_fd(s->mill) < 0 && !s->finished) {
			s->failure = s->failure ? s->failure : "disconnected";
			s->finished = true;
		}
	}
	return 0;
}

int cmd_send(int argc, char **argv)
{
	enum { O_DEVICE = 256, O_BAUD, O_CHECK, O_PROTOCOL, O_QUIET, O_HELP };
	static const struct option longopts[] = {
		{ "device", required_argument, NULL, O_DEVICE }, { "baud", required_argument, NULL, O_BAUD },
		{ "check", no_argument, NULL, O_CHECK }, { "protocol", required_argument, NULL, O_PROTOCOL },
		{ "quiet", no_argument, NULL, O_QUIET }, { "help", no_argument, NULL, O_HELP }, { 0 },
	};
	mill_config_t cfg;
	mill_config_defaults(&cfg);
	cfg.check_first = false;
	struct send s = { 0 };
	char err[512];
	bool have_device = false;
	int c;
	optind = 1;
	while ((c = getopt_long(argc, argv, "", longopts, NULL)) != -1) {
		int r = 0;
		switch (c) {
		case O_DEVICE: r = mill_config_set(&cfg, "device", optarg, err, sizeof err); have_device = true; break;
		case O_BAUD: r = mill_config_set(&cfg, "baud", optarg, err, sizeof err); break;
		case O_PROTOCOL: r = mill_config_set(&cfg, "protocol", optarg, err, sizeof err); break;
		case O_CHECK: cfg.check_first = true; break;
		case O_QUIET: s.quiet = true; break;
		case O_HELP: usage(stdout); return EXIT_OK;
		default: usage(stderr); return EXIT_USAGE;
		}
		if (r < 0) {
			fprintf(stderr, "pitmill send: --%s\n", err);
			return EXIT_USAGE;
		}
	}
	if (optind + 1 != argc || !have_device) {
		fprintf(stderr, "pitmill send: %s\n", !have_device ? "--device TTY is required" : "expected exactly one PROGRAM.nc");
		usage(stderr);
		return EXIT_USAGE;
	}
	const char *path = argv[optind];
	_cleanup_free_ char *text = NULL;
	_cleanup_free_ const char **lines = NULL;
	int r = read_file_full(path, PROGRAM_MAX, &text, NULL);
	if (r < 0) {
		fprintf(stderr, "pitmill send: cannot read %s: %s\n", path, r == -EFBIG ? "larger than 256 MiB" : strerror(-r));
		return EXIT_FAILED;
	}
	if (split_lines(text, &lines, &s.n_lines) < 0)
		return EXIT_FAILED;
	s.lines = lines;
	s.checking = cfg.check_first;
	s.bar = !s.quiet && isatty(STDERR_FILENO);

	_cleanup_close_ int sfd = interrupt_signalfd();
	if (sfd < 0)
		return log_error(sfd, "signalfd: %s", strerror(-sfd)), EXIT_FAILED;

	s.begin = now_usec();
	r = mill_open(&cfg, on_event, &s, &s.mill);
	if (r < 0) {
		if (r == -EINVAL || r == -ENOMEM)  /* the driver itself says why for everything else */
			fprintf(stderr, "pitmill send: cannot open %s: %s\n", cfg.device_buf, strerror(-r));
		return EXIT_FAILED;
	}
	r = run(&s, sfd);
	mill_close(s.mill);
	clear_bar(&s);
	double elapsed = (double)(now_usec() - s.begin) / 1e6;
	printf("%s: %zu of %zu lines executed, %zu error%s, %zu alarm%s, %.1f s%s%s\n", path, s.executed, s.n_lines,
	       s.errors, s.errors == 1 ? "" : "s", s.alarms, s.alarms == 1 ? "" : "s", elapsed,
	       s.ok ? "" : " — stopped: ", s.ok ? "" : s.failure ? s.failure : "unknown");
	if (s.interrupted || r == -EINTR)
		return EXIT_INTERRUPTED;
	return s.ok && s.errors == 0 ? EXIT_OK : EXIT_FAILED;
}
