/*
 * vfd_rig.h — a VFD on a Modbus link for tests and benchmarks: starts
 * tests/peers/vfd_server.py (pymodbus) as one of the built-in drives,
 * serving TCP on 127.0.0.1 or RTU on one end of a socat pty pair, and
 * checks that it really answers before anyone relies on it (pymodbus's
 * serial server only logs, at debug level, a port it failed to open).
 *
 * Header-only (static inline) because tests/unit/ and bench/ programs are
 * built from single files.
 */
#ifndef PITMILL_TESTS_PEERS_VFD_RIG_H
#define PITMILL_TESTS_PEERS_VFD_RIG_H

#include "common/fileio.h"
#include "drivers/vfd_map.h"

#include <errno.h>
#include <fcntl.h>
#include <modbus.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#define PYTHON "/usr/bin/python3"
#define SOCAT "/usr/bin/socat"

/* ------------------------------------------------------------ processes */

static inline void kill_process(pid_t *pid)
{
	if (*pid > 0) {
		kill(*pid, SIGKILL);
		waitpid(*pid, NULL, 0);
	}
	*pid = -1;
}

static inline pid_t spawn(char *const argv[], const char *output)
{
	pid_t pid = fork();
	if (pid == 0) {
		int fd = open(output, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
		if (fd >= 0) {
			dup2(fd, 1);
			dup2(fd, 2);
		}
		execv(argv[0], argv);
		_exit(127);
	}
	return pid;
}

static inline void sleep_ms(unsigned ms)
{
	struct timespec ts = { ms / 1000, (long)(ms % 1000) * 1000000 };
	nanosleep(&ts, NULL);
}

static inline unsigned free_tcp_port(void)
{
	int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
	struct sockaddr_in a = { .sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK) };
	socklen_t len = sizeof a;
	unsigned port = 0;
	if (fd >= 0 && bind(fd, (struct sockaddr *)&a, sizeof a) == 0 &&
	    getsockname(fd, (struct sockaddr *)&a, &len) == 0)
		port = ntohs(a.sin_port);
	if (fd >= 0)
		close(fd);
	return port;
}

/* ------------------------------------------------------------ the rig */

typedef struct rig {
	const char *map;
	bool rtu;
	unsigned port;
	char dir[256], link_a[300], link_b[300], control[300], log[300], output[300];
	pid_t socat, server;
} rig_t;

static inline void rig_stop(rig_t *r)
{
	kill_process(&r->server);
	kill_process(&r->socat);
}

static inline const char *server_script(void)
{
	static char path[512];
	const char *src = getenv("PITMILL_SOURCE");
	snprintf(path, sizeof path, "%s/tests/peers/vfd_server.py", src ? src : ".");
	return path;
}

static inline int rig_set_control(rig_t *r, const char *text)
{
	return write_file_atomic(r->control, text, strlen(text), 0644);
}

static inline void rig_start_server(rig_t *r, const char *ramp)
{
	char where[320];
	if (r->rtu)
		snprintf(where, sizeof where, "%s", r->link_a);
	else
		snprintf(where, sizeof where, "127.0.0.1:%u", r->port);
	char *argv[] = { PYTHON, (char *)server_script(), "--map", (char *)r->map, r->rtu ? "--rtu" : "--tcp", where,
			 "--ramp", (char *)ramp, "--max-hz", "400", "--log", r->log, "--control", r->control, NULL };
	r->server = spawn(argv, r->output);
}

/* The pymodbus serial server only logs (at debug level) a port it could not
 * open, so nothing is trusted until a real request is answered. */
static inline bool rig_answers(const rig_t *r)
{
	const vfd_map_t *m = vfd_map_builtin(r->map);
	for (int i = 0; i < 100; i++) {
		modbus_t *mb = r->rtu ? modbus_new_rtu(r->link_b, 38400, 'N', 8, 1) : modbus_new_tcp("127.0.0.1", (int)r->port);
		uint16_t v;
		uint8_t bit;
		bool ok = false;
		if (mb) {
			modbus_set_slave(mb, 1);
			modbus_set_response_timeout(mb, 0, 100000);
			if (modbus_connect(mb) == 0)
				ok = (m->output_hz.space == VFD_COIL ? modbus_read_bits(mb, m->output_hz.addr, 1, &bit)
								       : modbus_read_registers(mb, m->output_hz.addr, 1, &v)) == 1;
			modbus_close(mb);
			modbus_free(mb);
		}
		if (ok)
			return true;
		sleep_ms(50);
	}
	return false;
}

static inline bool rig_start(rig_t *r, const char *dir, const char *map, bool rtu, const char *ramp)
{
	*r = (rig_t){ .map = map, .rtu = rtu, .socat = -1, .server = -1 };
	snprintf(r->dir, sizeof r->dir, "%s", dir);
	snprintf(r->link_a, sizeof r->link_a, "%s/vfd-A", r->dir);
	snprintf(r->link_b, sizeof r->link_b, "%s/vfd-B", r->dir);
	snprintf(r->control, sizeof r->control, "%s/control", r->dir);
	snprintf(r->log, sizeof r->log, "%s/vfd.log", r->dir);
	snprintf(r->output, sizeof r->output, "%s/server.out", r->dir);
	rig_set_control(r, "cutting=0\ntool=ok\nfault=0\n");
	if (rtu) {
		char a[320], b[320];
		snprintf(a, sizeof a, "pty,raw,echo=0,link=%s", r->link_a);
		snprintf(b, sizeof b, "pty,raw,echo=0,link=%s", r->link_b);
		char *argv[] = { SOCAT, "-d", "-d", a, b, NULL };
		r->socat = spawn(argv, r->output);
		for (int i = 0; i < 100 && (access(r->link_a, F_OK) || access(r->link_b, F_OK)); i++)
			sleep_ms(20);
	} else
		r->port = free_tcp_port();
	rig_start_server(r, ramp);
	return rig_answers(r);
}

/* What the drive was told since it (last) started serving. */
static inline char *rig_log_since_serving(const rig_t *r)
{
	char *text = NULL;
	size_t len;
	if (read_file_full(r->log, 1 << 20, &text, &len) < 0)
		return strdup("");
	char *last = text, *p = text;
	while ((p = strstr(p, " SERVING ")))
		last = p++;
	char *copy = strdup(last);
	free(text);
	return copy;
}

#endif
