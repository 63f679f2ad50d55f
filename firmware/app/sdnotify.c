/* SPDX-License-Identifier: BSD-3-Clause */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sdnotify.h"

int sdn_open(struct sdn *s)
{
	const char *path = getenv("NOTIFY_SOCKET");
	const char *wd = getenv("WATCHDOG_USEC");
	const char *wpid = getenv("WATCHDOG_PID");

	memset(s, 0, sizeof(*s));
	s->fd = -1;
	if (path == NULL || path[0] == '\0') {
		return 0;
	}
	size_t n = strlen(path);

	if ((path[0] != '/' && path[0] != '@') || n >= sizeof(s->addr.sun_path)) {
		return -EINVAL;
	}
	s->addr.sun_family = AF_UNIX;
	memcpy(s->addr.sun_path, path, n);
	if (path[0] == '@') {
		s->addr.sun_path[0] = '\0'; /* abstract namespace */
	}
	s->addr_len = (socklen_t)(offsetof(struct sockaddr_un, sun_path) + n);
	s->fd = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
	if (s->fd < 0) {
		return -errno;
	}
	s->enabled = true;
	if (wd != NULL) {
		char *end;
		unsigned long long us = strtoull(wd, &end, 10);
		bool ours = true;

		if (wpid != NULL) {
			ours = strtol(wpid, NULL, 10) == (long)getpid();
		}
		if (*end == '\0' && us > 0 && ours) {
			s->watchdog_us = us;
		}
	}
	return 0;
}

int sdn_send(struct sdn *s, const char *msg)
{
	if (!s->enabled) {
		return 0;
	}
	ssize_t n = sendto(s->fd, msg, strlen(msg), MSG_NOSIGNAL | MSG_DONTWAIT,
			   (const struct sockaddr *)&s->addr, s->addr_len);

	return n < 0 ? -errno : 0;
}

uint64_t sdn_watchdog_interval_us(const struct sdn *s)
{
	return s->watchdog_us / 2;
}

void sdn_close(struct sdn *s)
{
	if (s->fd >= 0) {
		close(s->fd);
	}
	s->fd = -1;
	s->enabled = false;
}
