/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file sdnotify.h
 * @brief The systemd notification protocol (sd_notify(3)), without libsystemd.
 *
 * Under systemd with Type=notify, $NOTIFY_SOCKET names a UNIX datagram socket (a path, or an
 * abstract name starting with '@'); each notification is one datagram of newline-separated
 * "KEY=VALUE" lines: READY=1 when started, WATCHDOG=1 at least every $WATCHDOG_USEC / 2 when
 * WatchdogSec= is set (and $WATCHDOG_PID, if present, is our pid), STOPPING=1 on the way out,
 * STATUS=... for `systemctl status`. Outside systemd every call is a no-op returning 0.
 */
#ifndef SDNOTIFY_H
#define SDNOTIFY_H

#include <stdbool.h>
#include <stdint.h>
#include <sys/socket.h>
#include <sys/un.h>

#ifdef __cplusplus
extern "C" {
#endif

struct sdn {
	int fd;
	struct sockaddr_un addr;
	socklen_t addr_len;
	uint64_t watchdog_us; /**< $WATCHDOG_USEC, 0 = no watchdog */
	bool enabled;
};

/**
 * @brief Read the environment and open the socket.
 * @retval 0 (also when not under systemd: s->enabled is then false)
 * @retval -EINVAL $NOTIFY_SOCKET is not a usable address
 * @retval -errno socket() failed
 */
__attribute__((warn_unused_result)) int sdn_open(struct sdn *s);

/** @brief Send one notification, e.g. "READY=1". @retval 0 / -errno (never blocks) */
__attribute__((warn_unused_result)) int sdn_send(struct sdn *s, const char *msg);

/** @brief How often to send WATCHDOG=1 [us] (half the watchdog period), 0 = never. */
uint64_t sdn_watchdog_interval_us(const struct sdn *s);

void sdn_close(struct sdn *s);

#ifdef __cplusplus
}
#endif
#endif /* SDNOTIFY_H */
