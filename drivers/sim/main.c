/*
 * main.c — pitmill-sim, the simulated GRBL mill. Until it lands it only
 * says so; see docs/design.md.
 */
#include "common/log.h"

int main(int argc, char **argv)
{
	log_set_ident("pitmill-sim");
	log_error(-ENOSYS, "pitmill-sim is not built yet (see docs/design.md, 'Status')");
	return 1;
}
