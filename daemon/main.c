/*
 * main.c — pitmilld, the pitmill daemon. Until the daemon lands it only
 * says so; see docs/design.md.
 */
#include "common/log.h"

int main(int argc, char **argv)
{
	log_set_ident("pitmilld");
	log_error(-ENOSYS, "pitmilld is not built yet (see docs/design.md, 'Status')");
	return 1;
}
