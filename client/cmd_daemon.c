/*
 * cmd_daemon.c — the commands that talk to pitmilld: submit, jobs, job,
 * status, watch, hold, resume, cancel, approve, move, preview.
 *
 * Each one is a request and its reply (docs/protocol.md); --json prints the
 * reply as the daemon sent it, for scripts, otherwise the command prints a
 * short human form. `submit --wait` and `watch` follow events; on a
 * terminal a wait draws a progress bar. Exit statuses are those of
 * client/commands.h, documented in pitmill(1).
 */
#include "client/commands.h"
#include "client/daemon_conn.h"
#include "client/progress.h"
#include "common/cli_options.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "common/parse.h"
#include "daemon/params.h"
#include "protocol/base64.h"

#include <fcntl.h>
#include <getopt.h>
#include <signal.h>
#include <string.h>
#include <time.h>

/* Options every daemon command takes. */
typedef struct common_opts {
	const char *socket;
	bool json;
} common_opts_t;

enum { OPT_SOCKET = 0x100, OPT_JSON, OPT_WAIT, OPT_NAME, OPT_INLINE, OPT_PARAM, OPT_PLAN /* + plan_option_id_t */ };

#define COMMON_OPTIONS                                                  \
	{ "socket", required_argument, NULL, OPT_SOCKET },              \
	{ "json", no_argument, NULL, OPT_JSON },                        \
	{ "help", no_argument, NULL, 'h' }

static volatile sig_atomic_t interrupted;
static void on_interrupt(int sig) { interrupted = 1; }

/* Ctrl-C interrupts a wait without killing the process mid-write. */
static void catch_interrupts(void)
{
	struct sigaction sa = { .sa_handler = on_interrupt };
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
}

static int usage_error(const char *cmd, const char *usage)
{
	fprintf(stderr, "usage: pitmill %s %s\n       (--socket PATH, --json; pitmill(1))\n", cmd, usage);
	return EXIT_USAGE;
}

/* Parses the common options; returns -1 to go on, or an exit status. */
static int parse_common(int argc, char **argv, const char *usage, common_opts_t *o)
{
	static const struct option options[] = { COMMON_OPTIONS, { 0 } };
	*o = (common_opts_t){ 0 };
	optind = 1;
	for (int c; (c = getopt_long(argc, argv, "h", options, NULL)) != -1;) {
		if (c == OPT_SOCKET)
			o->socket = optarg;
		else if (c == OPT_JSON)
			o->json = true;
		else if (c == 'h') {
			printf("usage: pitmill %s %s\n  --socket PATH   pitmilld's socket (or $PITMILL_SOCKET)\n"
			       "  --json          print the daemon's reply as JSON\n", argv[0], usage);
			return EXIT_OK;
		} else
			return usage_error(argv[0], usage);
	}
	return -1;
}

static int parse_id(const char *s, json_int_t *ret)
{
	uint64_t v;
	if (parse_unsigned(s, 10, 1, UINT32_MAX, &v) < 0) {
		fprintf(stderr, "pitmill: '%s' is not a job id (a positive integer)\n", s);
		return EXIT_USAGE;
	}
	*ret = (json_int_t)v;
	return -1;
}

/* One JSON line, flushed: --json output is read by scripts as it comes. */
static void print_json(const json_t *j)
{
	char *s = json_dumps(j, JSON_COMPACT);
	if (s)
		puts(s);
	free(s);
	fflush(stdout);
}

/* One request on a fresh connection; prints errors. Returns -1 with the
 * reply in *ret on success, else the exit status. */
static int call(const common_opts_t *o, const char *cmd, json_t *args, int fd, json_t **ret)
{
	daemon_conn_t c;
	int r = daemon_conn_open(&c, o->socket);
	if (r != 0) {
		json_decref(args);
		return r;
	}
	json_t *reply;
	r = daemon_conn_call(&c, cmd, args, fd, &reply);
	daemon_conn_close(&c);
	if (r < 0)
		return daemon_conn_report_lost(r, cmd);
	if (!json_is_true(json_object_get(reply, "ok"))) {
		if (o->json)
			print_json(reply);
		r = daemon_conn_report_error(reply);
		json_decref(reply);
		return r;
	}
	*ret = reply;
	return -1;
}

/* A command that is one request whose success says nothing more than
 * "done"; `args` (taken) holds members other than the ids, or is NULL. */
static int simple_with(int argc, char **argv, const char *cmd, const char *usage, int n_ids, bool id_optional,
		       json_t *args)
{
	common_opts_t o;
	if (!args)
		args = json_object();
	int r = parse_common(argc, argv, usage, &o);
	if (r >= 0)
		return json_decref(args), r;
	int left = argc - optind;
	if (left > n_ids || (!id_optional && left < n_ids))
		return json_decref(args), usage_error(argv[0], usage);
	json_int_t id;
	if (left >= 1) {
		if ((r = parse_id(argv[optind], &id)) >= 0)
			return json_decref(args), r;
		json_object_set_new(args, "job", json_integer(id));
	}
	if (left >= 2) {
		uint64_t pos;
		if (parse_unsigned(argv[optind + 1], 10, 1, UINT32_MAX, &pos) < 0) {
			json_decref(args);
			fprintf(stderr, "pitmill: '%s' is not a queue position (1 is first)\n", argv[optind + 1]);
			return EXIT_USAGE;
		}
		json_object_set_new(args, "position", json_integer((json_int_t)pos));
	}
	json_t *reply;
	if ((r = call(&o, cmd, args, -1, &reply)) >= 0)
		return r;
	if (o.json)
		print_json(reply);
	else {
		json_t *job = json_object_get(reply, "job");
		json_t *pos = json_object_get(reply, "position");
		printf("%s%s", cmd, job ? "" : "\n");
		if (job)
			printf(": job %lld%s", (long long)json_integer_value(job), pos ? "" : "\n");
		if (pos)
			printf(" is now at position %lld\n", (long long)json_integer_value(pos));
		const char *waiting = json_string_value(json_object_get(reply, "waiting"));
		if (waiting)
			printf("  (%s)\n", waiting);
	}
	json_decref(reply);
	return EXIT_OK;
}

static int simple(int argc, char **argv, const char *cmd, const char *usage, int n_ids, bool id_optional)
{
	return simple_with(argc, argv, cmd, usage, n_ids, id_optional, NULL);
}

int cmd_hold(int argc, char **argv) { return simple(argc, argv, "hold", "[ID]", 1, true); }

/* `--machine-unmoved` is the operator's word that a controller which lost
 * its position, on a machine without homing, stands where the job stopped
 * (docs/recovery.md); pitmilld refuses such a resume without it. */
int cmd_resume(int argc, char **argv)
{
	bool unmoved = false;
	int n = 0;
	for (int i = 0; i < argc; i++) {
		if (i > 0 && !strcmp(argv[i], "--machine-unmoved"))
			unmoved = true;
		else
			argv[n++] = argv[i];
	}
	return simple_with(n, argv, "resume", "[--machine-unmoved] [ID]", 1, true,
			   json_pack("{s:b}", "machine_unmoved", unmoved));
}
int cmd_cancel(int argc, char **argv) { return simple(argc, argv, "cancel", "ID", 1, false); }
/* The plate cycle: a fresh plate is on the machine. */
int cmd_ready(int argc, char **argv) { return simple(argc, argv, "ready", "", 0, true); }
int cmd_approve(int argc, char **argv) { return simple(argc, argv, "approve", "ID", 1, false); }
int cmd_move(int argc, char **argv) { return simple(argc, argv, "move", "ID POSITION", 2, false); }

/* A command without arguments: options, the call, the reply. Returns -1
 * with the reply in *ret, else the exit status. */
static int call_without_args(int argc, char **argv, const char *cmd, common_opts_t *o, json_t **ret)
{
	int r = parse_common(argc, argv, "", o);
	if (r >= 0)
		return r;
	if (optind != argc)
		return usage_error(argv[0], "");
	return call(o, cmd, NULL, -1, ret);
}

static const char *str(const json_t *o, const char *key)
{
	const char *s = json_string_value(json_object_get(o, key));
	return s ? s : "";
}

static void progress_text(const json_t *progress, char *buf, size_t bufsz)
{
	json_t *fraction = json_object_get(progress, "fraction");
	if (fraction)
		snprintf(buf, bufsz, "%s %.0f%%", str(progress, "stage"), 100 * json_number_value(fraction));
	else
		snprintf(buf, bufsz, "%lld/%lld", (long long)json_integer_value(json_object_get(progress, "pits_done")),
			 (long long)json_integer_value(json_object_get(progress, "pits_total")));
}

/* "ETA 6:25" for a running job; "12-20 02:14, 1:02:03" (start, time on
 * the machine) for one that ran; "-" otherwise. */
static void time_text(const json_t *j, char *buf, size_t bufsz)
{
	json_t *eta = json_object_get(json_object_get(j, "progress"), "eta_seconds");
	json_int_t started = json_integer_value(json_object_get(j, "started_usec"));
	char t[24];
	if (eta && !strcmp(str(j, "state"), "running")) {
		format_duration(json_number_value(eta), t, sizeof t);
		snprintf(buf, bufsz, "ETA %s", t);
	} else if (started > 0) {
		time_t when = (time_t)(started / 1000000);
		struct tm tm;
		char day[16];
		strftime(day, sizeof day, "%m-%d %H:%M", localtime_r(&when, &tm));
		format_duration(json_number_value(json_object_get(j, "run_seconds")), t, sizeof t);
		snprintf(buf, bufsz, "%s, %s", day, t);
	} else
		snprintf(buf, bufsz, "-");
}

int cmd_jobs(int argc, char **argv)
{
	common_opts_t o;
	json_t *reply;
	int r = call_without_args(argc, argv, "jobs", &o, &reply);
	if (r >= 0)
		return r;
	if (o.json) {
		print_json(reply);
	} else {
		json_t *jobs = json_object_get(reply, "jobs"), *j;
		size_t i;
		printf("%-6s %-18s %-4s %-14s %-20s %s\n", "ID", "STATE", "POS", "PITS", "TIME", "NAME");
		json_array_foreach(jobs, i, j) {
			char pits[64], pos[24] = "-", when[48];
			time_text(j, when, sizeof when);
			progress_text(json_object_get(j, "progress"), pits, sizeof pits);
			json_int_t p = json_integer_value(json_object_get(j, "position"));
			if (p > 0)
				snprintf(pos, sizeof pos, "%lld", (long long)p);
			printf("%-6lld %-18s %-4s %-14s %-20s %s\n", (long long)json_integer_value(json_object_get(j, "id")),
			       str(j, "state"), pos, pits, when, str(j, "name"));
		}
	}
	json_decref(reply);
	return EXIT_OK;
}

/* The plan's numbers a person reads (--json has them all): the program's
 * estimate and how close the plate comes to the image. */
static void print_metrics(const json_t *metrics)
{
	json_t *est = json_object_get(metrics, "estimate"), *planner = json_object_get(metrics, "planner");
	if (json_is_object(est)) {
		char total[32];
		format_duration(json_number_value(json_object_get(est, "total_s")), total, sizeof total);
		printf("  program   %lld lines, %s: cutting %.0f s, travel %.0f s over %.0f mm\n",
		       (long long)json_integer_value(json_object_get(est, "program_lines")), total,
		       json_number_value(json_object_get(est, "cutting_s")), json_number_value(json_object_get(est, "travel_s")),
		       json_number_value(json_object_get(est, "travel_mm")));
	}
	if (json_is_object(planner))
		printf("  fit       rmse %.4f, ssim %.3f (seen from 1 m), pitch %.2f mm, %lld pits clamped\n",
		       json_number_value(json_object_get(planner, "rmse")),
		       json_number_value(json_object_get(planner, "ssim_eye_1")),
		       json_number_value(json_object_get(planner, "pitch")),
		       (long long)json_integer_value(json_object_get(planner, "clamped")));
}

int cmd_job(int argc, char **argv)
{
	common_opts_t o;
	int r = parse_common(argc, argv, "ID", &o);
	if (r >= 0)
		return r;
	if (argc - optind != 1)
		return usage_error(argv[0], "ID");
	json_int_t id;
	if ((r = parse_id(argv[optind], &id)) >= 0)
		return r;
	json_t *reply;
	if ((r = call(&o, "job", json_pack("{s:I}", "job", id), -1, &reply)) >= 0)
		return r;
	json_t *j = json_object_get(reply, "job");
	if (o.json) {
		print_json(reply);
	} else {
		char progress[64];
		progress_text(json_object_get(j, "progress"), progress, sizeof progress);
		json_t *params = json_object_get(j, "params");
		printf("job %lld%s%s\n  state     %s%s%s\n  progress  %s\n  params    material %s, size %s mm, %lld pits, "
		       "lambda %g, %s\n",
		       (long long)id, *str(j, "name") ? " " : "", str(j, "name"), str(j, "state"),
		       *str(j, "reason") ? ": " : "", str(j, "reason"), progress, str(params, "material"),
		       str(params, "size"), (long long)json_integer_value(json_object_get(params, "pits")),
		       json_number_value(json_object_get(params, "lambda")), str(params, "method"));
		double est = json_number_value(json_object_get(j, "estimate_seconds"));
		if (est > 0) {
			char t[32];
			format_duration(est, t, sizeof t);
			printf("  estimate  %s\n", t);
		}
		print_metrics(json_object_get(j, "metrics"));
	}
	json_decref(reply);
	return EXIT_OK;
}

static double number_at(const json_t *array, size_t i)
{
	return json_number_value(json_array_get(array, i));
}

static void print_machine(const json_t *m)
{
	printf("machine   %s%s%s\n", str(m, "state"), *str(m, "device") ? " on " : "", str(m, "device"));
	json_t *wpos = json_object_get(m, "wpos"), *mpos = json_object_get(m, "mpos");
	if (json_is_array(wpos) && json_is_array(mpos))
		printf("position  work X%.3f Y%.3f Z%.3f, machine X%.3f Y%.3f Z%.3f\n", number_at(wpos, 0),
		       number_at(wpos, 1), number_at(wpos, 2), number_at(mpos, 0), number_at(mpos, 1), number_at(mpos, 2));
	if (json_object_get(m, "feed"))
		printf("motion    feed %.0f mm/min, spindle %.0f rpm%s%s\n", json_number_value(json_object_get(m, "feed")),
		       json_number_value(json_object_get(m, "spindle")), *str(m, "request") ? "; doing: " : "",
		       str(m, "request"));
}

static void print_status(const json_t *s)
{
	json_t *m = json_object_get(s, "machine"), *q = json_object_get(s, "queue"), *j = json_object_get(s, "job");
	print_machine(m);
	if (json_is_object(j)) {
		char p[64];
		progress_text(json_object_get(j, "progress"), p, sizeof p);
		printf("job       %lld %s (%s pits)%s%s\n", (long long)json_integer_value(json_object_get(j, "id")),
		       str(j, "state"), p, *str(j, "reason") ? ": " : "", str(j, "reason"));
		json_t *eta = json_object_get(json_object_get(j, "progress"), "eta_seconds");
		if (eta) {
			char t[32];
			format_duration(json_number_value(eta), t, sizeof t);
			printf("eta       %s\n", t);
		}
	} else {
		printf("job       none\n");
	}
	json_t *planning = json_object_get(s, "planning");
	if (json_is_integer(planning))
		printf("planning  job %lld\n", (long long)json_integer_value(planning));
	printf("queue     %lld waiting%s%s%s\n", (long long)json_integer_value(json_object_get(q, "waiting")),
	       json_is_true(json_object_get(q, "paused")) ? ", paused: " : "", str(q, "reason"),
	       json_is_true(json_object_get(q, "autostart")) ? "" : " (autostart off)");
	json_int_t plate = json_integer_value(json_object_get(q, "plate_used_by"));
	if (plate)
		printf("plate     used by job %lld: load a fresh plate, then `pitmill ready`\n", (long long)plate);
	json_t *spindle = json_object_get(s, "spindle");
	if (json_is_object(spindle))
		printf("spindle   %s\n", str(spindle, "state"));
	if (*str(s, "next"))
		printf("next      %s\n", str(s, "next"));
}

static const char machine_usage[] =
	"unlock | home | goto [X..] [Y..] [Z..] | zero [X[..]] [Y[..]] [Z[..]] | probe | spindle on RPM | spindle off\n"
	"       | jog [--by] [--feed MM/MIN] X.. [Y..] [Z..] | jog --hold X+|X-|Y+|Y-|Z+|Z- ... | jog stop";

/* "X12.5" (or "x12.5") into the request; a bare letter only where `bare`
 * (zero: that axis becomes 0). */
static int axis_word(const char *word, bool bare, json_t *args)
{
	const char *axis = strchr("xyzXYZ", word[0]);
	if (!word[0] || !axis) {
		fprintf(stderr, "pitmill machine: '%s' is not an axis word; use X, Y or Z followed by mm (X10.5)\n", word);
		return EXIT_USAGE;
	}
	char key[2] = { "xyz"[(axis - "xyzXYZ") % 3], 0 };
	double v = 0;
	if (!word[1] && !bare) {
		fprintf(stderr, "pitmill machine: '%s' needs a position in mm (%s10.5)\n", word, word);
		return EXIT_USAGE;
	}
	if (word[1] && parse_real(word + 1, -1e4, 1e4, &v) < 0) {
		fprintf(stderr, "pitmill machine: '%s': '%s' is not a number of mm\n", word, word + 1);
		return EXIT_USAGE;
	}
	json_object_set_new(args, key, json_real(v));
	return -1;
}

/* "X+" / "Z-": a continuous jog's direction on an axis. */
static int direction_word(const char *word, json_t *args)
{
	const char *axis = word[0] ? strchr("xyzXYZ", word[0]) : NULL;
	if (!axis || (strcmp(word + 1, "+") && strcmp(word + 1, "-"))) {
		fprintf(stderr, "pitmill machine jog --hold: '%s' is not a direction; use X+, X-, Y+, Y-, Z+ or Z-\n", word);
		return EXIT_USAGE;
	}
	char key[2] = { "xyz"[(axis - "xyzXYZ") % 3], 0 };
	json_object_set_new(args, key, json_real(word[1] == '+' ? 1 : -1));
	return -1;
}

/* A continuous jog runs while this connection is open: until Enter, the
 * end of stdin or Ctrl-C, then jog_stop (a lost connection stops it too). */
static int hold_jog(const common_opts_t *o, json_t *args)
{
	daemon_conn_t c;
	int r = daemon_conn_open(&c, o->socket);
	if (r != 0)
		return json_decref(args), r;
	json_t *reply;
	r = daemon_conn_call(&c, "machine", args, -1, &reply);
	if (r < 0 || !json_is_true(json_object_get(reply, "ok"))) {
		r = r < 0 ? daemon_conn_report_lost(r, "machine") : daemon_conn_report_error(reply);
		json_decref(reply);
		daemon_conn_close(&c);
		return r;
	}
	json_decref(reply);
	catch_interrupts();
	if (!o->json)
		fprintf(stderr, "jogging; Enter (or Ctrl-C) stops\n");
	for (int ch; !interrupted && (ch = getchar()) != EOF && ch != '\n';)
		;
	r = daemon_conn_call(&c, "machine", json_pack("{s:s}", "action", "jog_stop"), -1, &reply);
	daemon_conn_close(&c);
	if (r < 0 || !json_is_true(json_object_get(reply, "ok"))) {
		r = r < 0 ? daemon_conn_report_lost(r, "machine") : daemon_conn_report_error(reply);
		json_decref(reply);
		return r;
	}
	if (o->json)
		print_json(reply);
	else
		print_machine(json_object_get(reply, "machine"));
	json_decref(reply);
	return EXIT_OK;
}

/* pitmill machine ACTION ...: answered once the controller has confirmed it. */
int cmd_machine(int argc, char **argv)
{
	/* The jog's own flags first: parse_common knows only the common ones. */
	bool by = false, hold = false;
	const char *feed = NULL;
	int n = 0;
	for (int i = 0; i < argc; i++) {
		if (i > 0 && !strcmp(argv[i], "--by"))
			by = true;
		else if (i > 0 && !strcmp(argv[i], "--hold"))
			hold = true;
		else if (i > 0 && !strcmp(argv[i], "--feed") && i + 1 < argc)
			feed = argv[++i];
		else
			argv[n++] = argv[i];
	}
	argc = n;
	common_opts_t o;
	int r = parse_common(argc, argv, machine_usage, &o);
	if (r >= 0)
		return r;
	if (optind >= argc)
		return usage_error(argv[0], machine_usage);
	const char *action = argv[optind++];
	if ((by || hold || feed) && strcmp(action, "jog"))
		return usage_error(argv[0], machine_usage);
	if (!strcmp(action, "jog") && optind < argc && !strcmp(argv[optind], "stop") && argc - optind == 1) {
		action = "jog_stop";
		optind++;
	}
	json_t *args = json_pack("{s:s}", "action", action);
	if (!strcmp(action, "jog") && !hold) {
		json_object_set_new(args, "relative", json_boolean(by));
		for (; optind < argc; optind++)
			if ((r = axis_word(argv[optind], false, args)) >= 0)
				return json_decref(args), r;
	} else if (!strcmp(action, "jog")) {
		json_object_set_new(args, "continuous", json_true());
		for (; optind < argc; optind++)
			if ((r = direction_word(argv[optind], args)) >= 0)
				return json_decref(args), r;
	}
	double feed_mm;
	if (feed && parse_real(feed, 1, 50000, &feed_mm) < 0) {
		fprintf(stderr, "pitmill machine jog: --feed '%s' is not a feed in mm/min (1 to 50000)\n", feed);
		return json_decref(args), EXIT_USAGE;
	}
	if (feed)
		json_object_set_new(args, "feed", json_real(feed_mm));
	if (hold)
		return hold_jog(&o, args);
	if (!strcmp(action, "jog") || !strcmp(action, "jog_stop")) {
		/* the members are set */
	} else if (!strcmp(action, "goto") || !strcmp(action, "zero")) {
		for (; optind < argc; optind++)
			if ((r = axis_word(argv[optind], !strcmp(action, "zero"), args)) >= 0)
				return json_decref(args), r;
	} else if (!strcmp(action, "spindle")) {
		bool on = optind < argc && !strcmp(argv[optind], "on");
		if (optind >= argc || (!on && strcmp(argv[optind], "off")) || argc - optind != (on ? 2 : 1))
			return json_decref(args), usage_error(argv[0], machine_usage);
		json_object_set_new(args, "on", json_boolean(on));
		double rpm;
		if (on && parse_real(argv[optind + 1], 1, 1e6, &rpm) < 0) {
			fprintf(stderr, "pitmill machine spindle on: '%s' is not a speed in rpm\n", argv[optind + 1]);
			return json_decref(args), EXIT_USAGE;
		}
		if (on)
			json_object_set_new(args, "rpm", json_real(rpm));
	} else if (optind != argc)
		return json_decref(args), usage_error(argv[0], machine_usage);
	json_t *reply;
	if ((r = call(&o, "machine", args, -1, &reply)) >= 0)
		return r;
	if (o.json)
		print_json(reply);
	else {
		printf("machine %s: done\n", strcmp(action, "jog_stop") ? action : "jog stop");
		print_machine(json_object_get(reply, "machine"));
	}
	json_decref(reply);
	return EXIT_OK;
}

int cmd_status(int argc, char **argv)
{
	common_opts_t o;
	json_t *reply;
	int r = call_without_args(argc, argv, "status", &o, &reply);
	if (r >= 0)
		return r;
	if (o.json)
		print_json(reply);
	else
		print_status(reply);
	json_decref(reply);
	return EXIT_OK;
}

/* Every watch line starts with the local time: a night's log reads back. */
static void print_event(const json_t *ev)
{
	const char *name = str(ev, "event");
	json_t *job = json_object_get(ev, "job");
	char when[32];
	time_t now = time(NULL);
	struct tm tm;
	strftime(when, sizeof when, "%Y-%m-%d %H:%M:%S", localtime_r(&now, &tm));
	printf("%s  ", when);
	if (!strcmp(name, "job")) {
		printf("job %lld: %s%s%s\n", (long long)json_integer_value(json_object_get(job, "id")), str(job, "state"),
		       *str(job, "reason") ? ": " : "", str(job, "reason"));
	} else if (!strcmp(name, "progress")) {
		char p[64], eta[48] = "";
		json_t *progress = json_object_get(ev, "progress");
		progress_text(progress, p, sizeof p);
		json_t *eta_s = json_object_get(progress, "eta_seconds");
		if (eta_s) {
			char t[32];
			format_duration(json_number_value(eta_s), t, sizeof t);
			snprintf(eta, sizeof eta, "  ETA %s", t);
		}
		printf("job %lld: %s %s%s\n", (long long)json_integer_value(job), str(ev, "state"), p, eta);
	} else {
		char *s = json_dumps(ev, JSON_COMPACT);
		printf("%s: %s\n", name, s ? s : "");
		free(s);
	}
	fflush(stdout);
}

/* Whether waiting for the job can end: it finished, or it waits for a
 * person (stopped, awaiting approval), or it is planned and there is no
 * machine to cut it. */
static bool wait_is_over(const char *state, bool no_machine)
{
	return !strcmp(state, "completed") || !strcmp(state, "failed") || !strcmp(state, "cancelled") ||
	       !strcmp(state, "stopped") || !strcmp(state, "awaiting_approval") ||
	       (no_machine && !strcmp(state, "planned"));
}

/* A wait for a job exits 0 only when it completed: a script that loops
 * on the status learns why it did not (pitmill(1), EXIT STATUS). */
static int exit_status_of(const char *state)
{
	static const struct {
		const char *state;
		int status;
	} map[] = {
		{ "completed", EXIT_OK },	  { "failed", EXIT_JOB_FAILED },
		{ "stopped", EXIT_JOB_STOPPED },  { "cancelled", EXIT_JOB_CANCELLED },
	};
	for (size_t i = 0; i < ARRAY_SIZE(map); i++)
		if (!strcmp(state, map[i].state))
			return map[i].status;
	return EXIT_JOB_WAITING;
}

/* Follows events until the job (0 = none: forever) settles (wait_is_over)
 * or the user interrupts. Returns the exit status. */
static int follow(daemon_conn_t *c, const common_opts_t *o, json_int_t job_id, const json_t *job_now,
		  bool no_machine)
{
	progress_bar_t bar;
	progress_init(&bar, !o->json);
	bool quiet_bar = o->json || !job_id;
	char final[32] = "", reason[256] = "";
	const char *job_state = str(job_now, "state");
	if (job_now && wait_is_over(job_state, no_machine)) {
		snprintf(final, sizeof final, "%s", job_state);
		snprintf(reason, sizeof reason, "%s", str(job_now, "reason"));
	}
	while (!final[0] && !interrupted) {
		json_t *ev;
		int r = daemon_conn_next_event(c, -1, &ev);
		if (r == -EINTR)
			continue;
		if (r < 0) {
			progress_finish(&bar);
			return daemon_conn_report_lost(r, "watch");
		}
		if (o->json) {
			print_json(ev);
		} else if (!job_id) {
			print_event(ev);
		}
		const char *name = str(ev, "event");
		json_t *job = json_object_get(ev, "job");
		if (job_id && !strcmp(name, "job") && json_integer_value(json_object_get(job, "id")) == job_id) {
			const char *state = str(job, "state");
			if (wait_is_over(state, no_machine)) {
				snprintf(final, sizeof final, "%s", state);
				snprintf(reason, sizeof reason, "%s", str(job, "reason"));
			}
			if (!quiet_bar && !final[0])
				progress_draw(&bar, (unsigned)job_id, state, json_object_get(ev, "progress"));
		} else if (job_id && !strcmp(name, "progress") && json_integer_value(job) == job_id && !quiet_bar) {
			progress_draw(&bar, (unsigned)job_id, str(ev, "state"), json_object_get(ev, "progress"));
		}
		json_decref(ev);
	}
	progress_finish(&bar);
	if (final[0] && job_id && !o->json)
		printf("job %lld: %s%s%s\n", (long long)job_id, final, reason[0] ? ": " : "", reason);
	if (interrupted && !final[0]) {
		if (job_id)
			fprintf(stderr, "pitmill: stopped waiting; the job goes on in pitmilld\n");
		return EXIT_INTERRUPTED;
	}
	return job_id ? exit_status_of(final) : EXIT_OK;
}

int cmd_watch(int argc, char **argv)
{
	common_opts_t o;
	int r = parse_common(argc, argv, "[ID]", &o);
	if (r >= 0)
		return r;
	if (argc - optind > 1)
		return usage_error(argv[0], "[ID]");
	json_int_t id = 0;
	if (optind < argc && (r = parse_id(argv[optind], &id)) >= 0)
		return r;
	daemon_conn_t c;
	if ((r = daemon_conn_open(&c, o.socket)) != 0)
		return r;
	catch_interrupts();
	json_t *reply;
	r = daemon_conn_call(&c, "watch", NULL, -1, &reply);
	if (r < 0 || !json_is_true(json_object_get(reply, "ok"))) {
		r = r < 0 ? daemon_conn_report_lost(r, "watch") : daemon_conn_report_error(reply);
		json_decref(reply);
		daemon_conn_close(&c);
		return r;
	}
	if (o.json)
		print_json(reply);
	else if (!id)
		print_status(json_object_get(reply, "status"));
	json_decref(reply);
	if (!id) {
		r = follow(&c, &o, 0, NULL, false);
		daemon_conn_close(&c);
		return r == EXIT_INTERRUPTED ? EXIT_OK : r;
	}
	/* One job, as `submit --wait` follows it: its exit status says how it ended. */
	r = daemon_conn_call(&c, "job", json_pack("{s:I}", "job", id), -1, &reply);
	if (r >= 0 && !json_is_true(json_object_get(reply, "ok")))
		r = daemon_conn_report_error(reply);
	else
		r = r < 0 ? daemon_conn_report_lost(r, "job") : follow(&c, &o, id, json_object_get(reply, "job"), false);
	json_decref(reply);
	daemon_conn_close(&c);
	return r;
}

/* A job submitted to a paused queue, or behind a used plate, waits for a
 * person: the wait says so at once, with what to run. */
static void say_what_it_waits_for(daemon_conn_t *c)
{
	json_t *reply;
	if (daemon_conn_call(c, "status", NULL, -1, &reply) < 0)
		return;
	json_t *q = json_object_get(reply, "queue");
	if (json_is_true(json_object_get(q, "paused")) || json_integer_value(json_object_get(q, "plate_used_by")))
		fprintf(stderr, "pitmill: the job waits: %s\n", str(reply, "next"));
	json_decref(reply);
}

static const char submit_usage[] =
	"IMAGE [--name NAME] [--material M] [--size WxH] [--pits N] [--lambda L] [--method hex|paper|ccpd] [--seed S] "
	"[plan options] [--inline] [--wait]";

static void print_submit_help(void)
{
	printf("usage: pitmill submit %s\n\nplan options, as for `pitmill plan` (the daemon plans with them):\n",
	       submit_usage);
	for (size_t i = 0; i < PLAN_OPT__COUNT; i++)
		printf("  --%-16s %s\n", plan_option_specs[i].name, plan_option_specs[i].help);
}

/* One of `pitmill plan`'s options into the submit's "options" object, typed
 * as the protocol wants it (numbers as numbers, words as strings). */
static int add_plan_option(json_t *args, plan_option_id_t id, const char *text)
{
	const plan_option_spec_t *spec = &plan_option_specs[id];
	char why[256];
	double v;
	if (plan_option_parse(spec, text, &v, why, sizeof why) < 0)
		return cli_error("submit", EXIT_USAGE, "--%s: %s", spec->name, why), -EINVAL;
	json_t *options = json_object_get(args, "options");
	if (!options)
		json_object_set_new(args, "options", options = json_object());
	json_object_set_new(options, spec->json_name,
			    spec->kind == PLAN_OPT_WORD    ? json_string(text)
			    : spec->kind == PLAN_OPT_WHOLE ? json_integer((json_int_t)v)
							   : json_real(v));
	return 0;
}

int cmd_submit(int argc, char **argv)
{
	static const struct option base_options[] = {
		COMMON_OPTIONS,
		{ "wait", no_argument, NULL, OPT_WAIT },
		{ "name", required_argument, NULL, OPT_NAME },
		{ "inline", no_argument, NULL, OPT_INLINE },
		{ "material", required_argument, NULL, OPT_PARAM },
		{ "size", required_argument, NULL, OPT_PARAM },
		{ "pits", required_argument, NULL, OPT_PARAM },
		{ "lambda", required_argument, NULL, OPT_PARAM },
		{ "method", required_argument, NULL, OPT_PARAM },
		{ "seed", required_argument, NULL, OPT_PARAM },
	};
	/* the base options, then every shared plan option, then the end */
	struct option options[ARRAY_SIZE(base_options) + PLAN_OPT__COUNT + 1] = { { 0 } };
	memcpy(options, base_options, sizeof base_options);
	for (size_t i = 0; i < PLAN_OPT__COUNT; i++)
		options[ARRAY_SIZE(base_options) + i] =
			(struct option){ plan_option_specs[i].name, required_argument, NULL, OPT_PLAN + (int)i };
	common_opts_t o = { 0 };
	bool wait = false, inline_image = false, no_machine = false;
	json_t *args = json_object();
	optind = 1;
	int idx;
	for (int c; (c = getopt_long(argc, argv, "h", options, &idx)) != -1;) {
		if (c >= OPT_PLAN && c < OPT_PLAN + PLAN_OPT__COUNT) {
			if (add_plan_option(args, (plan_option_id_t)(c - OPT_PLAN), optarg) < 0) {
				json_decref(args);
				return EXIT_USAGE;
			}
			continue;
		}
		switch (c) {
		case OPT_SOCKET: o.socket = optarg; break;
		case OPT_JSON: o.json = true; break;
		case OPT_WAIT: wait = true; break;
		case OPT_INLINE: inline_image = true; break;
		case OPT_NAME: json_object_set_new(args, "name", json_string(optarg)); break;
		case OPT_PARAM: {
			/* Checked here with the daemon's own parser for a quick, local
			 * message; the daemon checks again. */
			job_params_t p;
			char err[256];
			params_defaults(&p);
			if (params_set(&p, options[idx].name, optarg, err, sizeof err) < 0) {
				fprintf(stderr, "pitmill: --%s\n", err);
				json_decref(args);
				return EXIT_USAGE;
			}
			json_object_set_new(args, options[idx].name, params_member_json(&p, options[idx].name));
			break;
		}
		case 'h':
			print_submit_help();
			json_decref(args);
			return EXIT_OK;
		default:
			json_decref(args);
			return usage_error("submit", submit_usage);
		}
	}
	if (argc - optind != 1) {
		json_decref(args);
		return usage_error("submit", submit_usage);
	}
	const char *path = argv[optind];
	_cleanup_close_ int fd = open(path, O_RDONLY | O_CLOEXEC);
	if (fd < 0) {
		fprintf(stderr, "pitmill: cannot open %s: %s\n", path, strerror(errno));
		json_decref(args);
		return EXIT_FAILED;
	}
	if (!json_object_get(args, "name")) {
		const char *base = strrchr(path, '/');
		json_object_set_new(args, "name", json_string(base ? base + 1 : path));
	}
	if (inline_image) {
		_cleanup_free_ char *data = NULL, *b64 = NULL;
		size_t len;
		int r = read_fd_full(fd, 1u << 30, &data, &len);
		if (r < 0 || base64_encode(data, len, &b64, NULL) < 0) {
			fprintf(stderr, "pitmill: cannot read %s: %s\n", path, strerror(r < 0 ? -r : ENOMEM));
			json_decref(args);
			return EXIT_FAILED;
		}
		json_object_set_new(args, "image_base64", json_string(b64));
	} else {
		json_object_set_new(args, "image_fd", json_true());
	}

	daemon_conn_t c;
	int r = daemon_conn_open(&c, o.socket);
	if (r != 0) {
		json_decref(args);
		return r;
	}
	json_t *reply = NULL;
	if (wait) {
		/* Subscribe before submitting so no state change is missed. */
		r = daemon_conn_call(&c, "watch", NULL, -1, &reply);
		if (r >= 0 && !json_is_true(json_object_get(reply, "ok"))) {
			r = daemon_conn_report_error(reply);
			json_decref(reply);
			json_decref(args);
			daemon_conn_close(&c);
			return r;
		}
		json_t *machine = json_object_get(json_object_get(json_object_get(reply, "status"), "machine"), "driver");
		no_machine = !json_is_string(machine) || !strcmp(json_string_value(machine), "none");
		json_decref(reply);
		reply = NULL;
	}
	if (r >= 0)
		r = daemon_conn_call(&c, "submit", args, inline_image ? -1 : fd, &reply);
	else
		json_decref(args);
	if (r < 0) {
		daemon_conn_close(&c);
		return daemon_conn_report_lost(r, "submit");
	}
	if (!json_is_true(json_object_get(reply, "ok"))) {
		if (o.json)
			print_json(reply);
		r = daemon_conn_report_error(reply);
		json_decref(reply);
		daemon_conn_close(&c);
		return r;
	}
	json_int_t id = json_integer_value(json_object_get(reply, "job"));
	if (o.json)
		print_json(reply);
	else
		printf("job %lld submitted\n", (long long)id);
	json_decref(reply);
	reply = NULL;
	if (!wait) {
		daemon_conn_close(&c);
		return EXIT_OK;
	}
	fflush(stdout);
	catch_interrupts();
	say_what_it_waits_for(&c);
	/* The job may have moved on before the reply: ask where it is now; later
	 * events on this connection come after this answer. */
	r = daemon_conn_call(&c, "job", json_pack("{s:I}", "job", id), -1, &reply);
	r = r < 0 ? daemon_conn_report_lost(r, "job") : follow(&c, &o, id, json_object_get(reply, "job"), no_machine);
	json_decref(reply);
	daemon_conn_close(&c);
	return r;
}

int cmd_preview(int argc, char **argv)
{
	static const struct option options[] = { COMMON_OPTIONS, { "output", required_argument, NULL, 'o' }, { 0 } };
	common_opts_t o = { 0 };
	const char *out = NULL;
	optind = 1;
	for (int c; (c = getopt_long(argc, argv, "ho:", options, NULL)) != -1;) {
		if (c == OPT_SOCKET)
			o.socket = optarg;
		else if (c == OPT_JSON)
			o.json = true;
		else if (c == 'o')
			out = optarg;
		else if (c == 'h') {
			printf("usage: pitmill preview ID -o P.png\n");
			return EXIT_OK;
		} else
			return usage_error("preview", "ID -o P.png");
	}
	if (argc - optind != 1 || (!out && !o.json))
		return usage_error("preview", "ID -o P.png");
	json_int_t id;
	int r = parse_id(argv[optind], &id);
	if (r >= 0)
		return r;
	json_t *reply;
	if ((r = call(&o, "preview", json_pack("{s:I}", "job", id), -1, &reply)) >= 0)
		return r;
	const char *b64 = str(reply, "png_base64");
	_cleanup_free_ void *png = NULL;
	size_t len, bad;
	static const unsigned char png_signature[8] = { 0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n' };
	if (base64_decode(b64, strlen(b64), &png, &len, &bad) < 0 || len < sizeof png_signature ||
	    memcmp(png, png_signature, sizeof png_signature)) {
		fprintf(stderr, "pitmill: the daemon's reply holds no PNG preview (png_base64 is missing, empty, not "
			"base64 or not a PNG); nothing written\n");
		json_decref(reply);
		return EXIT_FAILED;
	}
	if (out) {
		r = write_file_atomic(out, png, len, 0644);
		if (r < 0) {
			fprintf(stderr, "pitmill: cannot write %s: %s\n", out, strerror(-r));
			json_decref(reply);
			return EXIT_FAILED;
		}
	}
	if (o.json)
		print_json(reply);
	else
		printf("preview of job %lld: %zu bytes written to %s\n", (long long)id, len, out);
	json_decref(reply);
	return EXIT_OK;
}
