/*
 * serial.h — opening a serial port the way a GRBL board needs it: raw,
 * 8N1, no flow control, no hang-up on close, DTR as configured.
 */
#ifndef PITMILL_DRIVERS_SERIAL_H
#define PITMILL_DRIVERS_SERIAL_H

#include "drivers/mill.h"

/* Opens `path` non-blocking and close-on-exec, takes it exclusively (flock
 * and TIOCEXCL: -EBUSY naming the holder if another program has it) and
 * configures it; returns the descriptor or a negative errno with a message
 * in `err`. */
int serial_open(const char *path, unsigned baud, mill_dtr_t dtr, char *err, size_t errsz);
/* Configures an already open descriptor (an adopted one, or after open). */
int serial_configure(int fd, unsigned baud, mill_dtr_t dtr, char *err, size_t errsz);
/* 0 if `baud` is a rate termios can set, else -EINVAL. */
int serial_baud_supported(unsigned baud);
/* The supported rates as text, for error messages. */
const char *serial_baud_list(void);

#endif
