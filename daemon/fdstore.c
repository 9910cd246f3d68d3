/*
 * fdstore.c — see fdstore.h.
 *
 * systemd names each passed descriptor: a socket unit's by the unit's name
 * (or FileDescriptorName=), a stored one by the FDNAME it was stored with.
 * The serial port is recognised by its name and checked to be a terminal;
 * the socket by its kind, whatever its name. Storing a new port first
 * removes the old entry (FDSTOREREMOVE=1): the store would otherwise keep
 * both under one name. A stored descriptor whose device went away (EPOLLHUP)
 * is dropped by systemd itself.
 */
#include "daemon/fdstore.h"
#include "common/log.h"
#include "common/macro.h"

#include <string.h>
#include <sys/socket.h>
#include <systemd/sd-daemon.h>
#include <unistd.h>

#define SERIAL_NAME "serial"

int fdstore_collect(listen_fds_t *ret)
{
	*ret = (listen_fds_t){ .socket = -1, .serial = -1 };
	char **names = NULL, announced[16];
	snprintf(announced, sizeof announced, "%s", getenv("LISTEN_FDS") ?: "");
	int n = sd_listen_fds_with_names(1, &names); /* which unsets LISTEN_FDS */
	if (n < 0)
		return log_error(n, "cannot take the descriptors LISTEN_FDS=%s announces: %s; start pitmilld from "
				 "systemd, or without LISTEN_FDS", announced, strerror(-n));
	for (int i = 0; i < n; i++) {
		int fd = SD_LISTEN_FDS_START + i;
		const char *name = names && names[i] ? names[i] : "unknown";
		if (!strcmp(name, SERIAL_NAME) && isatty(fd) && ret->serial < 0) {
			ret->serial = fd;
			log_info("adopting the serial port kept by systemd (fd %d): no reopen, no DTR reset", fd);
		} else if (sd_is_socket_unix(fd, SOCK_STREAM, 1, NULL, 0) > 0 && ret->socket < 0) {
			ret->socket = fd;
		} else {
			log_warning(-EINVAL, "systemd passed descriptor %d named \"%s\", which is neither the one "
				    "listening socket (pitmilld.socket) nor a serial terminal named \"" SERIAL_NAME "\"; "
				    "closing it", fd, name);
			close(fd);
		}
	}
	for (int i = 0; names && names[i]; i++)
		free(names[i]);
	free(names);
	return 0;
}

void fdstore_keep_serial(int fd)
{
	sd_pid_notify(0, 0, "FDSTOREREMOVE=1\nFDNAME=" SERIAL_NAME);
	int r = sd_pid_notify_with_fds(0, 0, "FDSTORE=1\nFDNAME=" SERIAL_NAME, &fd, 1);
	if (r < 0)
		log_warning(r, "cannot hand the serial port to systemd's fd store: %s; a restart will reopen it",
			    strerror(-r));
	else if (r > 0)
		log_debug("the serial port is in systemd's fd store");
}

void fdstore_forget_serial(void)
{
	sd_pid_notify(0, 0, "FDSTOREREMOVE=1\nFDNAME=" SERIAL_NAME);
}
