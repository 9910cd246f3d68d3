/*
 * interrupt.h — Ctrl-C and SIGTERM as a descriptor, for the commands that
 * drive a controller themselves (`send`, `surface`).
 *
 * A signal must never stop such a command between two bytes to the
 * controller: the signals are blocked and read from a signalfd on the same
 * poll() as the port, so the command decides how to stop the machine
 * safely (feed hold, then reset) and says so.
 */
#ifndef PITMILL_CLIENT_INTERRUPT_H
#define PITMILL_CLIENT_INTERRUPT_H

/* SIGINT and SIGTERM blocked and delivered to the returned descriptor
 * (non-blocking, close-on-exec), or a negative errno. */
int interrupt_signalfd(void);

#endif
