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
#include <stdio.h>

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
	int level;                                       /**< lines above this level are dropped */
	int fd;                                          /**< -1: discard everything */
	bool journal;                                    /**< "<N>" prefixes for journald */
	char name[24];                                   /**< e.g. "tag-1" */
	void (*stamp)(void *ctx, char *buf, size_t cap); /**< writes a time, NUL-terminated */
	void *stamp_ctx;
};

/** @brief A logger to @p fd at @p level named @p name (journal mode from JOURNAL_STREAM). */
void lg_init(struct lg *l, int fd, int level, const char *name);

/** @brief Parse "err", "warn", "info", "debug"; -1 when unknown. */
int lg_level_parse(const char *s);

/** @brief Whether a line at @p level would be written. */
bool lg_enabled(const struct lg *l, int level);

/** @brief Write one preformatted line (a newline is added). Never fails; errors are dropped. */
void lg_write(const struct lg *l, int level, const char *msg);

/**
 * @brief Log one printf-style line. A macro (not a varargs function) so the arguments are not
 *        even evaluated when the level is off, and the format is checked by snprintf's own
 *        attribute.
 */
#define lg_printf(l, level, ...)                                                 \
	do {                                                                     \
		if (lg_enabled((l), (level))) {                                  \
			char lg_line_[400];                                      \
			(void)snprintf(lg_line_, sizeof(lg_line_), __VA_ARGS__); \
			lg_write((l), (level), lg_line_);                        \
		}                                                                \
	} while (0)

#ifdef __cplusplus
}
#endif
#endif /* LG_LOG_H */
