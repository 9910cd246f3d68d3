/*
 * fdstore.h — descriptors systemd keeps for pitmilld across its restarts.
 *
 * Opening a serial port raises DTR, and an Arduino-based GRBL board resets
 * on that edge: every daemon restart would then reboot the controller and
 * lose its machine position, turning a crash into a power loss. Under
 * systemd the daemon hands the open port to the service manager's file
 * descriptor store (sd_pid_notify_with_fds "FDSTORE=1", FDNAME "serial";
 * the unit needs FileDescriptorStoreMax=), and the next instance gets it
 * back among its listen descriptors (LISTEN_FDS, LISTEN_FDNAMES), adopts it
 * without reopening, and so without a DTR edge.
 *
 * The same LISTEN_FDS also carry pitmilld.socket's socket: fdstore_collect
 * reads them all once, at start, and sorts them by name and kind.
 */
#ifndef PITMILL_DAEMON_FDSTORE_H
#define PITMILL_DAEMON_FDSTORE_H

typedef struct listen_fds {
	int socket;   /* a listening Unix stream socket (pitmilld.socket), or -1 */
	int serial;   /* the mill's port from the fd store, or -1 */
} listen_fds_t;

/* Takes the descriptors systemd passed (and unsets its variables): at
 * most one listening socket, at most one "serial" terminal; anything else
 * is closed with a warning naming it. */
int fdstore_collect(listen_fds_t *ret);

/* Hands the open port to the fd store, replacing the one kept before;
 * does nothing without a service manager (NOTIFY_SOCKET unset). */
void fdstore_keep_serial(int fd);
/* The port was closed for good (its device changed on reload). */
void fdstore_forget_serial(void);

#endif
