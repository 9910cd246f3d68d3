/*
 * harness.c — runner for the TEST()s of one unit-test program; see harness.h.
 */
#include "tests/harness.h"

#include <ftw.h>
#include <stdarg.h>
#include <stdlib.h>
#include <unistd.h>

#define MAX_TESTS 512

static struct { const char *name; test_fn fn; } tests[MAX_TESTS];
static int n_tests;
static int current_failures;
static const char *current_skip;
static char tmpdir[256];

void harness_register(const char *name, test_fn fn)
{
	if (n_tests == MAX_TESTS) {
		fprintf(stderr, "harness: more than %d tests in one program\n", MAX_TESTS);
		exit(2);
	}
	tests[n_tests].name = name;
	tests[n_tests].fn = fn;
	n_tests++;
}

void harness_fail(const char *file, int line, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fprintf(stdout, "  %s:%d: ", file, line);
	vfprintf(stdout, fmt, ap);
	fputc('\n', stdout);
	va_end(ap);
	fflush(stdout);
	current_failures++;
}

void harness_skip(const char *reason) { current_skip = reason; }
bool harness_failed(void) { return current_failures > 0; }

const char *harness_tmpdir(void)
{
	if (!tmpdir[0]) {
		const char *base = getenv("TMPDIR");
		snprintf(tmpdir, sizeof tmpdir, "%s/pitmill-test-XXXXXX", base ? base : "/tmp");
		if (!mkdtemp(tmpdir)) {
			perror("harness: mkdtemp");
			exit(2);
		}
	}
	return tmpdir;
}

const char *harness_build_dir(void)
{
	const char *b = getenv("PITMILL_BUILD");
	return b && *b ? b : "build";
}

static int remove_entry(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
	return remove(path);
}

static bool selected(int argc, char **argv, const char *name)
{
	if (argc < 2)
		return true;
	for (int i = 1; i < argc; i++)
		if (!strcmp(argv[i], name))
			return true;
	return false;
}

int main(int argc, char **argv)
{
	int passed = 0, failed = 0, skipped = 0;
	setvbuf(stdout, NULL, _IOLBF, 0);
	for (int i = 0; i < n_tests; i++) {
		if (!selected(argc, argv, tests[i].name))
			continue;
		current_failures = 0;
		current_skip = NULL;
		tmpdir[0] = 0;
		tests[i].fn();
		if (current_failures) {
			printf("FAIL %s (%d expectation%s; scratch kept in %s)\n", tests[i].name, current_failures,
			       current_failures == 1 ? "" : "s", tmpdir[0] ? tmpdir : "-");
			failed++;
			continue;
		}
		if (tmpdir[0])
			nftw(tmpdir, remove_entry, 16, FTW_DEPTH | FTW_PHYS);
		if (current_skip) {
			printf("skip %s: %s\n", tests[i].name, current_skip);
			skipped++;
		} else {
			printf("ok %s\n", tests[i].name);
			passed++;
		}
	}
	printf("RESULT %d %d %d\n", passed, failed, skipped);
	return failed ? 1 : 0;
}
