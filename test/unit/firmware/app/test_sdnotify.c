/* SPDX-License-Identifier: BSD-3-Clause */
/* sd_notify without libsystemd: datagrams to $NOTIFY_SOCKET (path and abstract), watchdog. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cmocka.h>

#include "sdnotify.h"

static int listener(const char *name, bool abstract)
{
	struct sockaddr_un a;
	int fd = socket(AF_UNIX, SOCK_DGRAM, 0);
	size_t n = strlen(name);

	memset(&a, 0, sizeof(a));
	a.sun_family = AF_UNIX;
	memcpy(a.sun_path + (abstract ? 1 : 0), name, n);
	socklen_t len =
		(socklen_t)(offsetof(struct sockaddr_un, sun_path) + n + (abstract ? 1 : 0));

	assert_int_equal(bind(fd, (struct sockaddr *)&a, len), 0);
	return fd;
}

static void expect(int fd, const char *msg)
{
	char buf[128];
	ssize_t n = recv(fd, buf, sizeof(buf) - 1, MSG_DONTWAIT);

	assert_true(n > 0);
	buf[n] = '\0';
	assert_string_equal(buf, msg);
}

static void test_path_socket_gets_ready_watchdog_stopping(void **state)
{
	(void)state;
	char path[64], pid[16];
	struct sdn s;

	snprintf(path, sizeof(path), "/tmp/lodestone-notify-%d", (int)getpid());
	unlink(path);
	int fd = listener(path, false);

	snprintf(pid, sizeof(pid), "%d", (int)getpid());
	setenv("NOTIFY_SOCKET", path, 1);
	setenv("WATCHDOG_USEC", "5000000", 1);
	setenv("WATCHDOG_PID", pid, 1);
	assert_int_equal(sdn_open(&s), 0);
	assert_true(s.enabled);
	assert_int_equal(sdn_watchdog_interval_us(&s), 2500000);
	assert_int_equal(sdn_send(&s, "READY=1"), 0);
	assert_int_equal(sdn_send(&s, "WATCHDOG=1"), 0);
	assert_int_equal(sdn_send(&s, "STOPPING=1"), 0);
	expect(fd, "READY=1");
	expect(fd, "WATCHDOG=1");
	expect(fd, "STOPPING=1");
	sdn_close(&s);
	close(fd);
	unlink(path);
}

static void test_abstract_socket_and_someone_elses_watchdog(void **state)
{
	(void)state;
	char name[64], at[66];
	struct sdn s;

	snprintf(name, sizeof(name), "lodestone-notify-%d", (int)getpid());
	snprintf(at, sizeof(at), "@%s", name);
	int fd = listener(name, true);

	setenv("NOTIFY_SOCKET", at, 1);
	setenv("WATCHDOG_USEC", "1000000", 1);
	setenv("WATCHDOG_PID", "1", 1); /* not us: no watchdog */
	assert_int_equal(sdn_open(&s), 0);
	assert_int_equal(sdn_watchdog_interval_us(&s), 0);
	assert_int_equal(sdn_send(&s, "READY=1"), 0);
	expect(fd, "READY=1");
	sdn_close(&s);
	close(fd);
}

static void test_outside_systemd_everything_is_a_no_op(void **state)
{
	(void)state;
	struct sdn s;

	unsetenv("NOTIFY_SOCKET");
	assert_int_equal(sdn_open(&s), 0);
	assert_false(s.enabled);
	assert_int_equal(sdn_send(&s, "READY=1"), 0);
	setenv("NOTIFY_SOCKET", "relative/path", 1);
	assert_int_equal(sdn_open(&s), -EINVAL);
	sdn_close(&s);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_path_socket_gets_ready_watchdog_stopping),
		cmocka_unit_test(test_abstract_socket_and_someone_elses_watchdog),
		cmocka_unit_test(test_outside_systemd_everything_is_a_no_op),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
