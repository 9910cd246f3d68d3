/*
 * cmd_toolpath.c — `pitmill order`, `gcode`, `estimate` and `stl`: the
 * offline tools that turn a plan into what a machine (or a printer) runs.
 *
 * Each reads a PLAN.json, re-checks it with plan_check_manufacturable() and
 * against its material's own file (material_check_plan(): a hand-edited
 * plan may claim deeper pits than the material allows), and calls one
 * planner module (order.c, gcode.c, estimate.c, stl.c). Option errors name
 * the option, the value and what is allowed, and exit 2.
 */
#include "planner/cli/commands.h"
#include "common/cli_options.h"
#include "common/fileio.h"
#include "common/macro.h"
#include "planner/output/estimate.h"
#include "planner/output/gcode.h"
#include "planner/machine.h"
#include "planner/material.h"
#include "planner/order/order.h"
#include "planner/plan.h"
#include "planner/output/probe.h"
#include "planner/output/stl.h"

#include <getopt.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#define DEFAULT_MACHINE "desktop-mill"
#define GCODE_MAX_BYTES (512u * 1024u * 1024u)

/* A refusal of the command line: the message, then -EINVAL. */
#define usage_error(command, ...) (cli_error(command, EXIT_USAGE, __VA_ARGS__), -EINVAL)
/* A failure of the operation: the message, then the exit status. */
#define failed(command, ...) cli_error(command, EXIT_FAILED, __VA_ARGS__)

/* The plan is initialised first: a file that cannot be read leaves it empty,
 * and the caller's cleanup frees it on every path. */
static int load_plan(const char *command, plan_t *plan, const char *path)
{
	char err[512];
	plan_init(plan);
	int r = plan_load(plan, path, err, sizeof err);
	if (r < 0) {
		failed(command, "%s", err);
		return r;
	}
	r = plan_check_manufacturable(plan, err, sizeof err);
	if (r < 0) {
		failed(command, "%s: not manufacturable, refusing: %s", path, err);
		return r;
	}
	r = material_check_plan(plan, err, sizeof err);
	if (r < 0)
		failed(command, "%s: refusing: %s", path, err);
	return r;
}

static int load_machine(const char *command, machine_t *m, const char *name, const char *grbl_settings)
{
	char err[1024];
	int r = machine_load(m, name, err, sizeof err);
	if (r >= 0 && grbl_settings)
		r = machine_load_grbl_settings(m, grbl_settings, err, sizeof err);
	if (r < 0)
		failed(command, "%s", err);
	return r;
}

/* ---------------------------------------------------------------- shared option sets */

enum {
	OPT_MACHINE = 1000, OPT_ORDER, OPT_BUDGET, OPT_COST, OPT_SEED, OPT_KICKS, OPT_DIALECT, OPT_RETRACT,
	OPT_SAFE, OPT_LONG_MOVE, OPT_PECK, OPT_DWELL, OPT_FEED, OPT_RPM, OPT_NO_SPINDLE, OPT_ORIGIN, OPT_OFFSET,
	OPT_NUMBERS, OPT_FIRST, OPT_JOB, OPT_GRBL, OPT_JSON, OPT_COMPARE, OPT_THICKNESS, OPT_SEGMENTS,
	OPT_HEIGHT_MAP, OPT_CLEARANCE,
};

#define ORDER_LONGOPTS                                                              \
	{ "order", required_argument, NULL, OPT_ORDER },                            \
	{ "order-budget", required_argument, NULL, OPT_BUDGET },                    \
	{ "order-kicks", required_argument, NULL, OPT_KICKS },                      \
	{ "cost", required_argument, NULL, OPT_COST },                              \
	{ "seed", required_argument, NULL, OPT_SEED }

#define GCODE_LONGOPTS                                                              \
	{ "retract", required_argument, NULL, OPT_RETRACT },                        \
	{ "safe-height", required_argument, NULL, OPT_SAFE },                       \
	{ "long-move", required_argument, NULL, OPT_LONG_MOVE },                    \
	{ "peck", required_argument, NULL, OPT_PECK },                              \
	{ "dwell", required_argument, NULL, OPT_DWELL },                            \
	{ "plunge-feed", required_argument, NULL, OPT_FEED },                       \
	{ "spindle-rpm", required_argument, NULL, OPT_RPM },                        \
	{ "no-spindle", no_argument, NULL, OPT_NO_SPINDLE },                        \
	{ "origin", required_argument, NULL, OPT_ORIGIN },                          \
	{ "work-offset", required_argument, NULL, OPT_OFFSET },                     \
	{ "height-map", required_argument, NULL, OPT_HEIGHT_MAP },                  \
	{ "clearance", required_argument, NULL, OPT_CLEARANCE }

/* getopt_long's name of the option being parsed, with its dashes. */
static const char *option_name(const struct option *longopts, int idx, char *buf, size_t sz)
{
	snprintf(buf, sz, "--%s", longopts[idx].name);
	return buf;
}

/* An option value that is one of an enum's names, the names read from the
 * enum's own to_string so the list printed is the list accepted. */
static int enum_arg(const char *command, const char *opt, const char *arg, const char *(*name)(int), int n)
{
	const char *words[8];
	for (int i = 0; i < n && i < (int)ARRAY_SIZE(words); i++)
		words[i] = name(i);
	return cli_word(command, opt, arg, words, (size_t)MIN(n, (int)ARRAY_SIZE(words)));
}

static const char *method_name(int i) { return order_method_to_string((order_method_t)i); }
static const char *cost_name(int i) { return order_cost_to_string((order_cost_t)i); }
static const char *dialect_name(int i) { return gcode_dialect_to_string((gcode_dialect_t)i); }

/* Returns 1 if the option was one of the order options, 0 if not, <0 on error. */
static int order_option(const char *command, int c, const char *opt, const char *arg, order_options_t *o)
{
	int k;
	switch (c) {
	case OPT_ORDER:
		if ((k = enum_arg(command, opt, arg, method_name, ORDER_TSP + 1)) < 0)
			return k;
		o->method = (order_method_t)k;
		return 1;
	case OPT_BUDGET:
		return cli_real(command, opt, arg, 0, 86400, "a number of seconds", &o->budget_s) < 0 ? -EINVAL : 1;
	case OPT_KICKS:
		return cli_count(command, opt, arg, 0, 1000000000000ull, "a kick count", &o->max_kicks) < 0 ? -EINVAL : 1;
	case OPT_COST:
		if ((k = enum_arg(command, opt, arg, cost_name, ORDER_COST_DISTANCE + 1)) < 0)
			return k;
		o->cost = (order_cost_t)k;
		return 1;
	case OPT_SEED:
		return cli_count(command, opt, arg, 0, UINT64_MAX, "a seed", &o->seed) < 0 ? -EINVAL : 1;
	}
	return 0;
}

static int gcode_option(const char *command, int c, const char *opt, const char *arg, gcode_options_t *o)
{
	static const char *const origins[] = { "corner", "centre", "center" };
	int k;
	switch (c) {
	case OPT_RETRACT:
	case OPT_SAFE:
	case OPT_LONG_MOVE:
	case OPT_PECK:
	case OPT_DWELL:
	case OPT_FEED:
	case OPT_RPM:
	case OPT_CLEARANCE: {
		char msg[256];
		if (gcode_option_set(o, opt + strspn(opt, "-"), arg, msg, sizeof msg) < 0)
			return usage_error(command, "%s: %s", opt, msg);
		return 1;
	}
	case OPT_NO_SPINDLE: o->spindle = false; return 1;
	case OPT_ORIGIN:
		if ((k = cli_word(command, opt, arg, origins, ARRAY_SIZE(origins))) < 0)
			return k;
		o->centre_origin = k > 0;
		return 1;
	case OPT_OFFSET:
		if ((arg[0] == 'G' || arg[0] == 'g') && arg[1] == '5' && arg[2] >= '4' && arg[2] <= '9' && !arg[3]) {
			o->work_offset = 50 + (arg[2] - '0');
			return 1;
		}
		return usage_error(command, "%s: '%s' is not one of G54..G59", opt, arg);
	default: return 0;
	}
}

/* Parses argv with the given long options; `handle` gets every option. One
 * positional argument (the input) and -o are common to all four commands. */
struct parsed {
	const char *command;   /* "order", "gcode", "estimate", "stl" */
	const char *input, *output, *machine, *grbl_settings;
	const char *height_map;  /* --height-map: the probed surface */
	heightmap_t surface;
	order_options_t order;
	gcode_options_t gcode;
	bool json, compare, help;
	double thickness;
	int segments;
};

static void parsed_init(struct parsed *p, const char *command);

/* Where a command's summary goes: stdout, unless the output itself does (-o -). */
static FILE *summary_stream(const struct parsed *p)
{
	return p->output && !strcmp(p->output, "-") ? stderr : stdout;
}

/* What parse_args()'s non-zero result exits with: --help printed, a refused
 * command line, or an output that cannot be written. */
static int parse_exit_status(int r)
{
	return r > 0 ? EXIT_OK : r == -EIO ? EXIT_FAILED : EXIT_USAGE;
}

/* `output` names what -o must give, or NULL when the command writes no file. */
static int parse_args(const char *command, int argc, char **argv, const struct option *longopts, const char *usage,
		      const char *output, struct parsed *p)
{
	parsed_init(p, command);
	optind = 0;
	opterr = 0;
	for (;;) {
		int idx = -1, c = getopt_long(argc, argv, ":o:h", longopts, &idx);
		if (c == -1)
			break;
		const char *arg = optarg;
		char name[32];
		const char *opt = idx >= 0 ? option_name(longopts, idx, name, sizeof name) : "-o";
		int r = order_option(command, c, opt, arg, &p->order);
		if (r == 0)
			r = gcode_option(command, c, opt, arg, &p->gcode);
		if (r < 0)
			return -EINVAL;
		if (r > 0)
			continue;
		uint64_t n;
		switch (c) {
		case 'o': p->output = arg; break;
		case 'h': p->help = true; break;
		case OPT_MACHINE: p->machine = arg; break;
		case OPT_HEIGHT_MAP: p->height_map = arg; break;
		case OPT_GRBL: p->grbl_settings = arg; break;
		case OPT_JSON: p->json = true; break;
		case OPT_COMPARE: p->compare = true; break;
		case OPT_NUMBERS: p->gcode.line_numbers = true; break;
		case OPT_JOB: snprintf(p->gcode.job, sizeof p->gcode.job, "%s", arg); break;
		case OPT_DIALECT:
			if ((r = enum_arg(command, opt, arg, dialect_name, GCODE_MACH3 + 1)) < 0)
				return r;
			p->gcode.dialect = (gcode_dialect_t)r;
			break;
		case OPT_FIRST:
			if (cli_count(command, opt, arg, 0, 1000000000, "a pit index", &n) < 0)
				return -EINVAL;
			p->gcode.first_pit = (size_t)n;
			break;
		case OPT_THICKNESS:
			if (cli_real(command, opt, arg, 0.01, 1000, "a thickness in mm", &p->thickness) < 0)
				return -EINVAL;
			break;
		case OPT_SEGMENTS:
			if (cli_count(command, opt, arg, 3, STL_MAX_SEGMENTS, "a number of sides", &n) < 0)
				return -EINVAL;
			p->segments = (int)n;
			break;
		case ':': return usage_error(command, "option '%s' needs a value", argv[optind - 1]);
		default: return usage_error(command, "unknown option '%s'", argv[optind - 1]);
		}
	}
	if (p->help) {
		printf("usage: %s\n", usage);
		return 1;
	}
	if (optind + 1 != argc)
		return optind >= argc ? usage_error(command, "missing input file")
				      : usage_error(command, "one input file expected, got '%s' too", argv[optind + 1]);
	p->input = argv[optind];
	if (output && !p->output)
		return usage_error(command, "-o %s is required", output);
	char err[2 * PATH_MAX + 256];
	if (p->output && output_path_check(p->output, err, sizeof err) < 0) {
		failed(command, "%s", err);
		return -EIO;
	}
	if (p->height_map) {
		if (heightmap_load(&p->surface, p->height_map, err, sizeof err) < 0)
			return cli_error(command, EXIT_FAILED, "--height-map: %s", err), -EIO;
		p->gcode.surface = &p->surface;
	}
	return 0;
}

static void parsed_free(struct parsed *p) { heightmap_free(&p->surface); }
#define _cleanup_parsed_ __attribute__((cleanup(parsed_free)))

static void parsed_init(struct parsed *p, const char *command)
{
	memset(p, 0, sizeof *p);
	p->command = command;
	order_options_init(&p->order);
	gcode_options_init(&p->gcode);
	p->machine = DEFAULT_MACHINE;
	p->thickness = 0;
	p->segments = STL_DEFAULT_SEGMENTS;
}

static void print_order_report(FILE *f, const order_report_t *r, order_method_t method)
{
	fprintf(f, "order %s: path %.1f mm (+ %.1f mm lead-in), travel %.1f s, 2-NN bound %.1f mm, ratio %.4f",
		order_method_to_string(method), r->length_mm, r->lead_in_mm, r->travel_s, r->bound_mm, r->ratio);
	if (method == ORDER_TSP)
		fprintf(f, ", %llu kicks (%llu kept) in %.2f s", (unsigned long long)r->kicks,
			(unsigned long long)r->kicks_kept, r->seconds);
	fputc('\n', f);
}

/* ---------------------------------------------------------------- order */

int cmd_order(int argc, char **argv)
{
	static const struct option longopts[] = {
		ORDER_LONGOPTS,
		{ "machine", required_argument, NULL, OPT_MACHINE },
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	_cleanup_parsed_ struct parsed p;
	int r = parse_args("order", argc, argv, longopts,
			   "pitmill order PLAN.json -o PLAN.json [--order none|serpentine|tsp] [--order-budget S]\n"
			   "       [--order-kicks N] [--cost time|distance] [--seed N] [--machine PROFILE]", "PLAN.json", &p);
	if (r)
		return parse_exit_status(r);
	_cleanup_plan_ plan_t plan;
	machine_t m;
	if (load_plan(p.command, &plan, p.input) < 0 || load_machine(p.command, &m, p.machine, NULL) < 0)
		return EXIT_FAILED;
	order_options_for_machine(&p.order, &m);
	order_report_t rep;
	char err[512];
	if (order_plan(&plan, &p.order, &rep, err, sizeof err) < 0)
		return failed(p.command, "%s", err);
	print_order_report(summary_stream(&p), &rep, p.order.method);
	order_budget_note(&rep, &p.order, err, sizeof err);
	if (err[0])
		fprintf(stderr, "pitmill order: %s\n", err);
	r = plan_save(&plan, p.output);
	if (r < 0)
		return failed(p.command, "cannot write %s: %s", p.output, strerror(-r));
	return EXIT_OK;
}

/* ---------------------------------------------------------------- gcode */

int cmd_gcode(int argc, char **argv)
{
	static const struct option longopts[] = {
		GCODE_LONGOPTS,
		{ "dialect", required_argument, NULL, OPT_DIALECT },
		{ "machine", required_argument, NULL, OPT_MACHINE },
		{ "grbl-settings", required_argument, NULL, OPT_GRBL },
		{ "line-numbers", no_argument, NULL, OPT_NUMBERS },
		{ "first-pit", required_argument, NULL, OPT_FIRST },
		{ "job", required_argument, NULL, OPT_JOB },
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	_cleanup_parsed_ struct parsed p;
	int r = parse_args("gcode", argc, argv, longopts,
			   "pitmill gcode PLAN.json --dialect grbl|linuxcnc|mach3 -o OUT.nc [--machine PROFILE]\n"
			   "       [--grbl-settings FILE] [--retract MM] [--safe-height MM] [--long-move MM] [--peck MM]\n"
			   "       [--dwell S] [--plunge-feed MM_PER_MIN] [--spindle-rpm RPM] [--no-spindle]\n"
			   "       [--origin corner|centre] [--work-offset G54..G59] [--line-numbers] [--first-pit K]\n"
			   "       [--job NAME]", "OUT.nc", &p);
	if (r)
		return parse_exit_status(r);
	_cleanup_plan_ plan_t plan;
	machine_t m;
	if (load_plan(p.command, &plan, p.input) < 0 || load_machine(p.command, &m, p.machine, p.grbl_settings) < 0)
		return EXIT_FAILED;
	if (!p.gcode.job[0]) {
		const char *base = strrchr(p.input, '/');
		snprintf(p.gcode.job, sizeof p.gcode.job, "%s", base ? base + 1 : p.input);
	}
	_cleanup_gcode_program_ gcode_program_t prog_ = { 0 };
	char err[1024];
	if (gcode_generate(&plan, &m, &p.gcode, &prog_, err, sizeof err) < 0)
		return failed(p.command, "%s", err);
	r = gcode_program_write(&prog_, p.output);
	if (r < 0)
		return failed(p.command, "cannot write %s: %s", p.output, strerror(-r));
	fprintf(summary_stream(&p), "%s: %zu lines, %s dialect, estimated %.0f s on %s\n", p.output, prog_.n_lines,
	       gcode_dialect_to_string(p.gcode.dialect), prog_.estimate.total_s, m.name);
	return EXIT_OK;
}

/* ---------------------------------------------------------------- estimate */

static void print_estimate_json(const estimate_t *e)
{
	printf("{\"total_s\": %.3f, \"cutting_s\": %.3f, \"retract_s\": %.3f, \"travel_s\": %.3f, \"dwell_s\": %.3f}\n",
	       e->total_s, e->cutting_s, e->retract_s, e->travel_s, e->dwell_s);
}

static void hms(char *buf, size_t sz, double s)
{
	long t = lround(s);
	snprintf(buf, sz, "%ld:%02ld:%02ld", t / 3600, t / 60 % 60, t % 60);
}

static void print_estimate_row(const char *name, const estimate_t *e, double reference)
{
	char total[32];
	hms(total, sizeof total, e->total_s);
	printf("%-12s %9s %10.0f %10.0f %10.0f %8.0f", name, total, e->cutting_s, e->retract_s, e->travel_s, e->dwell_s);
	if (reference > 0)
		printf("   %5.2f", e->total_s / reference);
	putchar('\n');
}

/* With --height-map: the plan's own order drilled over the probed surface
 * (hops `clearance` over it), the probing of that map's grid, and the two
 * together — the time a job with a height map really takes. */
static int estimate_probed(const plan_t *plan, const machine_t *m, const struct parsed *p, double reference)
{
	char err[1024];
	_cleanup_gcode_program_ gcode_program_t prog = { 0 };
	if (gcode_generate(plan, m, &p->gcode, &prog, err, sizeof err) < 0)
		return failed(p->command, "%s", err), -EINVAL;
	probe_options_t po;
	probe_options_init(&po);
	po.safe_height = MAX(po.safe_height, p->gcode.safe_height);
	_cleanup_free_ char *text = NULL;
	size_t len;
	estimate_t probing, total;
	if (probe_program(p->gcode.surface, m, &po, &text, &len, &probing, err, sizeof err) < 0)
		return failed(p->command, "%s", err), -EINVAL;
	total = prog.estimate;
	total.total_s += probing.total_s;
	total.cutting_s += probing.cutting_s;
	total.retract_s += probing.retract_s;
	total.travel_s += probing.travel_s;
	total.dwell_s += probing.dwell_s;
	print_estimate_row("probed", &prog.estimate, reference);
	print_estimate_row("probing", &probing, reference);
	print_estimate_row("probed+probe", &total, reference);
	printf("probed: the plan's order over the height map, %.2f mm clearance over the surface each hop crosses; "
	       "probing: G38.2 at its %zu x %zu nodes (each timed to its full depth: an upper bound).\n",
	       p->gcode.clearance, p->gcode.surface->nx, p->gcode.surface->ny);
	return 0;
}

/* The four rows of --compare on one machine: how the time of the same pits
 * falls as the order and the retract height improve, down to the floor. */
static int estimate_compare(const plan_t *plan, const machine_t *m, const struct parsed *p)
{
	gcode_comparison_t c;
	char err[1024];
	gcode_options_t flat = p->gcode;
	flat.surface = NULL;
	if (gcode_compare(plan, m, &flat, &p->order, &c, err, sizeof err) < 0)
		return failed(p->command, "%s", err);
	printf("%zu pit%s on %s (times in s; ratio to paper-style)\n", plan->n_pits, plan->n_pits == 1 ? "" : "s", m->name);
	printf("%-12s %9s %10s %10s %10s %8s   %5s\n", "row", "total", "cutting", "retract", "travel", "dwell", "ratio");
	print_estimate_row("naive", &c.naive, c.paper.total_s);
	print_estimate_row("paper-style", &c.paper, c.paper.total_s);
	print_estimate_row("pitmill", &c.pitmill, c.paper.total_s);
	print_estimate_row("floor", &c.floor, c.paper.total_s);
	if (p->gcode.surface && estimate_probed(plan, m, p, c.paper.total_s) < 0)
		return EXIT_FAILED;
	printf("naive: the plan's stored order (%s), safe height (%.1f mm) between pits; paper-style: serpentine rows, "
	       "same retract;\npitmill: %s, retract to the R plane (%.2f mm above the surface) between pits; floor: "
	       "every pit's depth at the plunge feed.\n",
	       plan->order, p->gcode.safe_height, c.reordered ? "reordered by tsp now" : "the plan's tsp order",
	       p->gcode.retract);
	const estimate_t *e = &c.pitmill;
	double rest = e->total_s - c.floor.total_s;
	if (rest > 0)
		printf("pitmill above the floor: %.0f s — feeding through the R gap and ramps %.0f s (%.0f%%), "
		       "retracts %.0f s (%.0f%%), travel %.0f s (%.0f%%), dwell and spin-up %.0f s (%.0f%%)\n",
		       rest, e->cutting_s - c.floor.cutting_s, 100 * (e->cutting_s - c.floor.cutting_s) / rest,
		       e->retract_s, 100 * e->retract_s / rest, e->travel_s, 100 * e->travel_s / rest, e->dwell_s,
		       100 * e->dwell_s / rest);
	return EXIT_OK;
}

static bool looks_like_plan(const char *path)
{
	size_t len = strlen(path);
	if (len >= 5 && !strcmp(path + len - 5, ".json"))
		return true;
	FILE *f = fopen(path, "re");
	if (!f)
		return false;
	int c;
	while ((c = fgetc(f)) == ' ' || c == '\n' || c == '\t' || c == '\r')
		;
	fclose(f);
	return c == '{';
}

int cmd_estimate(int argc, char **argv)
{
	static const struct option longopts[] = {
		GCODE_LONGOPTS,
		ORDER_LONGOPTS,
		{ "machine", required_argument, NULL, OPT_MACHINE },
		{ "grbl-settings", required_argument, NULL, OPT_GRBL },
		{ "json", no_argument, NULL, OPT_JSON },
		{ "compare", no_argument, NULL, OPT_COMPARE },
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	_cleanup_parsed_ struct parsed p;
	int r = parse_args("estimate", argc, argv, longopts,
			   "pitmill estimate PLAN.json|OUT.nc [--machine PROFILE] [--grbl-settings FILE] [--json]\n"
			   "       [--compare] [gcode options: --retract MM --safe-height MM --peck MM --plunge-feed F ...]", NULL, &p);
	if (r)
		return parse_exit_status(r);
	machine_t m;
	if (load_machine(p.command, &m, p.machine, p.grbl_settings) < 0)
		return EXIT_FAILED;
	estimate_t e;
	if (looks_like_plan(p.input)) {
		_cleanup_plan_ plan_t plan;
		if (load_plan(p.command, &plan, p.input) < 0)
			return EXIT_FAILED;
		if (p.compare)
			return estimate_compare(&plan, &m, &p);
		_cleanup_gcode_program_ gcode_program_t prog_ = { 0 };
		char err[1024];
		if (gcode_generate(&plan, &m, &p.gcode, &prog_, err, sizeof err) < 0)
			return failed(p.command, "%s", err);
		e = prog_.estimate;
	} else {
		if (p.compare)
			return cli_error(p.command, EXIT_USAGE, "--compare needs a PLAN.json, not a G-code file");
		_cleanup_free_ char *text = NULL;
		size_t len;
		r = read_file_full(p.input, GCODE_MAX_BYTES, &text, &len);
		if (r < 0)
			return failed(p.command, "cannot read %s: %s", p.input, strerror(-r));
		double start[3];
		for (int a = 0; a < 3; a++)
			start[a] = m.start[a] - m.plate_at[a];
		char err[512];
		if (estimate_gcode(&m, text, len, start, &e, err, sizeof err) < 0)
			return failed(p.command, "%s: %s", p.input, err);
	}
	if (p.json) {
		print_estimate_json(&e);
		return EXIT_OK;
	}
	char total[32];
	hms(total, sizeof total, e.total_s);
	printf("%s on %s: %s (%.0f s): cutting %.0f s, retract %.0f s, travel %.0f s (%.0f mm), dwell %.0f s\n",
	       p.input, m.name, total, e.total_s, e.cutting_s, e.retract_s, e.travel_s, e.travel_mm, e.dwell_s);
	return EXIT_OK;
}

/* ---------------------------------------------------------------- stl */

int cmd_stl(int argc, char **argv)
{
	static const struct option longopts[] = {
		{ "thickness", required_argument, NULL, OPT_THICKNESS },
		{ "segments", required_argument, NULL, OPT_SEGMENTS },
		{ "help", no_argument, NULL, 'h' },
		{ 0 },
	};
	_cleanup_parsed_ struct parsed p;
	int r = parse_args("stl", argc, argv, longopts,
			   "pitmill stl PLAN.json -o plate.stl [--thickness MM] [--segments K]\n"
			   "       (thickness defaults to the deepest possible pit + 1 mm)", "plate.stl", &p);
	if (r)
		return parse_exit_status(r);
	_cleanup_plan_ plan_t plan;
	if (load_plan(p.command, &plan, p.input) < 0)
		return EXIT_FAILED;
	double thickness = p.thickness > 0 ? p.thickness : plan.max_depth + 1.0;
	stl_mesh_t mesh = { 0 };
	char err[512];
	if (stl_build(&plan, thickness, p.segments, &mesh, err, sizeof err) < 0)
		return failed(p.command, "%s", err);
	r = stl_write(&mesh, p.output);
	if (r >= 0)
		fprintf(summary_stream(&p), "%s: %zu triangles, %zu pit%s, plate %.1f x %.1f x %.1f mm\n", p.output,
			mesh.n_tri, mesh.n_holes,
		       mesh.n_holes == 1 ? "" : "s",
		       plan.width, plan.height, thickness);
	stl_mesh_free(&mesh);
	if (r < 0)
		return failed(p.command, "cannot write %s: %s", p.output, strerror(-r));
	return EXIT_OK;
}
