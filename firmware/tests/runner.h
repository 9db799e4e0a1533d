/* Minimal host test runner: TEST() registers, CHECK*() end the test. */
#ifndef RUNNER_H
#define RUNNER_H

#include <stdio.h>

typedef void (*test_fn)(void);

void t_register(const char *name, test_fn fn);
void t_fail(const char *file, int line, const char *what);
void t_fail_eq(const char *file, int line, const char *a, const char *b,
	       long long va, long long vb);

#define TEST(name)							\
	static void name(void);						\
	__attribute__((constructor)) static void reg_##name(void)	\
	{								\
		t_register(#name, name);				\
	}								\
	static void name(void)

#define CHECK(c)							\
	do {								\
		if (!(c)) {						\
			t_fail(__FILE__, __LINE__, #c);			\
			return;						\
		}							\
	} while (0)

#define CHECK_EQ(a, b)							\
	do {								\
		long long a_ = (long long)(a), b_ = (long long)(b);	\
		if (a_ != b_) {						\
			t_fail_eq(__FILE__, __LINE__, #a, #b, a_, b_);	\
			return;						\
		}							\
	} while (0)

#endif
