/*
 * main.c — pitmilld, the pitmill daemon: command line, then the loop.
 *
 *   pitmilld [--config FILE] [--foreground] [--debug]
 *
 * pitmilld never forks into the background itself: under systemd it is a
 * Type=notify service, and run by hand it stays in the foreground (the
 * option exists so scripts can say so explicitly). --config defaults to
 * /etc/pitmill/pitmill.conf, which may be absent (then every default
 * holds); a file named with --config must exist.
 */
#include "daemon/daemon.h"
#include "common/log.h"

#include <getopt.h>
#include <string.h>

static void usage(FILE *f)
{
	fprintf(f, "usage: pitmilld [--config FILE] [--foreground] [--debug]\n"
		   "  --config FILE   configuration (default " PITMILL_DEFAULT_CONFIG ")\n"
		   "  --foreground    stay in the foreground (pitmilld always does; for scripts)\n"
		   "  --debug         log debug messages\n"
		   "See pitmilld(8) and pitmill.conf(5).\n");
}

int main(int argc, char **argv)
{
	static const struct option options[] = {
		{ "config", required_argument, NULL, 'c' },
		{ "foreground", no_argument, NULL, 'f' },
		{ "debug", no_argument, NULL, 'd' },
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	log_set_ident("pitmilld");
	/* A foreground daemon's log in a file or on a terminal needs its times;
	 * the journal keeps its own. */
	log_set_timestamps(!log_stderr_is_journal());
	const char *config = PITMILL_DEFAULT_CONFIG;
	bool explicit_config = false;
	for (int c; (c = getopt_long(argc, argv, "c:fdh", options, NULL)) != -1;) {
		switch (c) {
		case 'c':
			config = optarg;
			explicit_config = true;
			break;
		case 'f':
			break;
		case 'd':
			log_set_max_level(LOG_LEVEL_DEBUG);
			break;
		case 'h':
			usage(stdout);
			return 0;
		default:
			usage(stderr);
			return 2;
		}
	}
	if (optind < argc) {
		fprintf(stderr, "pitmilld: unexpected argument '%s'\n", argv[optind]);
		usage(stderr);
		return 2;
	}
	daemon_t d;
	int r = daemon_init(&d, config, explicit_config);
	if (r >= 0)
		r = daemon_run(&d);
	daemon_done(&d);
	return r < 0 ? 1 : 0;
}
