/*
 * test_linuxcnc.c — the LinuxCNC driver (drivers/linuxcnc.c) against real
 * LinuxCNC, plus its text helpers and a small TCP server of our own for the
 * handshake failures a real LinuxCNC is hard to provoke.
 *
 * The real one is tests/linuxcnc/sim.ini: a headless LinuxCNC (DISPLAY =
 * linuxcncrsh, motion loopback, no GUI) that tests/linuxcnc/run-sim.sh
 * starts in POSIX non-realtime mode as an unprivileged user. It is started
 * once, by the first test that needs it, and shut down (linuxcncrsh's
 * `shutdown`) when the program exits. Its HAL records X Y Z at every servo
 * period while the tool is below the plate surface (pits.samples), so a
 * test knows where LinuxCNC really drilled: a pit is a run of samples at
 * one X Y, its depth their lowest Z. Its e-stop chain has a HAL input the
 * e-stop test opens with halcmd, as a real e-stop button would.
 *
 * Programs are written here in pitmill's linuxcnc dialect (one G81 line
 * per pit, planner/output/gcode.c), so the plan is known exactly. Time
 * bounds only stop a broken test from hanging; nothing asserts how fast
 * anything was.
 */
#include "drivers/linuxcnc.h"
#include "drivers/mill.h"
#include "tests/harness.h"

#include "common/fileio.h"
#include "common/macro.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

/* ---------------------------------------------------------------- text helpers */

TEST(address_defaults_and_passwords)
{
	linuxcnc_address_t a;
	char err[256];
	ASSERT_OK(linuxcnc_parse_address("localhost", &a, err, sizeof err));
	EXPECT_STR_EQ(a.host, "localhost");
	EXPECT_STR_EQ(a.port, "5007");
	EXPECT_STR_EQ(a.connect_pw, "EMC");
	EXPECT_STR_EQ(a.enable_pw, "EMCTOO");
	ASSERT_OK(linuxcnc_parse_address("secret:more@127.0.0.1:5123", &a, err, sizeof err));
	EXPECT_STR_EQ(a.host, "127.0.0.1");
	EXPECT_STR_EQ(a.port, "5123");
	EXPECT_STR_EQ(a.connect_pw, "secret");
	EXPECT_STR_EQ(a.enable_pw, "more");
	EXPECT_INT_EQ(linuxcnc_parse_address("localhost:99999", &a, err, sizeof err), -EINVAL);
	EXPECT(strstr(err, "'localhost:99999'") && strstr(err, "1 to 65535"));
	EXPECT_INT_EQ(linuxcnc_parse_address("onlyone@localhost", &a, err, sizeof err), -EINVAL);
	EXPECT(strstr(err, "CONNECTPW:ENABLEPW"));
	EXPECT_INT_EQ(linuxcnc_parse_address(":5007", &a, err, sizeof err), -EINVAL);
	EXPECT(strstr(err, "no host"));
}

TEST(replies_as_linuxcnc_sends_them)
{
	linuxcnc_reply_t r;
	ASSERT_OK(linuxcnc_parse_reply("JOINT_HOMED YES YES YES NO NO NO", &r));
	EXPECT_STR_EQ(r.key, "JOINT_HOMED");
	EXPECT_INT_EQ(r.n_words, 6);
	EXPECT_STR_EQ(r.word[2], "YES");
	EXPECT_STR_EQ(r.word[3], "NO");
	EXPECT(!r.nak);
	ASSERT_OK(linuxcnc_parse_reply("SET MODE NAK", &r));
	EXPECT_STR_EQ(r.key, "SET");
	EXPECT(r.nak);
	ASSERT_OK(linuxcnc_parse_reply("GET BOGUS NAK", &r));
	EXPECT(r.nak);
	ASSERT_OK(linuxcnc_parse_reply("ERROR Unable to open file </tmp/x.ngc>", &r));
	EXPECT_STR_EQ(r.key, "ERROR");
	EXPECT_STR_EQ(r.rest, "Unable to open file </tmp/x.ngc>");
	ASSERT_OK(linuxcnc_parse_reply("PROGRAM /tmp/Mixed Case.ngc", &r));
	EXPECT_STR_EQ(r.rest, "/tmp/Mixed Case.ngc");
	EXPECT_INT_EQ(linuxcnc_parse_reply("", &r), -EBADMSG);
}

TEST(which_lines_move)
{
	EXPECT(linuxcnc_line_moves("X20.000 Y10.000 Z-0.600"));
	EXPECT(linuxcnc_line_moves("G99 G81 X1 Y2 Z-0.3 R0.5 F300"));
	EXPECT(linuxcnc_line_moves("G0 Z5"));
	EXPECT(!linuxcnc_line_moves("(plate 40x40 mm, origin corner, linuxcnc, machine XYZ)"));
	EXPECT(!linuxcnc_line_moves("M2"));
	EXPECT(!linuxcnc_line_moves("G80"));
	EXPECT(!linuxcnc_line_moves("M5 ; stop Z"));
}

TEST(ini_joints)
{
	EXPECT_INT_EQ(linuxcnc_ini_joints("[EMC]\nJOINTS = 9\n[KINS]\nKINEMATICS = trivkins\nJOINTS = 4  # gantry\n"), 4);
	EXPECT_INT_EQ(linuxcnc_ini_joints("[KINS]\nKINEMATICS = trivkins\n"), -ENOENT);
}

/* ---------------------------------------------------------------- a poll loop */

struct rec {
	int n[16];
	int last_code, alarm_code, command_code;
	mill_request_t command_request;
	size_t executed;
	bool went_back;
	char text[512], alarm_text[512], command_text[512];
};

static void on_event(void *userdata, const mill_event_t *ev)
{
	struct rec *r = userdata;
	if ((unsigned)ev->kind < ARRAY_SIZE(r->n))
		r->n[ev->kind]++;
	if (ev->lines_executed < r->executed && ev->kind == MILL_EVENT_PROGRESS)
		r->went_back = true;
	r->executed = ev->lines_executed;
	r->last_code = ev->code;
	snprintf(r->text, sizeof r->text, "%s", ev->text);
	if (ev->kind == MILL_EVENT_ALARM) {
		r->alarm_code = ev->code;
		snprintf(r->alarm_text, sizeof r->alarm_text, "%s", ev->text);
	}
	if (ev->kind == MILL_EVENT_COMMAND_DONE) {
		r->command_code = ev->code;
		r->command_request = ev->request;
		snprintf(r->command_text, sizeof r->command_text, "%s", ev->text);
	}
}

static uint64_t now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000 + (uint64_t)ts.tv_nsec / 1000000;
}

/* Runs the driver until *count exceeds `above` (an event of that kind
 * came) or timeout_s passes; true if it came. */
static bool run_until(mill_t *m, const int *count, int above, int timeout_s)
{
	uint64_t end = now_ms() + (uint64_t)timeout_s * 1000;
	while (*count <= above && now_ms() < end)
		if (mill_poll_once(m, -1, 100) < 0)
			return false;
	return *count > above;
}

static bool run_until_state(mill_t *m, mill_state_t state, bool hold_complete, int timeout_s)
{
	uint64_t end = now_ms() + (uint64_t)timeout_s * 1000;
	while (now_ms() < end) {
		const mill_status_t *st = mill_status(m);
		if (st->state == state && (!hold_complete || st->hold_complete))
			return true;
		if (mill_poll_once(m, -1, 100) < 0)
			return false;
	}
	return false;
}

/* ---------------------------------------------------------------- a fake linuxcncrsh */

/* Answers a hello with `hello_reply` and everything else with NAK: enough
 * to see the driver refuse to go on with a message a person can act on. */
struct fake {
	int listen_fd, port;
	const char *hello_reply;
	pthread_t thread;
};

static void *fake_serve(void *arg)
{
	struct fake *f = arg;
	int c = accept(f->listen_fd, NULL, NULL);
	if (c < 0)
		return NULL;
	char buf[1024];
	size_t len = 0;
	ssize_t n;
	while ((n = read(c, buf + len, sizeof buf - 1 - len)) > 0) {
		len += (size_t)n;
		buf[len] = 0;
		char *nl;
		while ((nl = strstr(buf, "\r\n"))) {
			*nl = 0;
			char reply[256];
			if (!strncmp(buf, "hello", 5))
				snprintf(reply, sizeof reply, "%s\r\n", f->hello_reply);
			else if (!strcmp(buf, "set echo off"))
				snprintf(reply, sizeof reply, "set echo off\r\n");
			else if (!strcmp(buf, "set verbose on"))
				snprintf(reply, sizeof reply, "SET VERBOSE ACK\n\r");
			else
				snprintf(reply, sizeof reply, "%.3s %s NAK\n\r", buf, "ENABLE");
			if (send(c, reply, strlen(reply), MSG_NOSIGNAL) < 0)
				break;
			len -= (size_t)(nl + 2 - buf);
			memmove(buf, nl + 2, len + 1);
		}
	}
	close(c);
	return NULL;
}

static int fake_start(struct fake *f, const char *hello_reply)
{
	f->hello_reply = hello_reply;
	f->listen_fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK) };
	socklen_t len = sizeof sa;
	if (f->listen_fd < 0 || bind(f->listen_fd, (struct sockaddr *)&sa, sizeof sa) < 0 || listen(f->listen_fd, 1) < 0 ||
	    getsockname(f->listen_fd, (struct sockaddr *)&sa, &len) < 0)
		return -errno;
	f->port = ntohs(sa.sin_port);
	return -pthread_create(&f->thread, NULL, fake_serve, f);
}

static void fake_stop(struct fake *f)
{
	shutdown(f->listen_fd, SHUT_RDWR);
	close(f->listen_fd);
	pthread_join(f->thread, NULL);
}

static int open_driver(const char *device, struct rec *r, mill_t **m)
{
	mill_config_t cfg;
	mill_config_defaults(&cfg);
	char err[256];
	int k = mill_config_set(&cfg, "driver", "linuxcnc", err, sizeof err);
	if (k >= 0)
		k = mill_config_set(&cfg, "device", device, err, sizeof err);
	if (k < 0)
		return k;
	cfg.connect_timeout_ms = 10000;
	cfg.stall_timeout_ms = 10000;
	return mill_open(&cfg, on_event, r, m);
}

static void handshake_refused(const char *hello, const char *expect_text)
{
	struct fake f;
	ASSERT_OK(fake_start(&f, hello));
	char device[64];
	snprintf(device, sizeof device, "127.0.0.1:%d", f.port);
	struct rec r = { 0 };
	mill_t *m = NULL;
	ASSERT_OK(open_driver(device, &r, &m));
	EXPECT(run_until(m, &r.n[MILL_EVENT_DISCONNECTED], 0, 20));
	EXPECT_INT_EQ(r.n[MILL_EVENT_CONNECTED], 0);
	EXPECT_MSG(strstr(r.text, expect_text), "expected '%s' in '%s'", expect_text, r.text);
	mill_close(m);
	fake_stop(&f);
}

TEST(wrong_connect_password_is_named)
{
	handshake_refused("HELLO NAK", "connect password");
}

TEST(wrong_enable_password_is_named)
{
	handshake_refused("HELLO ACK EMCNETSVR 1.1", "enable password");
}

TEST(nobody_listening_is_an_error_at_open)
{
	struct fake f;
	ASSERT_OK(fake_start(&f, "HELLO NAK"));
	char device[64];
	snprintf(device, sizeof device, "127.0.0.1:%d", f.port);
	fake_stop(&f);  /* the port is free again: nothing listens */
	struct rec r = { 0 };
	mill_t *m = NULL;
	int k = open_driver(device, &r, &m);
	if (k == 0) {  /* the refusal may also come after a non-blocking connect */
		EXPECT(run_until(m, &r.n[MILL_EVENT_DISCONNECTED], 0, 20));
		EXPECT(strstr(r.text, "cannot connect"));
		mill_close(m);
	} else {
		EXPECT_INT_EQ(k, -ECONNREFUSED);
	}
}

/* ---------------------------------------------------------------- real LinuxCNC */

static struct {
	bool tried, up;
	pid_t pid;
	int port;
	char dir[256], why[512];
} lc;

static int tcp_connect(int port)
{
	int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	struct sockaddr_in sa = { .sin_family = AF_INET, .sin_port = htons((uint16_t)port),
				  .sin_addr.s_addr = htonl(INADDR_LOOPBACK) };
	if (fd >= 0 && connect(fd, (struct sockaddr *)&sa, sizeof sa) == 0)
		return fd;
	if (fd >= 0)
		close(fd);
	return -1;
}

/* Shuts LinuxCNC down the way linuxcncrsh offers (the linuxcnc script waits
 * for its display to exit before it acts on signals). */
static void linuxcnc_shutdown(void)
{
	if (!lc.pid)
		return;
	int fd = tcp_connect(lc.port);
	if (fd >= 0) {
		static const char bye[] = "hello EMC test 1.0\r\nset enable EMCTOO\r\nshutdown\r\n";
		if (send(fd, bye, sizeof bye - 1, MSG_NOSIGNAL) < 0)
			perror("linuxcnc shutdown");
		char buf[256];
		struct pollfd p = { .fd = fd, .events = POLLIN };
		while (poll(&p, 1, 5000) > 0 && read(fd, buf, sizeof buf) > 0)
			;
		close(fd);
	}
	for (int i = 0; i < 300; i++) {
		if (waitpid(lc.pid, NULL, WNOHANG) == lc.pid) {
			lc.pid = 0;
			return;
		}
		usleep(100000);
	}
	kill(-lc.pid, SIGKILL);
	waitpid(lc.pid, NULL, 0);
	lc.pid = 0;
}

static bool linuxcnc_up(void)
{
	if (lc.tried)
		return lc.up;
	lc.tried = true;
	if (access("/usr/bin/linuxcnc", X_OK) < 0 || access("/usr/bin/linuxcncrsh", X_OK) < 0) {
		snprintf(lc.why, sizeof lc.why, "LinuxCNC (Debian linuxcnc-uspace) is not installed");
		return false;
	}
	const char *src = getenv("PITMILL_SOURCE") ? getenv("PITMILL_SOURCE") : ".";
	char script[512];
	snprintf(script, sizeof script, "%s/tests/linuxcnc/run-sim.sh", src);
	snprintf(lc.dir, sizeof lc.dir, "/tmp/pitmill-lcnc-XXXXXX");
	if (!mkdtemp(lc.dir) || chmod(lc.dir, 0755) < 0) {
		snprintf(lc.why, sizeof lc.why, "cannot make a directory for LinuxCNC: %s", strerror(errno));
		return false;
	}
	lc.port = 20000 + getpid() % 20000;
	char log[300], port[16];
	snprintf(log, sizeof log, "%s.log", lc.dir);
	snprintf(port, sizeof port, "%d", lc.port);
	lc.pid = fork();
	if (lc.pid == 0) {
		setpgid(0, 0);
		int fd = open(log, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
		if (fd >= 0) {
			dup2(fd, STDOUT_FILENO);
			dup2(fd, STDERR_FILENO);
		}
		execl(script, script, lc.dir, port, (char *)NULL);
		_exit(127);
	}
	atexit(linuxcnc_shutdown);
	/* run-sim.sh may first wait for another test's LinuxCNC to exit. */
	for (int i = 0; i < 1200; i++) {
		int fd = tcp_connect(lc.port);
		if (fd >= 0) {
			close(fd);
			lc.up = true;
			return true;
		}
		if (waitpid(lc.pid, NULL, WNOHANG) == lc.pid) {
			lc.pid = 0;
			break;
		}
		usleep(100000);
	}
	snprintf(lc.why, sizeof lc.why, "the headless LinuxCNC of tests/linuxcnc did not come up; see %s", log);
	return false;
}

/* Another linuxcncrsh client (an operator's screen) takes control: the
 * last session to `set enable` is the only one LinuxCNC obeys. */
static void steal_control(void)
{
	int fd = tcp_connect(lc.port);
	if (fd < 0)
		return;
	static const char take[] = "hello EMC operator 1.0\r\nset verbose on\r\nset enable EMCTOO\r\n";
	if (send(fd, take, sizeof take - 1, MSG_NOSIGNAL) < 0)
		perror("steal_control");
	char buf[512] = "";
	size_t len = 0;
	struct pollfd p = { .fd = fd, .events = POLLIN };
	while (!strstr(buf, "SET ENABLE ACK") && len < sizeof buf - 1 && poll(&p, 1, 5000) > 0) {
		ssize_t n = read(fd, buf + len, sizeof buf - 1 - len);
		if (n <= 0)
			break;
		len += (size_t)n;
		buf[len] = 0;
	}
	close(fd);
}

static int halcmd(const char *a, const char *b, const char *c, char *out, size_t outsz)
{
	int p[2];
	if (pipe(p) < 0)
		return -errno;
	pid_t pid = fork();
	if (pid == 0) {
		dup2(p[1], STDOUT_FILENO);
		close(p[0]);
		execlp("halcmd", "halcmd", a, b, c, (char *)NULL);
		_exit(127);
	}
	close(p[1]);
	size_t n = 0;
	ssize_t k;
	while (out && n < outsz - 1 && (k = read(p[0], out + n, outsz - 1 - n)) > 0)
		n += (size_t)k;
	if (out)
		out[n] = 0;
	close(p[0]);
	int status;
	waitpid(pid, &status, 0);
	return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : -EIO;
}

struct program {
	char *lines[128];
	size_t n;
	double pits[32][3];
	size_t pit_line[32], n_pits;
};

static void add(struct program *p, const char *fmt, ...) _printf_(2, 3);
static void add(struct program *p, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	if (vasprintf(&p->lines[p->n++], fmt, ap) < 0)
		abort();
	va_end(ap);
}

static void program_free(struct program *p)
{
	for (size_t i = 0; i < p->n; i++)
		free(p->lines[i]);
	p->n = 0;
}

/* A grid of pits in the linuxcnc dialect, from pit `first` on (a resumed
 * job's remainder program starts at its first unconfirmed pit). */
static void grid_program(struct program *p, size_t first)
{
	*p = (struct program){ 0 };
	for (size_t i = 0; i < 16; i++) {
		p->pits[i][0] = 10 + 6.0 * (double)(i % 4);
		p->pits[i][1] = 10 + 6.0 * (double)(i / 4);
		p->pits[i][2] = -(0.3 + 0.05 * (double)i);
	}
	p->n_pits = 16;
	add(p, "(pitmill job test-grid)");
	add(p, "G21 G90 G17 G94 G40 G49 G80");
	add(p, "G64 P0.01");
	add(p, "G54");
	add(p, "G0 Z5.000");
	add(p, "M3 S9000");
	add(p, "G0 X%.3f Y%.3f", p->pits[first][0], p->pits[first][1]);
	for (size_t i = 0; i < p->n_pits; i++)
		p->pit_line[i] = SIZE_MAX;
	for (size_t i = first; i < p->n_pits; i++) {
		p->pit_line[i] = p->n;
		if (i == first)
			add(p, "G99 G81 X%.3f Y%.3f Z%.3f R0.500 F300", p->pits[i][0], p->pits[i][1], p->pits[i][2]);
		else
			add(p, "X%.3f Y%.3f Z%.3f", p->pits[i][0], p->pits[i][1], p->pits[i][2]);
	}
	add(p, "G80");
	add(p, "G0 Z5.000");
	add(p, "M5");
	add(p, "M2");
}

/* Pits as LinuxCNC drilled them: runs of samples at one X Y, from byte
 * `from` of pits.samples on. */
static size_t drilled(size_t from, double (*pits)[3], size_t max)
{
	char path[300];
	snprintf(path, sizeof path, "%s/pits.samples", lc.dir);
	_cleanup_fclose_ FILE *f = fopen(path, "re");
	if (!f || fseek(f, (long)from, SEEK_SET) < 0)
		return 0;
	size_t n = 0;
	double x, y, z;
	while (fscanf(f, "%lf %lf %lf", &x, &y, &z) == 3) {
		if (n && fabs(pits[n - 1][0] - x) < 1e-4 && fabs(pits[n - 1][1] - y) < 1e-4) {
			pits[n - 1][2] = MIN(pits[n - 1][2], z);
		} else if (n < max) {
			pits[n][0] = x, pits[n][1] = y, pits[n][2] = z;
			n++;
		}
	}
	return n;
}

static size_t samples_size(void)
{
	char path[300];
	snprintf(path, sizeof path, "%s/pits.samples", lc.dir);
	struct stat st;
	return stat(path, &st) == 0 ? (size_t)st.st_size : 0;
}

/* Connected to the real LinuxCNC, homed and idle. */
static mill_t *ready_driver(struct rec *r)
{
	char device[64];
	snprintf(device, sizeof device, "127.0.0.1:%d", lc.port);
	mill_t *m = NULL;
	if (open_driver(device, r, &m) < 0)
		return NULL;
	if (!run_until(m, &r->n[MILL_EVENT_CONNECTED], 0, 30)) {
		mill_close(m);
		return NULL;
	}
	if (mill_status(m)->state != MILL_IDLE) {
		int done = r->n[MILL_EVENT_COMMAND_DONE];
		if (mill_home(m) < 0 || !run_until(m, &r->n[MILL_EVENT_COMMAND_DONE], done, 30) || r->command_code != 0 ||
		    !run_until_state(m, MILL_IDLE, false, 10)) {
			mill_close(m);
			return NULL;
		}
	}
	return m;
}

/* A homed driver running the grid program from its first pit; `from` is
 * where its samples begin. NULL (the driver closed) if any step failed. */
static mill_t *start_grid(struct rec *r, struct program *p, size_t *from)
{
	mill_t *m = ready_driver(r);
	if (!m)
		return NULL;
	grid_program(p, 0);
	*from = samples_size();
	if (mill_start(m, (const char *const *)p->lines, p->n) < 0) {
		program_free(p);
		mill_close(m);
		return NULL;
	}
	return m;
}

#define NEED_LINUXCNC()                                                       \
	do {                                                                  \
		if (!linuxcnc_up())                                           \
			SKIP(lc.why);                                         \
	} while (0)

/* Every pit of `p` from `first` on is in `got` at its place and depth. */
static void expect_pits_drilled(const struct program *p, size_t first, double (*got)[3], size_t n_got)
{
	for (size_t i = first; i < p->n_pits; i++) {
		bool found = false;
		for (size_t k = 0; k < n_got && !found; k++)
			found = fabs(got[k][0] - p->pits[i][0]) < 1e-3 && fabs(got[k][1] - p->pits[i][1]) < 1e-3 &&
				fabs(got[k][2] - p->pits[i][2]) < 2e-3;
		EXPECT_MSG(found, "pit %zu (%.3f %.3f %.3f) was not drilled to its depth", i, p->pits[i][0], p->pits[i][1],
			   p->pits[i][2]);
	}
}

/* Nothing was drilled anywhere but at a pit of the plan, nor deeper. */
static void expect_only_planned(const struct program *p, double (*got)[3], size_t n_got)
{
	for (size_t k = 0; k < n_got; k++) {
		bool planned = false;
		for (size_t i = 0; i < p->n_pits && !planned; i++)
			planned = fabs(got[k][0] - p->pits[i][0]) < 1e-3 && fabs(got[k][1] - p->pits[i][1]) < 1e-3 &&
				  got[k][2] >= p->pits[i][2] - 2e-3;
		EXPECT_MSG(planned, "LinuxCNC went below the surface at %.3f %.3f to %.3f, not a planned pit", got[k][0],
			   got[k][1], got[k][2]);
	}
}

TEST(linuxcnc_refuses_a_job_until_homed)
{
	NEED_LINUXCNC();
	char device[64];
	snprintf(device, sizeof device, "127.0.0.1:%d", lc.port);
	struct rec r = { 0 };
	mill_t *m = NULL;
	ASSERT_OK(open_driver(device, &r, &m));
	ASSERT(run_until(m, &r.n[MILL_EVENT_CONNECTED], 0, 30));
	EXPECT(strstr(mill_info(m)->firmware, "LinuxCNC"));
	/* LinuxCNC starts in e-stop, nothing homed. */
	EXPECT_INT_EQ(mill_status(m)->state, MILL_ALARM);
	struct program p;
	grid_program(&p, 0);
	EXPECT_INT_EQ(mill_start(m, (const char *const *)p.lines, p.n), -EPERM);
	ASSERT_OK(mill_unlock(m));
	ASSERT(run_until(m, &r.n[MILL_EVENT_COMMAND_DONE], 0, 30));
	EXPECT_INT_EQ(r.command_code, 0);
	ASSERT(run_until_state(m, MILL_ALARM, false, 5));
	EXPECT_INT_EQ(mill_status(m)->alarm, 5);  /* machine on, not homed */
	EXPECT_INT_EQ(mill_start(m, (const char *const *)p.lines, p.n), -EPERM);
	ASSERT_OK(mill_home(m));
	ASSERT(run_until(m, &r.n[MILL_EVENT_COMMAND_DONE], 1, 30));
	EXPECT_INT_EQ(r.command_code, 0);
	EXPECT(run_until_state(m, MILL_IDLE, false, 10));
	program_free(&p);
	mill_close(m);
}

TEST(linuxcnc_program_completes_every_pit_in_place)
{
	NEED_LINUXCNC();
	struct rec r = { 0 };
	struct program p;
	size_t from;
	mill_t *m = start_grid(&r, &p, &from);
	ASSERT(m);
	EXPECT(run_until(m, &r.n[MILL_EVENT_DONE], 0, 120));
	EXPECT_INT_EQ(r.n[MILL_EVENT_ALARM], 0);
	EXPECT_INT_EQ(r.n[MILL_EVENT_LINE_ERROR], 0);
	EXPECT_INT_EQ(r.executed, p.n);
	EXPECT(r.n[MILL_EVENT_PROGRESS] > 3);  /* progress came pit by pit, not all at the end */
	EXPECT(!r.went_back);
	double got[64][3];
	size_t n = drilled(from, got, 64);
	EXPECT_INT_EQ(n, p.n_pits);
	expect_pits_drilled(&p, 0, got, n);
	expect_only_planned(&p, got, n);
	program_free(&p);
	mill_close(m);
}

TEST(linuxcnc_hold_then_resume)
{
	NEED_LINUXCNC();
	struct rec r = { 0 };
	struct program p;
	size_t from;
	mill_t *m = start_grid(&r, &p, &from);
	ASSERT(m);
	ASSERT(run_until(m, &r.n[MILL_EVENT_PROGRESS], 2, 60));
	EXPECT_INT_EQ(mill_resume(m), -EAGAIN);  /* nothing is held */
	steal_control();  /* the hold must take it back */
	ASSERT_OK(mill_hold(m));
	ASSERT(run_until_state(m, MILL_HOLD, true, 20));
	size_t held_at = r.executed;
	double pos[3];
	memcpy(pos, mill_status(m)->mpos, sizeof pos);
	/* Held means held: a few reports later nothing has moved. */
	for (int i = 0; i < 8; i++)
		mill_poll_once(m, -1, 100);
	EXPECT_INT_EQ(mill_status(m)->state, MILL_HOLD);
	EXPECT(!memcmp(pos, mill_status(m)->mpos, sizeof pos));
	EXPECT_INT_EQ(r.executed, held_at);
	ASSERT_OK(mill_resume(m));
	EXPECT(run_until(m, &r.n[MILL_EVENT_DONE], 0, 120));
	EXPECT_INT_EQ(r.executed, p.n);
	double got[64][3];
	size_t n = drilled(from, got, 64);
	expect_pits_drilled(&p, 0, got, n);
	expect_only_planned(&p, got, n);
	program_free(&p);
	mill_close(m);
}

TEST(linuxcnc_cancel_aborts_with_spindle_off)
{
	NEED_LINUXCNC();
	struct rec r = { 0 };
	struct program p;
	size_t from;
	mill_t *m = start_grid(&r, &p, &from);
	ASSERT(m);
	ASSERT(run_until(m, &r.n[MILL_EVENT_PROGRESS], 2, 60));
	char on[64];
	ASSERT_OK(halcmd("getp", "spindle.0.on", NULL, on, sizeof on));
	EXPECT(strstr(on, "TRUE"));
	ASSERT_OK(mill_cancel(m));
	ASSERT(run_until(m, &r.n[MILL_EVENT_CANCELLED], 0, 20));
	EXPECT_INT_EQ(r.n[MILL_EVENT_DONE], 0);
	EXPECT(r.executed < p.n);
	EXPECT_INT_EQ(mill_status(m)->state, MILL_IDLE);
	ASSERT_OK(halcmd("getp", "spindle.0.on", NULL, on, sizeof on));
	EXPECT(strstr(on, "FALSE"));
	/* The machine takes the next job at once. */
	ASSERT_OK(mill_start(m, (const char *const *)p.lines, p.n));
	EXPECT(run_until(m, &r.n[MILL_EVENT_DONE], 0, 120));
	program_free(&p);
	mill_close(m);
}

TEST(linuxcnc_estop_mid_program_then_resume_from_first_unconfirmed_pit)
{
	NEED_LINUXCNC();
	struct rec r = { 0 };
	struct program p;
	size_t from;
	mill_t *m = start_grid(&r, &p, &from);
	ASSERT(m);
	ASSERT(run_until(m, &r.n[MILL_EVENT_PROGRESS], 4, 60));
	ASSERT_OK(halcmd("setp", "estop_button.in1", "0", NULL, 0));
	EXPECT(run_until(m, &r.n[MILL_EVENT_ALARM], 0, 20));
	EXPECT_INT_EQ(r.alarm_code, 1);
	EXPECT_MSG(strstr(r.alarm_text, "e-stop"), "alarm text: %s", r.alarm_text);
	EXPECT_INT_EQ(r.n[MILL_EVENT_DONE], 0);
	size_t executed = r.executed;
	/* What the daemon does with an alarm: cancel; the machine stays in alarm. */
	ASSERT_OK(mill_cancel(m));
	EXPECT(run_until(m, &r.n[MILL_EVENT_CANCELLED], 0, 20));
	EXPECT_INT_EQ(mill_status(m)->state, MILL_ALARM);
	/* Every pit counted as executed was drilled to its depth. */
	double got[64][3];
	size_t n = drilled(from, got, 64);
	size_t first = 0;
	while (first < p.n_pits && p.pit_line[first] < executed)
		first++;
	ASSERT(first > 0 && first < p.n_pits);
	struct program done = p;
	done.n_pits = first;
	expect_pits_drilled(&done, 0, got, n);

	/* While the button is down the machine cannot be unlocked. */
	ASSERT_OK(mill_unlock(m));
	ASSERT(run_until(m, &r.n[MILL_EVENT_COMMAND_DONE], 0, 20));
	EXPECT(r.command_code < 0);
	EXPECT_MSG(strstr(r.command_text, "e-stop"), "unlock refused with: %s", r.command_text);
	/* Released: home keeps LinuxCNC's homes (no re-homing moves zero). */
	ASSERT_OK(halcmd("setp", "estop_button.in1", "1", NULL, 0));
	double pos[3];
	memcpy(pos, mill_status(m)->mpos, sizeof pos);
	ASSERT_OK(mill_home(m));
	ASSERT(run_until(m, &r.n[MILL_EVENT_COMMAND_DONE], 1, 30));
	EXPECT_INT_EQ(r.command_code, 0);
	ASSERT(run_until_state(m, MILL_IDLE, false, 10));
	EXPECT_NEAR(mill_status(m)->mpos[0], pos[0], 1e-6);
	EXPECT_NEAR(mill_status(m)->mpos[1], pos[1], 1e-6);

	/* The remainder program, as pitmilld builds it from the journal. */
	struct program rest;
	grid_program(&rest, first);
	size_t from2 = samples_size();
	ASSERT_OK(mill_start(m, (const char *const *)rest.lines, rest.n));
	EXPECT(run_until(m, &r.n[MILL_EVENT_DONE], 0, 120));
	double got2[64][3];
	size_t n2 = drilled(from2, got2, 64);
	EXPECT_INT_EQ(n2, p.n_pits - first);
	expect_pits_drilled(&p, first, got2, n2);
	expect_only_planned(&p, got, n);
	expect_only_planned(&p, got2, n2);
	program_free(&rest);
	program_free(&p);
	mill_close(m);
}

TEST(linuxcnc_spindle_stop_mid_program)
{
	NEED_LINUXCNC();
	struct rec r = { 0 };
	struct program p;
	size_t from;
	mill_t *m = start_grid(&r, &p, &from);
	ASSERT(m);
	bool moving = run_until(m, &r.n[MILL_EVENT_PROGRESS], 2, 60);
	EXPECT_MSG(moving, "no progress: %d alarms (%s), %d line errors, %d done, last event text '%s'",
		   r.n[MILL_EVENT_ALARM], r.alarm_text, r.n[MILL_EVENT_LINE_ERROR], r.n[MILL_EVENT_DONE], r.text);
	if (!moving)
		return;
	int done = r.n[MILL_EVENT_COMMAND_DONE];
	ASSERT_OK(mill_spindle_stop(m));
	ASSERT(run_until(m, &r.n[MILL_EVENT_COMMAND_DONE], done, 20));
	EXPECT_INT_EQ(r.command_request, MILL_REQUEST_SPINDLE_STOP);
	EXPECT_INT_EQ(r.command_code, 0);
	/* LinuxCNC takes no spindle command in auto mode: the program was aborted. */
	EXPECT(run_until(m, &r.n[MILL_EVENT_CANCELLED], 0, 20));
	EXPECT_INT_EQ(r.n[MILL_EVENT_DONE], 0);
	char on[64];
	ASSERT_OK(halcmd("getp", "spindle.0.on", NULL, on, sizeof on));
	EXPECT(strstr(on, "FALSE"));
	EXPECT_INT_EQ(mill_jog(m, (const double[3]){ 1, 0, 0 }, 1, true, 100), -EOPNOTSUPP);
	program_free(&p);
	mill_close(m);
}
