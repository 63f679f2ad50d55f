/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file can_backbone.h
 * @brief The beacon's side of the wired CAN backbone (proto/PROTOCOL.md "CAN backbone"): one
 *        ISO-TP socket (Linux CAN_ISOTP) sending Envelope{beacon_health} on CAN id 0x600 + id
 *        about once a second and receiving Envelope{beacon_config} on 0x700 + id.
 *
 * Faults never stop the beacon: a missing interface (not up yet, unplugged USB-CAN adapter),
 * a send that fails (ENETDOWN, no flow control from a gateway that is not there: ECOMM), and
 * a bus-off reported by the controller (CAN error frame with CAN_ERR_BUSOFF, watched on a
 * CAN_RAW socket) all close the ISO-TP socket, count the fault, and retry once a second. A
 * state change is logged once.
 *
 * A received config is decoded and handed to @c on_config; the beacon echoes the applied
 * config_version in its next health message (filled by @c fill_health).
 *
 * Ownership: the struct owns its sockets. Event loop only, never blocks.
 */
#ifndef CAN_BACKBONE_H
#define CAN_BACKBONE_H

#include <poll.h>
#include <stdbool.h>
#include <stdint.h>

#include "log.h"
#include "ls_msg.h"

#ifdef __cplusplus
extern "C" {
#endif

#define CAN_BACKBONE_RETRY_US 1000000u

/** Fill the health message to send now (id and config_version included). */
typedef void (*can_health_fn)(void *ctx, lodestone_v1_BeaconHealth *h, uint64_t now_us);
/** Apply a configuration from the gateway. @return 0 applied, -errno refused */
typedef int (*can_config_fn)(void *ctx, const lodestone_v1_BeaconConfig *c);

enum can_bus_state {
	CAN_BUS_DOWN = 0, /**< no socket: interface missing or down, or after a fault */
	CAN_BUS_UP = 1,
	CAN_BUS_OFF = 2, /**< the controller reported bus-off; waiting for its restart */
};

struct can_backbone_stats {
	uint64_t health_sent;
	uint64_t send_errors; /**< ISO-TP send failed (no gateway, link down) */
	uint64_t configs;     /**< applied */
	uint64_t configs_refused;
	uint64_t malformed;  /**< received bytes that are not an Envelope{beacon_config} */
	uint64_t bus_off;    /**< bus-off error frames */
	uint64_t bus_errors; /**< other controller error frames */
	uint64_t opens;      /**< successful (re)opens */
};

struct can_backbone {
	char ifname[16];
	uint32_t id;
	uint32_t period_us;
	int fd;     /**< ISO-TP, -1 when down */
	int err_fd; /**< CAN_RAW error frames, -1 when down */
	enum can_bus_state state;
	uint64_t retry_us, next_health_us;
	uint32_t seq;
	can_health_fn fill_health;
	can_config_fn on_config;
	void *ctx;
	const struct lg *log;
	struct can_backbone_stats stats;
};

/**
 * @brief Start the backbone on @p ifname for beacon @p id. A missing interface is not an
 *        error (retried); only bad arguments are.
 * @retval 0 success
 * @retval -EINVAL interface name too long, or id > 254
 */
__attribute__((warn_unused_result)) int
can_backbone_open(struct can_backbone *b, const char *ifname, uint32_t id, uint32_t period_ms,
		  can_health_fn fill_health, can_config_fn on_config, void *ctx,
		  const struct lg *log);

void can_backbone_close(struct can_backbone *b);

/** @brief Receive, send health when due, reopen when due. Never blocks. */
void can_backbone_service(struct can_backbone *b, uint64_t now_us);

/** @brief When service wants to run next [µs, the clock of now_us]. */
uint64_t can_backbone_next_us(const struct can_backbone *b);

int can_backbone_pollfds(const struct can_backbone *b, struct pollfd *p, int max);

/** @brief "up", "down" or "bus-off". */
const char *can_bus_state_name(enum can_bus_state s);

#ifdef __cplusplus
}
#endif
#endif /* CAN_BACKBONE_H */
