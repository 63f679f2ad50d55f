/* SPDX-License-Identifier: BSD-3-Clause */
#define _POSIX_C_SOURCE 200809L /* write */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "log.h"

void lg_init(struct lg *l, int fd, int level, const char *name)
{
	memset(l, 0, sizeof(*l));
	l->fd = fd;
	l->level = level;
	l->journal = getenv("JOURNAL_STREAM") != NULL;
	snprintf(l->name, sizeof(l->name), "%s", name != NULL ? name : "");
}

int lg_level_parse(const char *s)
{
	static const struct {
		const char *name;
		int level;
	} names[] = {{"err", LG_ERR},      {"error", LG_ERR}, {"warn", LG_WARN},
		     {"warning", LG_WARN}, {"info", LG_INFO}, {"debug", LG_DEBUG}};

	for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++) {
		if (strcmp(s, names[i].name) == 0) {
			return names[i].level;
		}
	}
	return -1;
}

static const char *level_name(int level)
{
	switch (level) {
	case LG_ERR:
		return "error";
	case LG_WARN:
		return "warn";
	case LG_INFO:
		return "info";
	default:
		return "debug";
	}
}

bool lg_enabled(const struct lg *l, int level)
{
	return l != NULL && l->fd >= 0 && level <= l->level;
}

void lg_write(const struct lg *l, int level, const char *msg)
{
	char line[512];
	char stamp[40] = "";
	int n;

	if (!lg_enabled(l, level)) {
		return;
	}
	if (l->journal) {
		n = snprintf(line, sizeof(line), "<%d>%s: %s", level, l->name, msg);
	} else {
		if (l->stamp != NULL) {
			l->stamp(l->stamp_ctx, stamp, sizeof(stamp));
		}
		n = snprintf(line, sizeof(line), "%s%s%s %s: %s", stamp, stamp[0] ? " " : "",
			     l->name, level_name(level), msg);
	}
	if (n < 0) {
		return;
	}
	size_t len = (size_t)n < sizeof(line) - 1 ? (size_t)n : sizeof(line) - 2;

	line[len++] = '\n';
	/* One write per line so lines from several processes do not interleave. */
	ssize_t w = write(l->fd, line, len);

	(void)w;
}
