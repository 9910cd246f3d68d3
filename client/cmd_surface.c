/*
 * cmd_surface.c — `pitmill surface GRID.json --device TTY -o MAP.json`:
 * measure a plate's surface at every node of a grid with the controller's
 * probe, without the daemon, and write the height map that `pitmill gcode
 * --height-map` drills from (planner/output/heightmap.h).
 *
 * GRID.json is what `pitmill probe` writes (every height 0). At each node,
 * in serpentine order, the tool rises to --probe-height above the work
 * zero, moves there, waits for the motion to finish (G4 P0 is answered only
 * then), and touches off with mill_probe() (G38.2, at most --probe-height +
 * --probe-depth down, retract after contact). The contact is in machine
 * coordinates; the node's height is its Z in work coordinates (machine Z
 * minus the work offset the status shows), so the map is measured from the
 * work zero the operator set on the plate. A node that does not touch is an
 * alarm on the controller and ends the run with nothing written: a map with
 * a guessed node would let the tool drag across the plate. Ctrl-C holds
 * and resets the controller (position kept) and writes nothing.
 */
#include "client/commands.h"
#include "client/interrupt.h"
#include "common/cli_options.h"
#include "common/log.h"
#include "common/macro.h"
#include "drivers/mill.h"
#include "planner/output/heightmap.h"
#include "planner/output/probe.h"

#include <getopt.h>
#include <math.h>
#include <stdarg.h>
#include <string.h>

enum surface_step {
	STEP_RISE,     /* G0 Z<probe height> sent */
	STEP_MOVE,     /* G0 X.. Y.. sent */
	STEP_SETTLE,   /* G4 P0 sent: answered once the machine stands over the node */
	STEP_PROBE,    /* mill_probe() asked; its PROBE event gives the height */
	STEP_LEAVE,    /* all measured: rising to the probe height one last time */
};

struct surface {
	mill_t *mill;
	heightmap_t *grid;
	probe_options_t probe;     /* probe_height, probe_depth, probe_feed */
	size_t node;               /* 0 .. nx*ny, in serpentine order */
	enum surface_step step;
	bool probe_wanted;         /* STEP_PROBE: mill_probe() not yet accepted */
	unsigned probe_tries;      /* refusals for "not idle yet" / "work offset not reported yet" */
	bool done, ok;
	bool cancelled;            /* the driver finished the safe stop of a failed run */
	char failure[512];
};

/* Node k of the serpentine: row k / nx, every other row right to left. */
static void node_index(const heightmap_t *g, size_t k, size_t *i, size_t *j)
{
	*j = k / g->nx;
	*i = *j % 2 ? g->nx - 1 - k % g->nx : k % g->nx;
}

_printf_(2, 3) static void fail(struct surface *s, const char *fmt, ...)
{
	if (s->done)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(s->failure, sizeof s->failure, fmt, ap);
	va_end(ap);
	s->done = true;
}

static void command(struct surface *s, enum surface_step step, const char *fmt, ...) _printf_(3, 4);
static void command(struct surface *s, enum surface_step step, const char *fmt, ...)
{
	char line[96];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(line, sizeof line, fmt, ap);
	va_end(ap);
	s->step = step;
	int r = mill_command(s->mill, line);
	if (r < 0)
		fail(s, "the controller refused \"%s\": %s", line, strerror(-r));
}

/* The next node, or the last rise once every node is measured. */
static void visit_next(struct surface *s)
{
	command(s, s->node < s->grid->nx * s->grid->ny ? STEP_RISE : STEP_LEAVE, "G21 G90 G0 Z%.3f", s->probe.probe_height);
}

/* The retries of a probe the driver is not ready for: the status may still
 * say Run just after the motion ended, and GRBL reports the work offset only
 * every few status reports. The main loop calls this every half second. */
#define PROBE_TRIES_MAX 20
/* The bound on the wait for a safe stop, in 100 ms turns (as `send`'s 30 s). */
#define STOP_WAIT_TURNS 300

static void try_probe(struct surface *s)
{
	if (mill_status(s->mill)->state != MILL_IDLE && ++s->probe_tries < PROBE_TRIES_MAX)
		return; /* the report after the motion has not come yet */
	int r = mill_probe(s->mill, s->probe.probe_height + s->probe.probe_depth, s->probe.probe_feed, s->probe.probe_height);
	if ((r == -EBUSY || r == -EAGAIN) && ++s->probe_tries < PROBE_TRIES_MAX)
		return;
	s->probe_wanted = false;
	s->probe_tries = 0;
	if (r < 0)
		fail(s, "cannot probe: %s", strerror(-r));
}

static void on_command_done(struct surface *s, const mill_event_t *ev)
{
	if (ev->code != 0) {
		fail(s, "the controller refused a move: %s", ev->text ? ev->text : "error");
		return;
	}
	size_t i, j;
	node_index(s->grid, s->node, &i, &j);
	switch (s->step) {
	case STEP_RISE:
		command(s, STEP_MOVE, "G0 X%.3f Y%.3f", s->grid->origin[0] + s->grid->step[0] * (double)i,
			s->grid->origin[1] + s->grid->step[1] * (double)j);
		break;
	case STEP_MOVE: command(s, STEP_SETTLE, "G4 P0"); break;
	case STEP_SETTLE:
		s->step = STEP_PROBE;
		s->probe_wanted = true;
		try_probe(s);
		break;
	case STEP_LEAVE:
		s->ok = true;
		s->done = true;
		break;
	case STEP_PROBE: break;
	}
}

static void on_probe(struct surface *s, const mill_event_t *ev)
{
	size_t i, j;
	node_index(s->grid, s->node, &i, &j);
	double x = s->grid->origin[0] + s->grid->step[0] * (double)i, y = s->grid->origin[1] + s->grid->step[1] * (double)j;
	if (ev->code != 0) {
		fail(s, "node %zu of %zu at X%.3f Y%.3f: %s%s", s->node + 1, s->grid->nx * s->grid->ny, x, y,
		     ev->code == -ENOENT ? "no contact within the probe depth" : ev->text ? ev->text : strerror(-ev->code),
		     ev->code == -ENOENT ? " (is the probe wired, the work Z zero on the plate? clear the alarm with $X)" : "");
		return;
	}
	double offset_z = ev->status.mpos[2] - ev->status.wpos[2];
	double z = ev->probe[2] - offset_z;
	if (fabs(z) > HEIGHTMAP_MAX_DEVIATION) {
		fail(s, "node at X%.3f Y%.3f touched at Z%.3f, more than %g mm from the work zero: the plate is not where the "
		     "work offset says", x, y, z, HEIGHTMAP_MAX_DEVIATION);
		return;
	}
	s->grid->z[j * s->grid->nx + i] = z;
	s->node++;
	visit_next(s);
}

static void on_event(void *userdata, const mill_event_t *ev)
{
	struct surface *s = userdata;
	switch (ev->kind) {
	case MILL_EVENT_CONNECTED: visit_next(s); break;
	case MILL_EVENT_COMMAND_DONE: on_command_done(s, ev); break;
	case MILL_EVENT_PROBE: on_probe(s, ev); break;
	case MILL_EVENT_ALARM: fail(s, "ALARM:%d: %s", ev->code, ev->text); break;
	case MILL_EVENT_CANCELLED: s->cancelled = true; break;
	case MILL_EVENT_RESET:
	case MILL_EVENT_DISCONNECTED:
	case MILL_EVENT_STALLED: fail(s, "%s", ev->text); break;
	default: break;
	}
}

static const char usage[] = "pitmill surface GRID.json --device TTY -o MAP.json [--baud B] [--probe-height MM]\n"
			    "       [--probe-depth MM] [--probe-feed MM_PER_MIN]";

int cmd_surface(int argc, char **argv)
{
	enum { O_DEVICE = 256, O_BAUD };
	static const struct option longopts[] = {
		{ "device", required_argument, NULL, O_DEVICE }, { "baud", required_argument, NULL, O_BAUD },
		PROBE_LONGOPTS, { "help", no_argument, NULL, 'h' }, { 0 },
	};
	mill_config_t cfg;
	mill_config_defaults(&cfg);
	cfg.check_first = false;
	struct surface s = { 0 };
	probe_options_init(&s.probe);
	const char *output = NULL;
	bool have_device = false;
	char err[512];
	optind = 0;
	opterr = 0;
	for (int c, idx = -1; (c = getopt_long(argc, argv, ":o:h", longopts, &idx)) != -1; idx = -1) {
		int r = probe_option_set(&s.probe, "surface", c, optarg);
		if (r != -ENOENT) {
			if (r < 0)
				return EXIT_USAGE;
			continue;
		}
		r = 0;
		switch (c) {
		case 'o': output = optarg; break;
		case 'h': printf("usage: %s\n", usage); return EXIT_OK;
		case O_DEVICE: r = mill_config_set(&cfg, "device", optarg, err, sizeof err); have_device = true; break;
		case O_BAUD: r = mill_config_set(&cfg, "baud", optarg, err, sizeof err); break;
		case ':': return cli_error("surface", EXIT_USAGE, "option '%s' needs a value", argv[optind - 1]);
		default: return cli_error("surface", EXIT_USAGE, "unknown option '%s'", argv[optind - 1]);
		}
		if (r < 0 && (c == O_DEVICE || c == O_BAUD))
			return cli_error("surface", EXIT_USAGE, "--%s", err);
		if (r < 0)
			return EXIT_USAGE;
	}
	if (optind + 1 != argc || !have_device || !output)
		return cli_error("surface", EXIT_USAGE, "usage: %s", usage);
	_cleanup_heightmap_ heightmap_t grid = { 0 };
	if (heightmap_load(&grid, argv[optind], err, sizeof err) < 0)
		return cli_error("surface", EXIT_FAILED, "%s", err);
	s.grid = &grid;

	_cleanup_close_ int sfd = interrupt_signalfd();
	if (sfd < 0 || mill_open(&cfg, on_event, &s, &s.mill) < 0)
		return cli_error("surface", EXIT_FAILED, "cannot open %s", cfg.device_buf);
	bool interrupted = false;
	while (!s.done) {
		int ready = mill_poll_once(s.mill, sfd, s.probe_wanted ? 500 : 1000);
		if (ready < 0 || mill_fd(s.mill) < 0)
			fail(&s, "the controller went away");
		else if (ready) {
			interrupted = true;
			fail(&s, "interrupted");
		} else if (s.probe_wanted) {
			try_probe(&s);
		}
	}
	/* a failed or interrupted run leaves the machine held and reset, as
	 * `pitmill send` does: wait (bounded) for the driver's CANCELLED */
	if (!s.ok && mill_fd(s.mill) >= 0 && mill_cancel(s.mill) >= 0)
		for (int k = 0; k < STOP_WAIT_TURNS && !s.cancelled && mill_fd(s.mill) >= 0; k++)
			mill_poll_once(s.mill, -1, 100);
	mill_close(s.mill);
	if (!s.ok)
		return cli_error("surface", interrupted ? EXIT_INTERRUPTED : EXIT_FAILED, "%s; %s not written", s.failure, output);
	int r = heightmap_save(&grid, output);
	if (r < 0)
		return cli_error("surface", EXIT_FAILED, "cannot write %s: %s", output, strerror(-r));
	printf("%s: %zu x %zu nodes, surface %.3f .. %.3f mm\n", output, grid.nx, grid.ny, heightmap_min(&grid),
	       heightmap_max(&grid));
	return EXIT_OK;
}
