/* Runs every registered test; last line "N passed, M failed". */
#include <stdlib.h>
#include <string.h>
#include "hal_host.h"
#include "runner.h"

#define MAX_TESTS 256

static struct {
	const char *name;
	test_fn fn;
} tests[MAX_TESTS];
static int n_tests;
static int failed_now;

void t_register(const char *name, test_fn fn)
{
	if (n_tests < MAX_TESTS) {
		tests[n_tests].name = name;
		tests[n_tests].fn = fn;
		n_tests++;
	}
}

void t_fail(const char *file, int line, const char *what)
{
	printf("  %s:%d: CHECK failed: %s\n", file, line, what);
	failed_now = 1;
}

void t_fail_eq(const char *file, int line, const char *a, const char *b,
	       long long va, long long vb)
{
	printf("  %s:%d: %s == %s failed: %lld != %lld\n", file, line, a, b,
	       va, vb);
	failed_now = 1;
}

int main(int argc, char **argv)
{
	int i, passed = 0, failed = 0;
	const char *only = argc > 1 ? argv[1] : 0;

	for (i = 0; i < n_tests; i++) {
		if (only && !strstr(tests[i].name, only))
			continue;
		host_reset();
		failed_now = 0;
		tests[i].fn();
		if (failed_now) {
			printf("FAIL %s\n", tests[i].name);
			failed++;
		} else {
			passed++;
		}
	}
	printf("%d passed, %d failed\n", passed, failed);
	return failed ? 1 : 0;
}
