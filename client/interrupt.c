/*
 * interrupt.c — see interrupt.h.
 */
#include "client/interrupt.h"
#include "common/macro.h"

#include <signal.h>
#include <sys/signalfd.h>

int interrupt_signalfd(void)
{
	sigset_t mask;
	sigemptyset(&mask);
	sigaddset(&mask, SIGINT);
	sigaddset(&mask, SIGTERM);
	sigprocmask(SIG_BLOCK, &mask, NULL);
	int fd = signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK);
	return fd < 0 ? negative_errno() : fd;
}
