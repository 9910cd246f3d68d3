/*
 * test_mill.c — the GRBL driver against pitmill-sim, both real: every test
 * starts build/pitmill-sim as a process on its own pseudo-terminal and drives
 * it through drivers/mill.h on a poll() loop, like `pitmill send` does.
 *
 * Programs are written here (a grid of pits: rapid over, plunge, rise), so
 * the plan is known exactly and the simulator's pit log can be compared with
 * it: positions, depths and order. Time bounds are generous and only stop a
 * broken test from hanging; nothing asserts how fast anything was.
 */
#include "drivers/mill.h"
#include "tests/harness.h"

#include "common/fileio.h"
#include "common/macro.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

/* ---------------------------------------------------------------- the simulator */

struct sim {
	pid_t pid;
	char tty[256], pits[512], stats[512];
};

static int sim_start(struct sim *s, const char *speed, const char *const *extra)
{
	const char *dir = harness_tmpdir();
	static int serial;
	serial++;
	snprintf(s->pits, sizeof s->pits, "%s/pits-%d.txt", dir, serial);
	snprintf(s->stats, sizeof s->stats, "%s/stats-%d.txt", dir, serial);
	char prog[512];
	snprintf(prog, sizeof prog, "%s/pitmill-sim", harness_build_dir());
	const char *argv[32] = { prog, "--speed", speed, "--pit-log", s->pits, "--stats", s->stats };
	int argc = 7;
	for (; extra && *extra && argc < 30; extra++)
		argv[argc++] = *extra;
	argv[argc] = NULL;
	int p[2];
	if (pipe(p) < 0)
		return -errno;
	s->pid = fork();
	if (s->pid < 0)
		return -errno;
	if (s->pid == 0) {
		dup2(p[1], STDOUT_FILENO);
		close(p[0]);
		close(p[1]);
		execv(prog, (char **)argv);
		_exit(127);
	}
	close(p[1]);
	struct pollfd pfd = { .fd = p[0], .events = POLLIN };
	size_t n = 0;
	while (n < sizeof s->tty - 1 && poll(&pfd, 1, 5000) == 1) {
		ssize_t r = read(p[0], s->tty + n, 1);
		if (r <= 0 || s->tty[n] == '\n')
			break;
		n++;
	}
	s->tty[n] = 0;
	close(p[0]);
	return n ? 0 : -EIO;
}

/* pitmill-sim at 100x keeping its settings (and, with homing, $22 = 1) in a
 * state file in the test's scratch directory, whose path goes into `state`. */
static int sim_start_stateful(struct sim *s, bool homing, char *state, size_t statesz)
{
	snprintf(state, statesz, "%s/grbl.state", harness_tmpdir());
	const char *const flags[] = { "--homing", "--state", state, NULL };
	return sim_start(s, "100", homing ? flags : flags + 1);
}

/* Stops the simulator (SIGTERM: it writes its stats and exits). */
static void sim_stop(struct sim *s)
{
	if (s->pid <= 0)
		return;
	kill(s->pid, SIGTERM);
	int status;
	waitpid(s->pid, &status, 0);
	s->pid = 0;
}

static double sim_stat(const struct sim *s, const char *key)
{
	_cleanup_free_ char *text = NULL;
	if (read_file_full(s->stats, 1 << 16, &text, NULL) < 0)
		return -1;
	size_t n = strlen(key);
	for (char *line = text; line && *line; line = strchr(line, '\n') ? strchr(line, '\n') + 1 : NULL)
		if (!strncmp(line, key, n) && line[n] == ' ')
			return atof(line + n + 1);
	return -1;
}

/* Reads the pit log: x y z per line. */
static size_t read_pits(const char *path, double (*pits)[3], size_t max)
{
	_cleanup_fclose_ FILE *f = fopen(path, "re");
	size_t n = 0;
	double t;
	while (f && n < max && fscanf(f, "%lf %lf %lf %lf", &pits[n][0], &pits[n][1], &pits[n][2], &t) == 4)
		n++;
	return n;
}

/* ---------------------------------------------------------------- programs */

struct program {
	char **lines;
	size_t n;
	double (*pits)[3];
	size_t n_pits;
	size_t *rise_line;       /* the line that lifts the tool out of pit i */
};

static void add_line(struct program *p, size_t *cap, const char *fmt, ...) _printf_(3, 4);
static void add_line(struct program *p, size_t *cap, const char *fmt, ...)
{
	if (p->n == *cap) {
		*cap = *cap ? *cap * 2 : 256;
		p->lines = realloc(p->lines, *cap * sizeof *p->lines);
	}
	va_list ap;
	va_start(ap, fmt);
	if (vasprintf(&p->lines[p->n], fmt, ap) < 0)
		abort();
	va_end(ap);
	p->n++;
}

/* A serpentine grid of pits with pseudo-random depths. */
static void make_program(struct program *p, size_t n_pits, unsigned seed)
{
	size_t cap = 0;
	*p = (struct program){ .pits = calloc(n_pits, sizeof *p->pits), .rise_line = calloc(n_pits, sizeof(size_t)) };
	add_line(p, &cap, "G21 G90 G94 (pit program)");
	add_line(p, &cap, "M3 S12000");
	add_line(p, &cap, "G0 Z2");
	size_t cols = 45;
	for (size_t i = 0; i < n_pits; i++) {
		size_t row = i / cols, col = i % cols;
		if (row % 2)
			col = cols - 1 - col;
		double x = 2 + 1.2 * (double)col, y = 2 + 1.2 * (double)row;
		seed = seed * 1103515245u + 12345u;
		double z = -(0.05 + (double)((seed >> 8) % 750) / 1000.0);
		p->pits[i][0] = x;
		p->pits[i][1] = y;
		p->pits[i][2] = z;
		add_line(p, &cap, "G0 X%.3f Y%.3f", x, y);
		add_line(p, &cap, "G1 Z%.3f F400", z);
		p->rise_line[i] = p->n;
		add_line(p, &cap, "G0 Z1");
	}
	add_line(p, &cap, "G0 Z5");
	add_line(p, &cap, "M5");
	add_line(p, &cap, "M2");
	p->n_pits = n_pits;
}

static void free_program(struct program *p)
{
	for (size_t i = 0; i < p->n; i++)
		free(p->lines[i]);
	free(p->lines);
	free(p->pits);
	free(p->rise_line);
}

/* Expects the pit log to equal the plan: same pits, same order, same depths. */
static void expect_pits_equal_plan(const struct sim *s, const struct program *p)
{
	double (*got)[3] = calloc(p->n_pits + 16, sizeof *got);
	size_t n = read_pits(s->pits, got, p->n_pits + 16);
	EXPECT_INT_EQ(n, p->n_pits);
	size_t bad = 0;
	for (size_t i = 0; i < MIN(n, p->n_pits); i++)
		for (int k = 0; k < 3; k++)
			if (fabs(got[i][k] - p->pits[i][k]) > 0.0015) {
				if (bad++ < 5)
					harness_fail(__FILE__, __LINE__, "pit %zu axis %d: logged %.4f, planned %.4f", i, k,
						     got[i][k], p->pits[i][k]);
			}
	EXPECT_INT_EQ(bad, 0);
	free(got);
}

/* ---------------------------------------------------------------- the driver loop */

struct run;
typedef void (*hook_fn)(struct run *r, const mill_event_t *ev);

struct run {
	mill_t *m;
	const struct program *prog;
	const struct sim *sim;
	unsigned count[16];
	char text[16][512];
	mill_event_t last[16];
	hook_fn hook;
	bool start_on_connect;
	int start_result;
	void *data;
};

static void on_event(void *userdata, const mill_event_t *ev)
{
	struct run *r = userdata;
	r->count[ev->kind]++;
	r->last[ev->kind] = *ev;
	snprintf(r->text[ev->kind], sizeof r->text[0], "%s", ev->text);
	r->last[ev->kind].text = r->text[ev->kind];
	if (ev->kind == MILL_EVENT_CONNECTED && r->start_on_connect && r->prog)
		r->start_result = mill_start(r->m, (const char *const *)r->prog->lines, r->prog->n);
	if (r->hook)
		r->hook(r, ev);
}

static uint64_t mono_usec(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000u + (uint64_t)ts.tv_nsec / 1000u;
}

/* Runs the driver until `kind` has happened `times` times in all, or the
 * bound passes (then false). kind < 0: just run for the bound. */
static bool run_until(struct run *r, int kind, unsigned times, double bound_s)
{
	uint64_t end = mono_usec() + (uint64_t)(bound_s * 1e6);
	while (kind < 0 || r->count[kind] < times) {
		uint64_t now = mono_usec();
		if (now >= end)
			return kind < 0;
		mill_poll_once(r->m, -1, (int)MIN((end - now) / 1000, 100u));
	}
	return true;
}

/* Opens the driver on the simulator's port, or adopts `adopt_fd` (an
 * already open port, as the daemon takes one from systemd's fd store). */
static int open_driver_on(struct run *r, const struct sim *s, mill_stream_protocol_t protocol, bool check_first,
			  int adopt_fd)
{
	mill_config_t cfg;
	mill_config_defaults(&cfg);
	cfg.device = s->tty;
	cfg.fd = adopt_fd;
	cfg.protocol = protocol;
	cfg.check_first = check_first;
	cfg.stall_timeout_ms = 500;
	cfg.connect_timeout_ms = 1000;
	r->sim = s;
	return mill_open(&cfg, on_event, r, &r->m);
}

static int open_driver(struct run *r, const struct sim *s, mill_stream_protocol_t protocol, bool check_first)
{
	return open_driver_on(r, s, protocol, check_first, -1);
}

/* Starts a simulator and a connected driver streaming `prog`. */
static bool start_job(struct run *r, struct sim *s, const struct program *prog, const char *speed,
		      const char *const *extra, mill_stream_protocol_t protocol, bool check_first)
{
	if (sim_start(s, speed, extra) < 0) {
		harness_fail(__FILE__, __LINE__, "cannot start pitmill-sim");
		return false;
	}
	r->prog = prog;
	r->start_on_connect = true;
	if (open_driver(r, s, protocol, check_first) < 0) {
		harness_fail(__FILE__, __LINE__, "cannot open %s", s->tty);
		return false;
	}
	if (!run_until(r, MILL_EVENT_CONNECTED, 1, 10)) {
		harness_fail(__FILE__, __LINE__, "no CONNECTED event");
		return false;
	}
	EXPECT_INT_EQ(r->start_result, 0);
	return r->start_result == 0;
}

static void finish(struct run *r, struct sim *s)
{
	if (r->m)
		mill_close(r->m);
	r->m = NULL;
	sim_stop(s);
}

/* ---------------------------------------------------------------- tests */

struct progress_check {
	bool saw_partial;
	size_t violations;
};

/* Progress must never run ahead of the machine: if the line that lifts the
 * tool out of pit i counts as executed, the simulator has logged pit i. */
static void check_progress(struct run *r, const mill_event_t *ev)
{
	struct progress_check *pc = r->data;
	if (ev->kind != MILL_EVENT_PROGRESS)
		return;
	if (ev->lines_executed > 0 && ev->lines_executed < r->prog->n)
		pc->saw_partial = true;
	size_t implied = 0;
	while (implied < r->prog->n_pits && r->prog->rise_line[implied] < ev->lines_executed)
		implied++;
	double (*got)[3] = calloc(r->prog->n_pits + 1, sizeof *got);
	size_t logged = read_pits(r->sim->pits, got, r->prog->n_pits + 1);
	free(got);
	if (logged < implied && pc->violations++ < 3)
		harness_fail(__FILE__, __LINE__, "%zu lines reported executed imply %zu pits, the machine has drilled %zu",
			     ev->lines_executed, implied, logged);
}

TEST(stream_2000_pits_pit_log_equals_plan)
{
	struct program prog;
	make_program(&prog, 2000, 7);
	struct sim s = { 0 };
	struct run r = { .hook = check_progress };
	struct progress_check pc = { 0 };
	r.data = &pc;
	if (start_job(&r, &s, &prog, "200", NULL, MILL_STREAM_COUNTING, true)) {
		const mill_info_t *info = mill_info(r.m);
		EXPECT_INT_EQ(info->planner_blocks, 15);
		EXPECT_INT_EQ(info->rx_buffer, 128);
		EXPECT_NEAR(info->max_rate[0], 3000, 1e-9);
		EXPECT_NEAR(info->accel[2], 100, 1e-9);
		EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 90));
		EXPECT_INT_EQ(r.count[MILL_EVENT_CHECK_DONE], 1);
		EXPECT_INT_EQ(r.last[MILL_EVENT_CHECK_DONE].code, 0);
		EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
		EXPECT_INT_EQ(r.count[MILL_EVENT_RESET], 0);
		EXPECT_INT_EQ(r.last[MILL_EVENT_DONE].lines_executed, prog.n);
		EXPECT(pc.saw_partial);
		EXPECT_INT_EQ(pc.violations, 0);
	}
	finish(&r, &s);
	expect_pits_equal_plan(&s, &prog);
	EXPECT_NEAR(sim_stat(&s, "overflow_bytes"), 0, 0);
	EXPECT_NEAR(sim_stat(&s, "errors"), 0, 0);
	free_program(&prog);
}

struct holds {
	size_t at[10];
	int next;
	bool holding, seen_hold;
	double p0[3], v0;
	double a_min;
	int moving, checked;
	double worst_excess;
};

static void hold_hook(struct run *r, const mill_event_t *ev)
{
	struct holds *h = r->data;
	if (ev->kind == MILL_EVENT_PROGRESS && !h->holding && h->next < 10 && ev->lines_executed >= h->at[h->next]) {
		h->holding = true;
		h->seen_hold = false;
		h->next++;
		EXPECT_OK(mill_hold(r->m));
		return;
	}
	if (ev->kind != MILL_EVENT_STATE || !h->holding || ev->status.state != MILL_HOLD)
		return;
	if (!h->seen_hold) {
		/* the report that answered the '?' sent with the '!' */
		h->seen_hold = true;
		memcpy(h->p0, ev->status.mpos, sizeof h->p0);
		h->v0 = ev->status.feed / 60;
	}
	if (!ev->status.hold_complete)
		return;
	double d = 0;
	for (int k = 0; k < 3; k++)
		d += (ev->status.mpos[k] - h->p0[k]) * (ev->status.mpos[k] - h->p0[k]);
	d = sqrt(d);
	double limit = h->v0 * h->v0 / (2 * h->a_min) + 0.05;
	EXPECT_LE(d, limit);
	h->worst_excess = MAX(h->worst_excess, d - limit);
	h->moving += h->v0 > 0;
	h->checked++;
	h->holding = false;
	EXPECT_OK(mill_resume(r->m));
}

TEST(hold_at_ten_points_stops_within_braking_distance_and_resumes)
{
	struct program prog;
	make_program(&prog, 300, 11);
	struct sim s = { 0 };
	struct holds h = { .a_min = 100 };
	srand(5);
	for (int i = 0; i < 10; i++)
		h.at[i] = 10 + (size_t)(i * (prog.n - 40) / 10) + (size_t)(rand() % 40);
	struct run r = { .hook = hold_hook, .data = &h };
	if (start_job(&r, &s, &prog, "40", NULL, MILL_STREAM_COUNTING, false)) {
		const mill_info_t *info = mill_info(r.m);
		h.a_min = MIN(info->accel[0], MIN(info->accel[1], info->accel[2]));
		EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 90));
		EXPECT_INT_EQ(h.checked, 10);
		EXPECT_MSG(h.moving >= 3, "only %d of the holds caught the machine moving", h.moving);
		EXPECT_INT_EQ(r.count[MILL_EVENT_STALLED], 0);
	}
	finish(&r, &s);
	expect_pits_equal_plan(&s, &prog);
	free_program(&prog);
}

static void cancel_hook(struct run *r, const mill_event_t *ev)
{
	size_t *at = r->data;
	if (ev->kind == MILL_EVENT_PROGRESS && *at && ev->lines_executed >= *at) {
		*at = 0;
		EXPECT_OK(mill_cancel(r->m));
	}
}

TEST(cancel_leaves_machine_idle_with_position_kept)
{
	struct program prog;
	make_program(&prog, 120, 3);
	struct sim s = { 0 };
	size_t at = 90;
	struct run r = { .hook = cancel_hook, .data = &at };
	if (start_job(&r, &s, &prog, "40", NULL, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_CANCELLED, 1, 60));
		mill_status_t at_cancel = r.last[MILL_EVENT_CANCELLED].status;
		EXPECT_INT_EQ(at_cancel.state, MILL_IDLE);
		run_until(&r, -1, 0, 1.0);  /* let a few status reports come in */
		const mill_status_t *now = mill_status(r.m);
		EXPECT_INT_EQ(now->state, MILL_IDLE);
		for (int k = 0; k < 3; k++)
			EXPECT_NEAR(now->mpos[k], at_cancel.mpos[k], 0.001);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		EXPECT_INT_EQ(r.count[MILL_EVENT_ALARM], 0);
		EXPECT_INT_EQ(r.count[MILL_EVENT_RESET], 0);
	}
	finish(&r, &s);
	EXPECT_NEAR(sim_stat(&s, "alarms"), 0, 0);
	/* nothing replayed: what was drilled is a prefix of the plan */
	double got[200][3];
	size_t n = read_pits(s.pits, got, 200);
	EXPECT(n > 0 && n < prog.n_pits);
	for (size_t i = 0; i < n; i++) {
		EXPECT_NEAR(got[i][0], prog.pits[i][0], 0.0015);
		EXPECT_NEAR(got[i][1], prog.pits[i][1], 0.0015);
		EXPECT(got[i][2] >= prog.pits[i][2] - 0.0015);
	}
	free_program(&prog);
}

TEST(garbled_ok_raises_stalled)
{
	struct program prog;
	make_program(&prog, 60, 1);
	struct sim s = { 0 };
	struct run r = { 0 };
	const char *const extra[] = { "--garble-ok-every", "50", NULL };
	if (start_job(&r, &s, &prog, "100", extra, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_STALLED, 1, 30));
		EXPECT_MSG(strstr(r.text[MILL_EVENT_STALLED], "garbled") != NULL, "reason: %s", r.text[MILL_EVENT_STALLED]);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		EXPECT_OK(mill_cancel(r.m));
		EXPECT(run_until(&r, MILL_EVENT_CANCELLED, 1, 10));
	}
	finish(&r, &s);
	free_program(&prog);
}

TEST(stalled_controller_raises_stalled_then_recovers)
{
	struct program prog;
	make_program(&prog, 60, 2);
	struct sim s = { 0 };
	struct run r = { 0 };
	const char *const extra[] = { "--stall-at", "50", "--stall-for", "2", NULL };
	if (start_job(&r, &s, &prog, "100", extra, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_STALLED, 1, 30));
		EXPECT_MSG(strstr(r.text[MILL_EVENT_STALLED], "not answered") != NULL, "reason: %s", r.text[MILL_EVENT_STALLED]);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 30));
	}
	finish(&r, &s);
	expect_pits_equal_plan(&s, &prog);
	free_program(&prog);
}

TEST(alarm_stops_the_job)
{
	struct program prog;
	make_program(&prog, 60, 4);
	struct sim s = { 0 };
	struct run r = { 0 };
	const char *const extra[] = { "--alarm-at", "40", NULL };
	if (start_job(&r, &s, &prog, "100", extra, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_ALARM, 1, 30));
		EXPECT_INT_EQ(r.last[MILL_EVENT_ALARM].code, 1);
		EXPECT(strstr(r.text[MILL_EVENT_ALARM], "Hard limit") != NULL);
		run_until(&r, -1, 0, 1.0);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		EXPECT_INT_EQ(mill_status(r.m)->state, MILL_ALARM);
		EXPECT(mill_status(r.m)->alarm == 1);
		EXPECT(r.last[MILL_EVENT_ALARM].lines_executed < 40);
	}
	finish(&r, &s);
	EXPECT(sim_stat(&s, "pits") < 13);
	free_program(&prog);
}

TEST(reset_mid_job_is_detected)
{
	struct program prog;
	make_program(&prog, 100, 5);
	struct sim s = { 0 };
	struct run r = { 0 };
	/* someone else resets the controller while it cuts (the driver holds the
	 * port exclusively, so the simulator does it) */
	const char *const extra[] = { "--reset-at", "60", NULL };
	if (start_job(&r, &s, &prog, "40", extra, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_RESET, 1, 30));
		EXPECT(strstr(r.text[MILL_EVENT_RESET], "in flight") != NULL);
		run_until(&r, -1, 0, 1.0);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		/* reset while moving: GRBL reports ALARM:3 */
		EXPECT_INT_EQ(r.last[MILL_EVENT_ALARM].code, 3);
	}
	finish(&r, &s);
	free_program(&prog);
}

/* Short straight feed moves (0.05 mm at 3000 mm/min: about 3 ms each, and
 * only "X1.25" on the wire) leave the planner little slack. At --speed 1000
 * a host round trip of 20-100 µs is 20-100 ms of machine time: one line per
 * round trip (send-response) cannot keep the planner fed, a window of ~18
 * lines per round trip (character counting) mostly can. */
static void make_short_moves(struct program *p, size_t n)
{
	size_t cap = 0;
	*p = (struct program){ 0 };
	add_line(p, &cap, "G21 G90 G94");
	add_line(p, &cap, "G1 Z1 F3000");
	for (size_t i = 0; i < n; i++)
		add_line(p, &cap, "X%.2f", 0.05 * (double)(i + 1));
}

static double starved_time(mill_stream_protocol_t protocol, const struct program *prog)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	if (start_job(&r, &s, prog, "1000", NULL, protocol, false))
		EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 60));
	finish(&r, &s);
	EXPECT_NEAR(sim_stat(&s, "overflow_bytes"), 0, 0);
	EXPECT_NEAR(sim_stat(&s, "errors"), 0, 0);
	return sim_stat(&s, "starved_seconds");
}
TEST(character_counting_keeps_the_planner_fuller_than_send_response)
{
	struct program prog;
	make_short_moves(&prog, 2000);
	double counting = 0, response = 0;
	for (int i = 0; i < 3; i++) {  /* alternate, so a busy machine hurts both alike */
		counting += starved_time(MILL_STREAM_COUNTING, &prog);
		response += starved_time(MILL_STREAM_RESPONSE, &prog);
	}
	printf("  planner-empty time over 3 runs: counting %.3f s, send-response %.3f s (simulated)\n", counting, response);
	EXPECT(response > 0);
	EXPECT_MSG(counting < response, "counting starved the planner %.3f s, send-response %.3f s", counting, response);
	free_program(&prog);
}

TEST(check_mode_catches_an_unsupported_word_before_any_motion)
{
	struct program prog;
	make_program(&prog, 20, 6);
	free(prog.lines[30]);
	prog.lines[30] = strdup("G81 X5 Y5 Z-1 R1 F100");
	struct sim s = { 0 };
	struct run r = { 0 };
	if (start_job(&r, &s, &prog, "100", NULL, MILL_STREAM_COUNTING, true)) {
		EXPECT(run_until(&r, MILL_EVENT_CHECK_DONE, 1, 30));
		EXPECT_INT_EQ(r.last[MILL_EVENT_CHECK_DONE].code, 1);
		EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 1);
		EXPECT_INT_EQ(r.last[MILL_EVENT_LINE_ERROR].line, 30);
		EXPECT_INT_EQ(r.last[MILL_EVENT_LINE_ERROR].code, 20);
		EXPECT(strstr(r.text[MILL_EVENT_LINE_ERROR], "line 31") != NULL);
		run_until(&r, -1, 0, 0.8);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		EXPECT_INT_EQ(r.count[MILL_EVENT_RESET], 0);
		const mill_status_t *st = mill_status(r.m);
		EXPECT_INT_EQ(st->state, MILL_IDLE);
		for (int k = 0; k < 3; k++)
			EXPECT_NEAR(st->mpos[k], 0, 1e-9);
	}
	finish(&r, &s);
	EXPECT_NEAR(sim_stat(&s, "pits"), 0, 0);
	free_program(&prog);
}

TEST(naive_flood_overflows_the_receive_buffer)
{
	struct program prog;
	make_program(&prog, 100, 8);
	struct sim s = { 0 };
	ASSERT_OK(sim_start(&s, "100", NULL));
	int fd = open(s.tty, O_RDWR | O_NOCTTY | O_CLOEXEC);
	ASSERT(fd >= 0);
	struct termios t;
	tcgetattr(fd, &t);
	cfmakeraw(&t);
	tcsetattr(fd, TCSANOW, &t);
	size_t total = 0;
	char *all = NULL;
	for (size_t i = 0; i < prog.n; i++) {
		size_t n = strlen(prog.lines[i]);
		all = realloc(all, total + n + 2);
		memcpy(all + total, prog.lines[i], n);
		all[total + n] = '\n';
		total += n + 1;
	}
	EXPECT(write(fd, all, total) == (ssize_t)total);
	usleep(300000);
	close(fd);
	free(all);
	sim_stop(&s);
	EXPECT(sim_stat(&s, "overflow_bytes") > 0);
	EXPECT(sim_stat(&s, "pits") < 100);
	free_program(&prog);
}

TEST(reset_on_open_and_homing_power_up_in_alarm)
{
	struct sim s = { 0 };
	const char *const extra[] = { "--reset-on-open", "--homing", NULL };
	ASSERT_OK(sim_start(&s, "100", extra));
	struct run r = { 0 };
	ASSERT_OK(open_driver(&r, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
	EXPECT_INT_EQ(mill_status(r.m)->state, MILL_ALARM);
	EXPECT(mill_info(r.m)->homing_enabled);
	EXPECT(mill_info(r.m)->reset_on_open);  /* its banner came by itself: it booted */
	const char *line = "G0 X-5";
	EXPECT_INT_EQ(mill_start(r.m, &line, 1), -EBUSY);
	EXPECT_OK(mill_home(r.m));
	EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 1, 10));  /* GRBL answers $H once homed */
	EXPECT_INT_EQ(r.last[MILL_EVENT_COMMAND_DONE].code, 0);
	uint64_t end = mono_usec() + 10000000;
	while (mill_status(r.m)->state != MILL_IDLE && mono_usec() < end)
		run_until(&r, -1, 0, 0.05);
	EXPECT_INT_EQ(mill_status(r.m)->state, MILL_IDLE);
	for (int k = 0; k < 3; k++)
		EXPECT_NEAR(mill_status(r.m)->mpos[k], -1, 1e-9);
	finish(&r, &s);
	EXPECT(sim_stat(&s, "resets") == 0);
}

TEST(the_work_offset_is_read_and_a_reopen_is_no_boot)
{
	struct sim s = { 0 };
	ASSERT_OK(sim_start(&s, "100", NULL));
	struct run r = { 0 };
	ASSERT_OK(open_driver(&r, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
	EXPECT(mill_info(r.m)->have_g54);
	EXPECT_NEAR(mill_info(r.m)->g54[0], 0, 1e-9);
	EXPECT_OK(mill_command(r.m, "G10 L2 P1 X-150 Y-140.5 Z-30"));
	EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 1, 5));
	EXPECT_INT_EQ(r.last[MILL_EVENT_COMMAND_DONE].code, 0);
	uint64_t end = mono_usec() + 5000000;  /* `$#` is read again after the G10 */
	while (mill_info(r.m)->g54[1] != -140.5 && mono_usec() < end)
		run_until(&r, -1, 0, 0.05);
	EXPECT_NEAR(mill_info(r.m)->g54[0], -150, 1e-9);
	EXPECT_NEAR(mill_info(r.m)->g54[1], -140.5, 1e-9);
	EXPECT_NEAR(mill_info(r.m)->g54[2], -30, 1e-9);
	EXPECT_OK(mill_command(r.m, "G10 L2 P9 X0"));  /* P9 is no coordinate system */
	EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 2, 5));
	EXPECT(r.last[MILL_EVENT_COMMAND_DONE].code != 0);
	mill_close(r.m);
	/* The same board opened again: no banner of its own, and `?` finds it
	 * idle, so it is read as it is: it did not boot, nothing reset it, and
	 * it kept its position and offset. */
	struct run r2 = { 0 };
	ASSERT_OK(open_driver(&r2, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r2, MILL_EVENT_CONNECTED, 1, 10));
	EXPECT(!mill_info(r2.m)->reset_on_open);
	EXPECT_STR_EQ(mill_info(r2.m)->firmware, "Grbl 1.1h");  /* from $I's [VER:], no banner came */
	EXPECT_STR_EQ(r2.text[MILL_EVENT_CONNECTED], "Grbl 1.1h");
	EXPECT_NEAR(mill_info(r2.m)->g54[1], -140.5, 1e-9);
	r.m = NULL;
	finish(&r2, &s);
	EXPECT_NEAR(sim_stat(&s, "resets"), 0, 0);
}

TEST(settings_persist_in_the_state_file_and_soft_limits_need_homing)
{
	char state[512];
	struct sim s = { 0 };
	ASSERT_OK(sim_start_stateful(&s, false, state, sizeof state));
	struct run r = { 0 };
	ASSERT_OK(open_driver(&r, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
	EXPECT_OK(mill_command(r.m, "$110=2500"));
	EXPECT_OK(mill_command(r.m, "$20=1"));
	EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 2, 5));  /* a command's error is its COMMAND_DONE */
	EXPECT_INT_EQ(r.last[MILL_EVENT_COMMAND_DONE].code, 10);
	EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	finish(&r, &s);
	struct run r2 = { 0 };
	ASSERT_OK(sim_start_stateful(&s, false, state, sizeof state));
	ASSERT_OK(open_driver(&r2, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r2, MILL_EVENT_CONNECTED, 1, 10));
	EXPECT_NEAR(mill_info(r2.m)->max_rate[0], 2500, 1e-9);
	EXPECT(!mill_info(r2.m)->soft_limits);
	finish(&r2, &s);
}

TEST(dropped_connection_is_reported)
{
	struct program prog;
	make_program(&prog, 60, 10);
	struct sim s = { 0 };
	struct run r = { 0 };
	const char *const extra[] = { "--drop-after", "30", NULL };
	if (start_job(&r, &s, &prog, "100", extra, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_DISCONNECTED, 1, 30));
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		EXPECT_INT_EQ(mill_fd(r.m), -1);
	}
	finish(&r, &s);
	free_program(&prog);
}

TEST(file_driver_writes_the_program)
{
	char path[512];
	snprintf(path, sizeof path, "%s/out.nc", harness_tmpdir());
	mill_config_t cfg;
	mill_config_defaults(&cfg);
	char err[256];
	EXPECT_OK(mill_config_set(&cfg, "driver", "file", err, sizeof err));
	EXPECT_OK(mill_config_set(&cfg, "device", path, err, sizeof err));
	struct run r = { 0 };
	ASSERT_OK(mill_open(&cfg, on_event, &r, &r.m));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 1));
	const char *lines[] = { "G21 G90", "G0 Z1", "M2" };
	EXPECT_OK(mill_start(r.m, lines, 3));
	EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 1));
	EXPECT_INT_EQ(r.last[MILL_EVENT_DONE].lines_executed, 3);
	_cleanup_free_ char *text = NULL;
	EXPECT_OK(read_file_full(path, 4096, &text, NULL));
	EXPECT_STR_EQ(text, "G21 G90\nG0 Z1\nM2\n");
	mill_close(r.m);
}

TEST(config_set_names_key_value_and_what_is_allowed)
{
	static const struct { const char *key, *value, *allowed; } bad[] = {
		{ "driver", "mach3", "grbl, file, linuxcnc" }, { "baud", "12345", "115200" }, { "baud", "fast", "115200" },
		{ "dtr", "maybe", "keep" }, { "protocol", "xon", "counting" }, { "check", "perhaps", "yes or no" },
		{ "status_hz", "10", "1 to 5" }, { "status_hz", "0", "1 to 5" }, { "stall_timeout", "-1", "duration" },
		{ "stall_timeout", "2 minutes", "duration" }, { "device", "", "path" },
	};
	mill_config_t cfg;
	mill_config_defaults(&cfg);
	char err[512];
	for (size_t i = 0; i < ARRAY_SIZE(bad); i++) {
		err[0] = 0;
		EXPECT_INT_EQ(mill_config_set(&cfg, bad[i].key, bad[i].value, err, sizeof err), -EINVAL);
		EXPECT_MSG(strstr(err, bad[i].key) && strstr(err, bad[i].value) && strstr(err, bad[i].allowed),
			   "message for %s = '%s': %s", bad[i].key, bad[i].value, err);
	}
	EXPECT_INT_EQ(mill_config_set(&cfg, "speed", "1", err, sizeof err), -ENOENT);
	EXPECT_OK(mill_config_set(&cfg, "baud", "57600", err, sizeof err));
	EXPECT_OK(mill_config_set(&cfg, "protocol", "response", err, sizeof err));
	EXPECT_OK(mill_config_set(&cfg, "stall_timeout", "1500ms", err, sizeof err));
	EXPECT_OK(mill_config_set(&cfg, "check", "no", err, sizeof err));
	EXPECT_OK(mill_config_set(&cfg, "dtr", "low", err, sizeof err));
	EXPECT_OK(mill_config_set(&cfg, "device", "/dev/ttyACM0", err, sizeof err));
	EXPECT_INT_EQ(cfg.baud, 57600);
	EXPECT_INT_EQ(cfg.protocol, MILL_STREAM_RESPONSE);
	EXPECT_INT_EQ(cfg.stall_timeout_ms, 1500);
	EXPECT(!cfg.check_first);
	EXPECT_INT_EQ(cfg.dtr, MILL_DTR_LOW);
	EXPECT_STR_EQ(cfg.device_buf, "/dev/ttyACM0");
	EXPECT_STR_EQ(mill_state_name(MILL_HOLD), "hold");
}

TEST(work_offsets_in_the_pit_log_and_soft_limits_raise_alarm_2)
{
	char state[512];
	struct sim s = { 0 };
	ASSERT_OK(sim_start_stateful(&s, true, state, sizeof state));
	struct run r = { 0 };
	ASSERT_OK(open_driver(&r, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
	EXPECT_OK(mill_home(r.m));
	EXPECT_OK(mill_command(r.m, "$20=1"));
	EXPECT_OK(mill_command(r.m, "G10 L20 P1 X0 Y0 Z0"));  /* work zero where homing left the tool */
	uint64_t end = mono_usec() + 10000000;
	while ((mill_status(r.m)->state != MILL_IDLE || fabs(mill_status(r.m)->wpos[0]) > 1e-9) && mono_usec() < end)
		run_until(&r, -1, 0, 0.05);
	ASSERT(mill_status(r.m)->state == MILL_IDLE);
	EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	const char *pit[] = { "G21 G90", "G0 X-20 Y-30", "G1 Z-0.5 F300", "G0 Z0" };
	EXPECT_OK(mill_start(r.m, pit, 4));
	EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 10));
	/* GRBL checks the travel when it plans a line, so the move before this one
	 * is dropped with the planner: a separate program */
	const char *outside[] = { "G0 X-40", "G0 X5", "G0 X-10" };
	EXPECT_OK(mill_start(r.m, outside, 3));
	EXPECT(run_until(&r, MILL_EVENT_ALARM, 1, 10));
	EXPECT_INT_EQ(r.last[MILL_EVENT_ALARM].code, 2);
	EXPECT(strstr(r.text[MILL_EVENT_ALARM], "exceeds machine travel") != NULL);
	run_until(&r, -1, 0, 0.5);
	EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 1);
	EXPECT(mill_info(r.m)->soft_limits);
	finish(&r, &s);
	double pits[4][3];
	EXPECT_INT_EQ(read_pits(s.pits, pits, 4), 1);
	EXPECT_NEAR(pits[0][0], -20, 1e-3);
	EXPECT_NEAR(pits[0][1], -30, 1e-3);
	EXPECT_NEAR(pits[0][2], -0.5, 1e-3);
}

TEST(eeprom_writes_go_alone)
{
	char state[512];
	struct sim s = { 0 };
	ASSERT_OK(sim_start_stateful(&s, false, state, sizeof state));
	struct run r = { 0 };
	ASSERT_OK(open_driver(&r, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
	static const char *const cmds[] = { "G0 X1", "$110=2500", "G0 X2", "$111=2400", "G10 L2 P2 X5", "G28.1", "G0 X0" };
	for (size_t i = 0; i < ARRAY_SIZE(cmds); i++)
		EXPECT_OK(mill_command(r.m, cmds[i]));
	run_until(&r, -1, 0, 1.0);
	EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	EXPECT_NEAR(mill_info(r.m)->max_rate[1], 2400, 1e-9);
	finish(&r, &s);
	EXPECT_NEAR(sim_stat(&s, "eeprom_writes_with_input"), 0, 0);

	/* the same commands written in one go: the simulator notices */
	ASSERT_OK(sim_start_stateful(&s, false, state, sizeof state));
	int fd = open(s.tty, O_RDWR | O_NOCTTY | O_CLOEXEC);
	ASSERT(fd >= 0);
	struct termios t;
	tcgetattr(fd, &t);
	cfmakeraw(&t);
	tcsetattr(fd, TCSANOW, &t);
	const char burst[] = "$110=2500\nG0 X2\n$111=2400\nG0 X0\n";
	EXPECT(write(fd, burst, sizeof burst - 1) == (ssize_t)(sizeof burst - 1));
	usleep(300000);
	close(fd);
	sim_stop(&s);
	EXPECT(sim_stat(&s, "eeprom_writes_with_input") >= 2);
}

/* Slow moves along X (1 mm/s): the board is still busy with them seconds
 * after they were sent. */
static void make_slow_moves(struct program *p, size_t n)
{
	size_t cap = 0;
	*p = (struct program){ 0 };
	add_line(p, &cap, "G21 G90 G1 F60");
	for (size_t i = 0; i < n; i++)
		add_line(p, &cap, "X%zu", i + 1);
}

TEST(reconnecting_to_a_moving_board_holds_it_before_any_reset)
{
	struct program prog;
	make_slow_moves(&prog, 12);
	char link[200];
	snprintf(link, sizeof link, "%.180s/port", harness_tmpdir());
	/* the cable is pulled at line 6; the board, on its own supply, runs on */
	const char *const extra[] = { "--link", link, "--unplug-at", "6", "--unplug-for", "0.3", NULL };
	struct sim s = { 0 };
	struct run r = { 0 }, r2 = { 0 };
	ASSERT_OK(sim_start(&s, "1", extra));
	snprintf(s.tty, sizeof s.tty, "%s", link);
	if (open_driver(&r, &s, MILL_STREAM_COUNTING, false) < 0 || !run_until(&r, MILL_EVENT_CONNECTED, 1, 10)) {
		harness_fail(__FILE__, __LINE__, "no first connection");
		goto out;
	}
	EXPECT_OK(mill_start(r.m, (const char *const *)prog.lines, prog.n));
	EXPECT(run_until(&r, MILL_EVENT_DISCONNECTED, 1, 10));
	mill_close(r.m);
	r.m = NULL;
	for (int i = 0; i < 100 && access(link, F_OK) < 0; i++)
		usleep(50000);
	/* no banner comes (nothing reset the board); it is still moving */
	ASSERT_OK(open_driver(&r2, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r2, MILL_EVENT_CONNECTED, 1, 10));
	EXPECT_INT_EQ(r2.count[MILL_EVENT_ALARM], 0);
	EXPECT_INT_EQ(mill_status(r2.m)->state, MILL_IDLE);
	EXPECT(mill_status(r2.m)->mpos[0] > 0);  /* it had moved, and kept that position */
	EXPECT(!mill_info(r2.m)->reset_on_open);
out:
	finish(&r2, &s);
	EXPECT_NEAR(sim_stat(&s, "alarms"), 0, 0);  /* a reset while moving would be ALARM:3 */
	EXPECT_NEAR(sim_stat(&s, "resets"), 1, 0);  /* its buffered moves were cleared from Hold:0 */
	free_program(&prog);
}

TEST(an_adopted_port_to_a_held_board_with_buffered_lines_connects)
{
	struct program prog;
	make_slow_moves(&prog, 18);  /* 15 fill the planner, the rest wait unparsed */
	struct sim s = { 0 };
	struct run r = { 0 };
	ASSERT_OK(sim_start(&s, "1", NULL));
	int fd = open(s.tty, O_RDWR | O_NOCTTY | O_CLOEXEC | O_NONBLOCK);
	ASSERT(fd >= 0);
	struct termios t;
	tcgetattr(fd, &t);
	cfmakeraw(&t);
	tcsetattr(fd, TCSANOW, &t);
	/* an earlier daemon streamed these and held the machine, then restarted */
	for (size_t i = 0; i < prog.n; i++)
		EXPECT(write(fd, prog.lines[i], strlen(prog.lines[i])) > 0 && write(fd, "\n", 1) == 1);
	usleep(300000);
	EXPECT(write(fd, "!", 1) == 1);
	usleep(300000);
	tcflush(fd, TCIFLUSH);  /* its answers went to the old daemon */
	ASSERT_OK(open_driver_on(&r, &s, MILL_STREAM_COUNTING, false, fd));
	/* `$I` waits behind the held program: the connect deadline finds it held.
	 * Meanwhile the loop sleeps until that deadline: it turns a few times a
	 * second, not as fast as it can. */
	unsigned turns = 0;
	uint64_t end = mono_usec() + 10000000;
	while (!r.count[MILL_EVENT_CONNECTED] && mono_usec() < end && turns < 100000) {
		mill_poll_once(r.m, -1, 100);
		turns++;
	}
	EXPECT_INT_EQ(r.count[MILL_EVENT_CONNECTED], 1);
	EXPECT_MSG(turns < 300, "%u turns of the poll loop while connecting", turns);
	EXPECT_INT_EQ(r.count[MILL_EVENT_ALARM], 0);
	EXPECT_INT_EQ(mill_status(r.m)->state, MILL_IDLE);
	EXPECT(mill_status(r.m)->mpos[0] > 0);
	EXPECT_INT_EQ(mill_info(r.m)->rx_buffer, 128);
	finish(&r, &s);
	EXPECT_NEAR(sim_stat(&s, "alarms"), 0, 0);
	EXPECT_NEAR(sim_stat(&s, "resets"), 1, 0);
	free_program(&prog);
}

TEST(cancel_right_after_resume_holds_before_the_reset)
{
	struct program prog;
	make_slow_moves(&prog, 40);
	struct sim s = { 0 };
	struct run r = { 0 };
	if (start_job(&r, &s, &prog, "10", NULL, MILL_STREAM_COUNTING, false)) {
		uint64_t end = mono_usec() + 10000000;
		while (mill_status(r.m)->state != MILL_RUN && mono_usec() < end)
			run_until(&r, -1, 0, 0.02);
		EXPECT_OK(mill_hold(r.m));
		while (!(mill_status(r.m)->state == MILL_HOLD && mill_status(r.m)->hold_complete) && mono_usec() < end)
			run_until(&r, -1, 0, 0.02);
		ASSERT(mill_status(r.m)->hold_complete);
		/* the stored report still says Hold:0, but the `~` sets the machine moving */
		EXPECT_OK(mill_resume(r.m));
		EXPECT_OK(mill_cancel(r.m));
		EXPECT(run_until(&r, MILL_EVENT_CANCELLED, 1, 10));
		EXPECT(strstr(r.text[MILL_EVENT_CANCELLED], "position kept") != NULL);
		EXPECT_INT_EQ(r.count[MILL_EVENT_ALARM], 0);
	}
	finish(&r, &s);
	EXPECT_NEAR(sim_stat(&s, "alarms"), 0, 0);  /* a reset while moving is ALARM:3 */
	free_program(&prog);
}

/* A short program: a move, the lines under test, a move. */
static void make_short_program(struct program *p, const char *const *middle)
{
	size_t cap = 0;
	*p = (struct program){ 0 };
	add_line(p, &cap, "G21 G90");
	add_line(p, &cap, "G0 X1");
	for (; *middle; middle++)
		add_line(p, &cap, "%s", *middle);
	add_line(p, &cap, "G0 X2");
}

TEST(every_rejected_line_in_flight_is_reported)
{
	struct program prog;
	/* canned cycles: error:20 */
	make_short_program(&prog, (const char *const[]){ "G81 X5 Y5 Z-1 R1 F100", "G83 X6 Y5 Z-1 R1 Q1 F100", NULL });
	struct sim s = { 0 };
	struct run r = { 0 };
	if (start_job(&r, &s, &prog, "100", NULL, MILL_STREAM_COUNTING, false)) {
		/* all five lines go out in one window: both errors arrive before the hold */
		EXPECT(run_until(&r, MILL_EVENT_LINE_ERROR, 2, 5));
		run_until(&r, -1, 0, 0.5);
		EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 2);
		EXPECT_INT_EQ(r.last[MILL_EVENT_LINE_ERROR].line, 3);
		EXPECT(strstr(r.text[MILL_EVENT_LINE_ERROR], "line 4 'G83") != NULL);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
	}
	finish(&r, &s);
	free_program(&prog);
}

/* A line of `chars` characters after compaction: a feed move to X1.000…0. */
static char *line_of(size_t chars)
{
	char *l = malloc(chars + 1);
	memcpy(l, "G1X1.", 5);
	memset(l + 5, '0', chars - 9);
	memcpy(l + chars - 4, "F100", 5);
	return l;
}

TEST(a_line_longer_than_grbl_takes_is_refused_before_streaming)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	ASSERT_OK(sim_start(&s, "100", NULL));
	ASSERT_OK(open_driver(&r, &s, MILL_STREAM_COUNTING, false));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
	_cleanup_free_ char *fits = line_of(79), *too_long = line_of(80);
	const char *prog[] = { "G21 G90", fits, too_long, "G0 X0" };
	EXPECT_INT_EQ(mill_start(r.m, prog, 4), -EMSGSIZE);  /* the whole program, before any line is sent */
	EXPECT_INT_EQ(mill_command(r.m, too_long), -EMSGSIZE);
	EXPECT_OK(mill_start(r.m, prog, 2));
	EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 10));
	EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	finish(&r, &s);
	EXPECT_NEAR(sim_stat(&s, "gcode_lines"), 2, 0);
	EXPECT_NEAR(sim_stat(&s, "errors"), 0, 0);
}

TEST(cancel_against_a_hung_controller_ends_saying_so)
{
	struct program prog;
	make_program(&prog, 60, 9);
	struct sim s = { 0 };
	struct run r = { 0 };
	const char *const extra[] = { "--stall-at", "50", "--stall-for", "30", NULL };
	if (start_job(&r, &s, &prog, "100", extra, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_STALLED, 1, 30));
		EXPECT_OK(mill_cancel(r.m));
		/* neither the hold nor a status report is answered */
		EXPECT(run_until(&r, MILL_EVENT_CANCELLED, 1, 10));
		EXPECT_INT_EQ(r.last[MILL_EVENT_CANCELLED].code, -ETIMEDOUT);
		EXPECT(strstr(r.text[MILL_EVENT_CANCELLED], "not answering") != NULL);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
	}
	finish(&r, &s);
	free_program(&prog);
}

TEST(a_dwell_longer_than_the_stall_timeout_is_no_stall)
{
	struct program prog;
	/* idle, buffers empty, unanswered: for 3 stall timeouts */
	make_short_program(&prog, (const char *const[]){ "G4 P1.5", NULL });
	struct sim s = { 0 };
	struct run r = { 0 };
	/* send-response: nothing waits behind the G4 in the receive buffer */
	if (start_job(&r, &s, &prog, "1", NULL, MILL_STREAM_RESPONSE, false)) {
		EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 10));
		EXPECT_INT_EQ(r.count[MILL_EVENT_STALLED], 0);
	}
	finish(&r, &s);
	free_program(&prog);
}

/* Settles the driver until the machine is idle with a report showing Bf, or
 * the bound passes. */
static void settle_idle(struct run *r, double bound_s)
{
	uint64_t end = mono_usec() + (uint64_t)(bound_s * 1e6);
	do
		run_until(r, -1, 0, 0.3);
	while ((mill_status(r->m)->state != MILL_IDLE || mill_status(r->m)->planner_blocks_free < 0) && mono_usec() < end);
}

TEST(a_report_mask_without_bf_is_set_back_and_progress_stays_behind_the_machine)
{
	struct program prog;
	make_program(&prog, 150, 12);
	free(prog.lines[0]);
	prog.lines[0] = strdup("$10=1");  /* the program's first line drops Bf from the reports */
	struct sim s = { 0 };
	struct run r = { .hook = check_progress };
	struct progress_check pc = { 0 };
	r.data = &pc;
	if (start_job(&r, &s, &prog, "40", NULL, MILL_STREAM_COUNTING, false)) {
		EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 60));
		EXPECT_INT_EQ(pc.violations, 0);
		EXPECT(pc.saw_partial);
		/* `$RST=$` restores the defaults, whose $10 is 1 */
		EXPECT_OK(mill_command(r.m, "$RST=$"));
		EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 1, 5));
		settle_idle(&r, 5);
		EXPECT_MSG(mill_status(r.m)->planner_blocks_free >= 0, "status reports carry no Bf after $RST=$");
		EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	}
	finish(&r, &s);
	free_program(&prog);
}

TEST(check_mode_keeps_the_coordinate_system_and_g92_origin_it_found)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	ASSERT_OK(sim_start(&s, "100", NULL));
	ASSERT_OK(open_driver(&r, &s, MILL_STREAM_COUNTING, true));
	EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
	/* the operator's setup: G55 at machine (-30,-30,0), then a G92 origin 5 mm further */
	static const char *const setup[] = { "G10 L2 P2 X-30 Y-30 Z0", "G55", "G0 X5 Y5", "G92 X0 Y0", "G91" };
	for (size_t i = 0; i < ARRAY_SIZE(setup); i++)
		EXPECT_OK(mill_command(r.m, setup[i]));
	EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, ARRAY_SIZE(setup), 10));
	settle_idle(&r, 5);
	EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	/* a pit where the tool stands, in incremental mode: nothing here sets G55, G92 or G91 */
	const char *pit[] = { "G1 Z-0.5 F300", "G0 Z0.5" };
	EXPECT_OK(mill_start(r.m, pit, 2));
	EXPECT(run_until(&r, MILL_EVENT_DONE, 1, 10));
	EXPECT_INT_EQ(r.count[MILL_EVENT_CHECK_DONE], 1);
	EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	settle_idle(&r, 5);
	for (int k = 0; k < 3; k++)  /* back where it started, in the same frame */
		EXPECT_NEAR(mill_status(r.m)->wpos[k], 0, 1e-3);
	EXPECT_NEAR(mill_status(r.m)->mpos[0], -25, 1e-3);
	finish(&r, &s);
	double pits[2][3];
	EXPECT_INT_EQ(read_pits(s.pits, pits, 2), 1);
	EXPECT_NEAR(pits[0][0], 0, 1e-3);  /* work coordinates: in the G55 + G92 frame */
	EXPECT_NEAR(pits[0][1], 0, 1e-3);
	EXPECT_NEAR(pits[0][2], -0.5, 1e-3);
	EXPECT_NEAR(sim_stat(&s, "resets"), 1, 0);  /* the one of leaving check mode */
}

/* ---------------------------------------------------------------- machine control */

/* Starts a simulator with `extra` flags and a driver connected to it. */
static bool connect_sim(struct run *r, struct sim *s, const char *speed, const char *const *extra)
{
	if (sim_start(s, speed, extra) < 0 || open_driver(r, s, MILL_STREAM_COUNTING, false) < 0) {
		harness_fail(__FILE__, __LINE__, "cannot start pitmill-sim or open its port");
		return false;
	}
	if (!run_until(r, MILL_EVENT_CONNECTED, 1, 10)) {
		harness_fail(__FILE__, __LINE__, "no CONNECTED event");
		return false;
	}
	settle_idle(r, 5);
	return true;
}

/* Runs the driver until the machine is in `state` (true) or the bound passes. */
static bool run_until_state(struct run *r, mill_state_t state, double bound_s)
{
	uint64_t end = mono_usec() + (uint64_t)(bound_s * 1e6);
	while (mill_status(r->m)->state != state && mono_usec() < end)
		run_until(r, -1, 0, 0.02);
	return mill_status(r->m)->state == state;
}

/* Runs until the `times`-th COMMAND_DONE and expects it to answer `request`. */
static const mill_event_t *command_done(struct run *r, unsigned times, mill_request_t request, double bound_s)
{
	if (!run_until(r, MILL_EVENT_COMMAND_DONE, times, bound_s)) {
		harness_fail(__FILE__, __LINE__, "no COMMAND_DONE #%u", times);
		return NULL;
	}
	EXPECT_INT_EQ(r->last[MILL_EVENT_COMMAND_DONE].request, request);
	return &r->last[MILL_EVENT_COMMAND_DONE];
}

TEST(a_jog_moves_and_jog_cancel_stops_it_in_idle)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	if (connect_sim(&r, &s, "1", NULL)) {
		const double by[3] = { -200, 0, 0 };  /* 20 s at 600 mm/min: cancelled long before its end */
		EXPECT_OK(mill_jog(r.m, by, 1, true, 600));
		const mill_event_t *done = command_done(&r, 1, MILL_REQUEST_JOG, 5);
		EXPECT(done && done->code == 0);
		EXPECT(run_until_state(&r, MILL_JOG, 5));  /* GRBL reports Jog while jogging */
		double before = mill_status(r.m)->mpos[0];
		run_until(&r, -1, 0, 0.5);
		EXPECT_MSG(mill_status(r.m)->mpos[0] < before, "the jog moves X: %.3f then %.3f", before,
			   mill_status(r.m)->mpos[0]);
		const double more[3] = { 0, -5, 0 };
		EXPECT_INT_EQ(mill_command(r.m, "G0 X0"), 0);  /* GRBL locks G-code while jogging */
		EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 2, 5));
		EXPECT_INT_EQ(r.last[MILL_EVENT_COMMAND_DONE].code, 9);
		EXPECT_OK(mill_jog(r.m, more, 2, true, 600));  /* queued behind the first */
		unsigned states = r.count[MILL_EVENT_STATE];
		EXPECT_OK(mill_jog_cancel(r.m));
		EXPECT(run_until_state(&r, MILL_IDLE, 5));
		EXPECT(r.count[MILL_EVENT_STATE] > states);
		EXPECT_INT_EQ(r.last[MILL_EVENT_STATE].status.state, MILL_IDLE);
		double stopped[3];
		memcpy(stopped, mill_status(r.m)->mpos, sizeof stopped);
		run_until(&r, -1, 0, 1.0);
		for (int k = 0; k < 3; k++)  /* nothing moves after the cancel, the queued jog included */
			EXPECT_NEAR(mill_status(r.m)->mpos[k], stopped[k], 1e-9);
		EXPECT_INT_EQ(mill_status(r.m)->state, MILL_IDLE);
		EXPECT(stopped[0] > -200 && stopped[0] < 0);
	}
	finish(&r, &s);
}

TEST(a_jog_past_the_envelope_is_clipped_or_refused)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	if (connect_sim(&r, &s, "100", NULL)) {
		/* at power-up the machine stands at 0, the top of GRBL's [-$13x, 0] */
		const double up[3] = { 10, 0, 0 }, far[3] = { -500, 0, -20 };
		EXPECT_INT_EQ(mill_jog(r.m, up, 1, true, 1000), -ERANGE);
		EXPECT_INT_EQ(mill_jog(r.m, up, 0, true, 1000), -EINVAL);
		EXPECT_INT_EQ(mill_jog(r.m, up, 1, true, -5), -EINVAL);
		EXPECT_OK(mill_jog(r.m, far, 5, false, 3000));
		const mill_event_t *done = command_done(&r, 1, MILL_REQUEST_JOG, 5);
		EXPECT(done && done->code == 0 && strstr(done->text, "clipped to the envelope: X -300.000") != NULL);
		run_until(&r, -1, 0, 0.5);
		EXPECT(run_until_state(&r, MILL_IDLE, 10));
		EXPECT_NEAR(mill_status(r.m)->mpos[0], -300, 1e-3);  /* $130 = 300 */
		EXPECT_NEAR(mill_status(r.m)->mpos[2], -20, 1e-3);   /* within $132: as asked */
		EXPECT_NEAR(mill_status(r.m)->mpos[1], 0, 1e-9);
	}
	finish(&r, &s);
}

TEST(a_probe_stops_on_the_plate_and_retracts)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	const char *const extra[] = { "--probe-z", "-20.5", NULL };
	if (connect_sim(&r, &s, "100", extra)) {
		EXPECT_INT_EQ(mill_probe(r.m, 0, 100, 2), -EINVAL);
		EXPECT_OK(mill_probe(r.m, 40, 200, 2));
		EXPECT(run_until(&r, MILL_EVENT_PROBE, 1, 20));
		const mill_event_t *ev = &r.last[MILL_EVENT_PROBE];
		EXPECT_INT_EQ(ev->code, 0);
		EXPECT_INT_EQ(ev->request, MILL_REQUEST_PROBE);
		EXPECT_NEAR(ev->probe[2], -20.5, 1.0 / 250);  /* within a step ($102 = 250 steps/mm) */
		EXPECT_NEAR(ev->probe[0], 0, 1e-9);
		EXPECT(run_until_state(&r, MILL_IDLE, 5));
		settle_idle(&r, 2);
		EXPECT_NEAR(mill_status(r.m)->mpos[2], -18.5, 1e-3);  /* retracted by 2 mm */
		EXPECT_INT_EQ(r.count[MILL_EVENT_ALARM], 0);
		/* the modal state is what it was: an absolute move goes where it says */
		EXPECT_OK(mill_command(r.m, "G0 Z-10"));
		EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 1, 5));
		settle_idle(&r, 3);
		EXPECT_NEAR(mill_status(r.m)->mpos[2], -10, 1e-3);
	}
	finish(&r, &s);
}

TEST(a_probe_that_misses_raises_alarm_5_and_unlock_clears_it)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	if (connect_sim(&r, &s, "100", NULL)) {  /* no touch plate */
		EXPECT_OK(mill_probe(r.m, 10, 300, 2));
		EXPECT(run_until(&r, MILL_EVENT_PROBE, 1, 20));
		EXPECT_INT_EQ(r.last[MILL_EVENT_PROBE].code, -ENOENT);
		EXPECT(strstr(r.text[MILL_EVENT_PROBE], "ALARM:5") != NULL);
		EXPECT(run_until(&r, MILL_EVENT_ALARM, 1, 5));
		EXPECT_INT_EQ(r.last[MILL_EVENT_ALARM].code, 5);
		EXPECT_MSG(!strncmp(r.text[MILL_EVENT_ALARM], "Probe fail", 10) && !strstr(r.text[MILL_EVENT_ALARM], "ALARM"),
			   "the alarm's text is GRBL's words, the number is its code: %s", r.text[MILL_EVENT_ALARM]);
		run_until(&r, -1, 0, 0.5);  /* a report after the alarm */
		EXPECT_NEAR(mill_status(r.m)->mpos[2], -10, 1e-3);  /* it went the whole travel */
		EXPECT_INT_EQ(mill_status(r.m)->state, MILL_ALARM);
		const double by[3] = { -1, 0, 0 };
		EXPECT_INT_EQ(mill_jog(r.m, by, 1, true, 100), -EBUSY);  /* no jog in Alarm */
		EXPECT_OK(mill_unlock(r.m));
		const mill_event_t *done = command_done(&r, 1, MILL_REQUEST_UNLOCK, 5);
		EXPECT(done && done->code == 0);
		EXPECT(run_until_state(&r, MILL_IDLE, 5));
		EXPECT_OK(mill_home(r.m));  /* homing is off ($22 = 0): GRBL's error, with its text */
		done = command_done(&r, 2, MILL_REQUEST_HOME, 5);
		EXPECT(done && done->code == 5 && strstr(done->text, "not enabled") != NULL);
		EXPECT_INT_EQ(r.count[MILL_EVENT_LINE_ERROR], 0);
	}
	finish(&r, &s);
}

TEST(work_zero_sets_g54_and_the_work_position_at_once)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	if (connect_sim(&r, &s, "100", NULL)) {
		EXPECT_OK(mill_command(r.m, "G0 X-12.5 Y-40 Z-3"));
		EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 1, 5));
		settle_idle(&r, 5);
		const double zero[3] = { 0, 0, 5 }, bad[3] = { 0, 0, 0 };
		EXPECT_INT_EQ(mill_set_work_zero(r.m, 8, bad), -EINVAL);
		EXPECT_OK(mill_set_work_zero(r.m, 7, zero));
		const mill_event_t *done = command_done(&r, 2, MILL_REQUEST_WORK_ZERO, 5);
		if (done) {
			EXPECT_INT_EQ(done->code, 0);
			EXPECT_NEAR(mill_info(r.m)->g54[0], -12.5, 1e-3);
			EXPECT_NEAR(mill_info(r.m)->g54[1], -40, 1e-3);
			EXPECT_NEAR(mill_info(r.m)->g54[2], -8, 1e-3);
			for (int k = 0; k < 3; k++)  /* right in the event, before any WCO report */
				EXPECT_NEAR(done->status.wpos[k], zero[k], 1e-3);
		}
		const double only_x[3] = { 2, 99, 99 };
		EXPECT_OK(mill_set_work_zero(r.m, 1, only_x));
		EXPECT(command_done(&r, 3, MILL_REQUEST_WORK_ZERO, 5) != NULL);
		EXPECT_NEAR(mill_info(r.m)->g54[0], -14.5, 1e-3);
		EXPECT_NEAR(mill_info(r.m)->g54[1], -40, 1e-3);
		EXPECT_NEAR(mill_status(r.m)->wpos[0], 2, 1e-3);
		EXPECT_NEAR(mill_status(r.m)->wpos[2], 5, 1e-3);
		run_until(&r, -1, 0, 1.0);  /* and the reports agree */
		EXPECT_NEAR(mill_status(r.m)->wpos[0], 2, 1e-3);
		/* reports in work coordinates ($10 = 2: WPos and Bf), and a G10 sent
		 * as a plain command, as an operator's tool would: the machine
		 * position holds, the work position follows the new offset */
		EXPECT_OK(mill_command(r.m, "$10=2"));
		EXPECT_OK(mill_command(r.m, "G10 L20 P1 X0 Y0 Z0"));
		EXPECT_OK(mill_command(r.m, "$#"));
		EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 6, 5));
		for (int i = 0; i < 4; i++) {  /* report by report */
			unsigned states = r.count[MILL_EVENT_STATE];
			run_until(&r, -1, 0, 0.25);
			EXPECT_NEAR(mill_status(r.m)->mpos[0], -12.5, 1e-3);
			EXPECT_NEAR(mill_status(r.m)->mpos[2], -3, 1e-3);
			EXPECT_NEAR(mill_status(r.m)->wpos[0], 0, 1e-3);
			EXPECT_NEAR(mill_status(r.m)->wpos[2], 0, 1e-3);
			EXPECT_INT_EQ(r.count[MILL_EVENT_STATE], states);
		}
	}
	finish(&r, &s);
}

TEST(home_and_unlock_from_alarm)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	struct program prog;
	make_program(&prog, 40, 9);
	const char *const extra[] = { "--homing", "--alarm-at", "30", NULL };
	if (sim_start(&s, "100", extra) == 0 && open_driver(&r, &s, MILL_STREAM_COUNTING, false) == 0) {
		EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
		EXPECT_INT_EQ(mill_status(r.m)->state, MILL_ALARM);  /* homing on: locked at power-up */
		EXPECT_OK(mill_home(r.m));
		const mill_event_t *done = command_done(&r, 1, MILL_REQUEST_HOME, 10);
		EXPECT(done && done->code == 0);
		EXPECT(run_until_state(&r, MILL_IDLE, 5));
		EXPECT_NEAR(mill_status(r.m)->mpos[0], -1, 1e-9);
		EXPECT_OK(mill_start(r.m, (const char *const *)prog.lines, prog.n));
		const double by[3] = { -1, 0, 0 };
		EXPECT_INT_EQ(mill_jog(r.m, by, 1, true, 100), -EBUSY);  /* a program streams */
		EXPECT_INT_EQ(mill_command(r.m, "G0 Z5"), -EBUSY);
		EXPECT(run_until(&r, MILL_EVENT_ALARM, 1, 30));  /* the hard limit of --alarm-at */
		EXPECT_OK(mill_cancel(r.m));  /* a limit alarm takes nothing but a reset */
		EXPECT(run_until(&r, MILL_EVENT_CANCELLED, 1, 10));
		EXPECT_INT_EQ(mill_status(r.m)->state, MILL_ALARM);
		EXPECT_OK(mill_unlock(r.m));
		done = command_done(&r, 2, MILL_REQUEST_UNLOCK, 5);
		EXPECT(done && done->code == 0);
		EXPECT(run_until_state(&r, MILL_IDLE, 5));
		EXPECT_OK(mill_jog(r.m, by, 1, true, 100));
		EXPECT(command_done(&r, 3, MILL_REQUEST_JOG, 5) != NULL);
	}
	finish(&r, &s);
	free_program(&prog);
}

/* Waits for a report showing the spindle at `rpm`. */
static bool run_until_spindle(struct run *r, double rpm, double bound_s)
{
	uint64_t end = mono_usec() + (uint64_t)(bound_s * 1e6);
	while (fabs(mill_status(r->m)->spindle - rpm) > 0.5 && mono_usec() < end)
		run_until(r, -1, 0, 0.02);
	return fabs(mill_status(r->m)->spindle - rpm) <= 0.5;
}

/* Stops the spindle and expects COMMAND_DONE 0, FS speed 0, and that it stays so. */
static void expect_spindle_stopped(struct run *r, unsigned done_count)
{
	EXPECT_OK(mill_spindle_stop(r->m));
	const mill_event_t *done = command_done(r, done_count, MILL_REQUEST_SPINDLE_STOP, 10);
	EXPECT(done && done->code == 0 && done->status.spindle == 0);
	run_until(r, -1, 0, 0.6);  /* a few more reports: it stays off */
	EXPECT_NEAR(mill_status(r->m)->spindle, 0, 0);
}

TEST(spindle_stop_in_idle_hold_and_run)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	if (connect_sim(&r, &s, "10", NULL)) {
		/* Idle: M5 */
		EXPECT_OK(mill_command(r.m, "M3 S10000"));
		EXPECT(run_until(&r, MILL_EVENT_COMMAND_DONE, 1, 5));
		EXPECT(run_until_spindle(&r, 10000, 5));
		expect_spindle_stopped(&r, 2);
		EXPECT_INT_EQ(mill_status(r.m)->state, MILL_IDLE);
		EXPECT_OK(mill_spindle_stop(r.m));  /* already stopped: confirmed by the next report */
		EXPECT(command_done(&r, 3, MILL_REQUEST_SPINDLE_STOP, 5) != NULL);

		/* Hold: the spindle-stop override, once; cycle start turns it on again */
		struct program prog;
		make_program(&prog, 80, 21);
		EXPECT_OK(mill_start(r.m, (const char *const *)prog.lines, prog.n));
		EXPECT(run_until_spindle(&r, 12000, 10));
		EXPECT_OK(mill_hold(r.m));
		uint64_t end = mono_usec() + 5000000;
		while (!(mill_status(r.m)->state == MILL_HOLD && mill_status(r.m)->hold_complete) && mono_usec() < end)
			run_until(&r, -1, 0, 0.02);
		EXPECT(mill_status(r.m)->hold_complete);
		expect_spindle_stopped(&r, 4);
		EXPECT_OK(mill_spindle_stop(r.m));  /* a second stop in the same hold must not toggle it on */
		EXPECT(command_done(&r, 5, MILL_REQUEST_SPINDLE_STOP, 5) != NULL);
		run_until(&r, -1, 0, 0.6);
		EXPECT_NEAR(mill_status(r.m)->spindle, 0, 0);
		EXPECT_OK(mill_resume(r.m));
		EXPECT(run_until_spindle(&r, 12000, 5));

		/* Run: held first (GRBL ignores 0x9E in motion), then as in Hold */
		EXPECT(run_until_state(&r, MILL_RUN, 5));
		expect_spindle_stopped(&r, 6);
		EXPECT_INT_EQ(mill_status(r.m)->state, MILL_HOLD);
		EXPECT_INT_EQ(r.count[MILL_EVENT_DONE], 0);
		free_program(&prog);
	}
	finish(&r, &s);
}

/* The daemon's way with an alarm: cancel at once. */
static void cancel_on_alarm(struct run *r, const mill_event_t *ev)
{
	if (ev->kind == MILL_EVENT_ALARM)
		EXPECT_OK(mill_cancel(r->m));
}

TEST(connecting_while_the_controller_homes_cancels_without_a_false_timeout)
{
	struct sim s = { 0 };
	struct run r = { 0 };
	const char *const extra[] = { "--homing", NULL };
	if (sim_start(&s, "1", extra) == 0 && open_driver(&r, &s, MILL_STREAM_COUNTING, false) == 0) {
		EXPECT(run_until(&r, MILL_EVENT_CONNECTED, 1, 10));
		EXPECT_OK(mill_home(r.m));  /* about 40 s at --speed 1 */
		run_until(&r, -1, 0, 0.3);
		mill_close(r.m);
		/* A new connection finds no banner and no answer to `?` (GRBL is
		 * silent while homing), resets — ALARM:6 — and connects. */
		struct run r2 = { .hook = cancel_on_alarm };
		EXPECT_OK(open_driver(&r2, &s, MILL_STREAM_COUNTING, false));
		EXPECT(run_until(&r2, MILL_EVENT_CONNECTED, 1, 15));
		EXPECT_INT_EQ(r2.last[MILL_EVENT_ALARM].code, 6);
		EXPECT_INT_EQ(r2.count[MILL_EVENT_CANCELLED], 1);
		EXPECT_INT_EQ(r2.last[MILL_EVENT_CANCELLED].code, 0);
		EXPECT_MSG(strstr(r2.text[MILL_EVENT_CANCELLED], "not answering") == NULL, "cancel: %s",
			   r2.text[MILL_EVENT_CANCELLED]);
		run_until(&r2, -1, 0, 3.0);  /* no late timeout either */
		EXPECT_INT_EQ(r2.count[MILL_EVENT_CANCELLED], 1);
		EXPECT_INT_EQ(mill_status(r2.m)->state, MILL_ALARM);
		r.m = r2.m;
	}
	finish(&r, &s);
}
