/*
 * serial.c — termios for a GRBL link.
 *
 * A GRBL board speaks 8 data bits, no parity, one stop bit, no flow control,
 * and every byte matters: raw mode, so the tty layer neither echoes, nor
 * translates CR/LF, nor swallows ^X (GRBL's soft reset) or ^S/^Q.
 *
 * Two modem-line facts bite unattended milling. Opening a port raises DTR,
 * and on Arduino-style boards DTR is wired to reset: the controller reboots
 * (and forgets its position) whenever the port is opened. HUPCL drops DTR
 * when the last descriptor closes, resetting it again. So HUPCL is always
 * cleared, and MILL_DTR_LOW drops DTR and RTS right after opening for boards
 * whose reset circuit has been left in place. A pseudo-terminal has no modem
 * lines; TIOCMBIC fails there with ENOTTY/EINVAL, which is not an error.
 *
 * One program per port. A second program opening the port of a running job
 * would reset the board (DTR) or write into the stream, so the port is
 * taken exclusively before anything else is done with it: flock(LOCK_EX)
 * keeps out every pitmill process (and anything else that locks, root
 * included), TIOCEXCL makes the kernel refuse further opens by programs
 * that do not lock (a terminal program; root may still open it). The lock
 * belongs to the open file description, so a port kept in systemd's fd
 * store stays locked across a daemon restart.
 */
#include "drivers/serial.h"

#include "common/macro.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <termios.h>

static const struct { unsigned rate; speed_t code; } bauds[] = {
	{ 9600, B9600 }, { 19200, B19200 }, { 38400, B38400 }, { 57600, B57600 },
	{ 115200, B115200 }, { 230400, B230400 }, { 460800, B460800 }, { 500000, B500000 },
	{ 921600, B921600 }, { 1000000, B1000000 }, { 2000000, B2000000 },
};

static int baud_code(unsigned baud, speed_t *ret)
{
	for (size_t i = 0; i < ARRAY_SIZE(bauds); i++)
		if (bauds[i].rate == baud) {
			*ret = bauds[i].code;
			return 0;
		}
	return -EINVAL;
}

int serial_baud_supported(unsigned baud)
{
	speed_t code;
	return baud_code(baud, &code);
}

const char *serial_baud_list(void)
{
	return "9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 2000000";
}

int serial_configure(int fd, unsigned baud, mill_dtr_t dtr, char *err, size_t errsz)
{
	speed_t code;
	if (baud_code(baud, &code) < 0) {
		snprintf(err, errsz, "baud rate %u is not supported (allowed: %s)", baud, serial_baud_list());
		return -EINVAL;
	}
	struct termios t;
	if (tcgetattr(fd, &t) < 0) {
		int r = negative_errno();
		snprintf(err, errsz, "not a terminal: %s", strerror(-r));
		return r;
	}
	cfmakeraw(&t);
	t.c_cflag &= ~(CSIZE | PARENB | CSTOPB | CRTSCTS | HUPCL);
	t.c_cflag |= CS8 | CLOCAL | CREAD;
	t.c_iflag &= ~(IXON | IXOFF | IXANY);
	t.c_cc[VMIN] = 1;
	t.c_cc[VTIME] = 0;
	cfsetispeed(&t, code);
	cfsetospeed(&t, code);
	if (tcsetattr(fd, TCSANOW, &t) < 0) {
		int r = negative_errno();
		snprintf(err, errsz, "cannot configure the port (raw %u 8N1): %s", baud, strerror(-r));
		return r;
	}
	if (dtr == MILL_DTR_LOW) {
		int lines = TIOCM_DTR | TIOCM_RTS;
		if (ioctl(fd, TIOCMBIC, &lines) < 0 && errno != ENOTTY && errno != EINVAL) {
			int r = negative_errno();
			snprintf(err, errsz, "cannot drop DTR/RTS: %s", strerror(-r));
			return r;
		}
	}
	return 0;
}

/* Who holds the flock on the file open at `fd`: "process PID (NAME)" from
 * /proc/locks and /proc/PID/comm, or "another program". */
static void lock_holder(int fd, char *who, size_t whosz)
{
	snprintf(who, whosz, "another program");
	struct stat st;
	if (fstat(fd, &st) < 0)
		return;
	_cleanup_fclose_ FILE *locks = fopen("/proc/locks", "re");
	char line[256];
	while (locks && fgets(line, sizeof line, locks)) {
		char kind[16];
		int pid;
		unsigned maj, min;
		unsigned long ino;
		if (sscanf(line, "%*d: %15s %*s %*s %d %x:%x:%lu", kind, &pid, &maj, &min, &ino) != 5 ||
		    strcmp(kind, "FLOCK") || maj != major(st.st_dev) || min != minor(st.st_dev) || ino != st.st_ino)
			continue;
		char path[64], comm[32] = "";
		snprintf(path, sizeof path, "/proc/%d/comm", pid);
		_cleanup_fclose_ FILE *f = fopen(path, "re");
		if (f && fgets(comm, sizeof comm, f))
			comm[strcspn(comm, "\n")] = 0;
		snprintf(who, whosz, "process %d%s%s%s", pid, comm[0] ? " (" : "", comm, comm[0] ? ")" : "");
		return;
	}
}

static int take_exclusively(int fd, const char *path, char *err, size_t errsz)
{
	if (flock(fd, LOCK_EX | LOCK_NB) < 0) {
		int r = negative_errno();
		if (r != -EWOULDBLOCK) {
			snprintf(err, errsz, "cannot lock %s: %s", path, strerror(-r));
			return r;
		}
		char who[96];
		lock_holder(fd, who, sizeof who);
		snprintf(err, errsz, "%s is in use by %s: a second program on the port would disturb its job; "
			 "stop that one first (or submit the job to pitmilld)", path, who);
		return -EBUSY;
	}
	if (ioctl(fd, TIOCEXCL) < 0) {
		int r = negative_errno();
		snprintf(err, errsz, "cannot take %s exclusively (TIOCEXCL): %s", path, strerror(-r));
		return r;
	}
	return 0;
}

int serial_open(const char *path, unsigned baud, mill_dtr_t dtr, char *err, size_t errsz)
{
	_cleanup_close_ int fd = open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
	if (fd < 0) {
		int r = negative_errno();
		snprintf(err, errsz, "cannot open %s: %s%s", path, strerror(-r),
			 r == -EACCES ? " (is the user in the 'dialout' group?)" :
			 r == -EBUSY ? " (another program has it open exclusively)" : "");
		return r;
	}
	int r = take_exclusively(fd, path, err, errsz);
	if (r < 0)
		return r;
	r = serial_configure(fd, baud, dtr, err, errsz);
	if (r < 0)
		return r;
	return TAKE_FD(fd);
}
