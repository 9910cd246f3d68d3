/*
 * harness.h — pitmill's unit-test harness.
 *
 * Each tests/unit/test_*.c is one program made of TEST() functions. The
 * harness runs them in order (or those named on the command line), prints
 * one line per test — "ok NAME", "FAIL NAME: file:line: what was expected",
 * "skip NAME: reason" — and last "RESULT <passed> <failed> <skipped>", the
 * line tests/run adds up. Integration tests in other languages print the
 * same lines (see tests/README.md).
 *
 * A failed EXPECT records the failure and lets the test go on, so one run
 * shows every broken expectation; ASSERT stops the test.
 */
#ifndef PITMILL_TESTS_HARNESS_H
#define PITMILL_TESTS_HARNESS_H

#include <errno.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

typedef void (*test_fn)(void);
void harness_register(const char *name, test_fn fn);
void harness_fail(const char *file, int line, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
void harness_skip(const char *reason);
bool harness_failed(void);
/* A per-test scratch directory (removed after the test unless it failed). */
const char *harness_tmpdir(void);
/* The build directory (binaries live there), from $PITMILL_BUILD or "build". */
const char *harness_build_dir(void);

#define TEST(name)                                                                   \
	static void name(void);                                                      \
	__attribute__((constructor)) static void register_##name(void) {            \
		harness_register(#name, name);                                       \
	}                                                                            \
	static void name(void)

#define EXPECT(cond)                                                                 \
	do { if (!(cond)) harness_fail(__FILE__, __LINE__, "expected %s", #cond); } while (0)
#define EXPECT_MSG(cond, ...)                                                        \
	do { if (!(cond)) harness_fail(__FILE__, __LINE__, __VA_ARGS__); } while (0)
#define EXPECT_INT_EQ(a, b)                                                          \
	do { long long _a = (long long)(a), _b = (long long)(b);                     \
	     if (_a != _b) harness_fail(__FILE__, __LINE__, "expected %s == %s, got %lld and %lld", #a, #b, _a, _b); } while (0)
#define EXPECT_NEAR(a, b, tol)                                                       \
	do { double _a = (a), _b = (b), _t = (tol);                                  \
	     if (!(fabs(_a - _b) <= _t)) harness_fail(__FILE__, __LINE__, "expected %s ≈ %s within %g, got %.12g and %.12g", #a, #b, _t, _a, _b); } while (0)
#define EXPECT_LE(a, b)                                                              \
	do { double _a = (a), _b = (b);                                              \
	     if (!(_a <= _b)) harness_fail(__FILE__, __LINE__, "expected %s <= %s, got %.12g and %.12g", #a, #b, _a, _b); } while (0)
#define EXPECT_STR_EQ(a, b)                                                          \
	do { const char *_a = (a), *_b = (b);                                        \
	     if (!_a || !_b || strcmp(_a, _b)) harness_fail(__FILE__, __LINE__, "expected %s == %s, got \"%s\" and \"%s\"", #a, #b, _a ? _a : "(null)", _b ? _b : "(null)"); } while (0)
/* A call returning 0 / negative errno must succeed. */
#define EXPECT_OK(call)                                                              \
	do { int _r = (call); if (_r < 0) harness_fail(__FILE__, __LINE__, "%s failed: %s", #call, strerror(-_r)); } while (0)
#define ASSERT(cond)                                                                 \
	do { if (!(cond)) { harness_fail(__FILE__, __LINE__, "expected %s", #cond); return; } } while (0)
#define ASSERT_OK(call)                                                              \
	do { int _r = (call); if (_r < 0) { harness_fail(__FILE__, __LINE__, "%s failed: %s", #call, strerror(-_r)); return; } } while (0)
#define SKIP(reason) do { harness_skip(reason); return; } while (0)

#endif
