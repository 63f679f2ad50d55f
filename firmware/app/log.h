/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file log.h
 * @brief A small leveled logger that writes whole lines to a file descriptor.
 *
 * No global state: every component gets a struct lg. Under systemd (JOURNAL_STREAM set) lines
 * carry the "<N>" syslog level prefix journald understands (sd-daemon(3)); otherwise a
 * timestamp from the optional stamp callback (wall clock in the programs, virtual time in the
 * simulator) and the level name.
 */
#ifndef LG_LOG_H
#define LG_LOG_H

#include <stdbool.h>
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

enum lg_level {
	LG_ERR = 3,
	LG_WARN = 4,
	LG_INFO = 6,
	LG_DEBUG = 7,
};

struct lg {
	int level;      /**< lines above this level are dropped */
	int fd;         /**< -1: discard everything */
	bool journal;   /**< "<N>" prefixes for journald */
	char name[24];  /**< e.g. "tag-1" */
	void (*stamp)(void *ctx, char *buf, size_t cap); /**< writes a time, NUL-terminated */
	void *stamp_ctx;
};

/** @brief A logger to @p fd at @p level named @p name (journal mode from JOURNAL_STREAM). */
void lg_init(struct lg *l, int fd, int level, const char *name);

/** @brief Parse "err", "warn", "info", "debug"; -1 when unknown. */
int lg_level_parse(const char *s);

/** @brief Log one line (a newline is added). Never fails; a short write is dropped. */
void lg_printf(const struct lg *l, int level, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));

#ifdef __cplusplus
}
#endif
#endif /* LG_LOG_H */
