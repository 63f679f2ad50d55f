/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file relay_ble.h
 * @brief The tag's BLE relay: a GATT server (firmware/ble/gatt_server.h) on the kernel's
 *        L2CAP ATT channel that notifies every RangeReport to the connected phone, one
 *        Envelope per notification (proto/PROTOCOL.md "BLE GATT relay").
 *
 * On open: power the controller, advertise the Lodestone service (connectable, name
 * "lodestone-tag-<id>"), listen on ATT. One central at a time (the phone the tag is clipped
 * to); a second is refused and counted. Each connection is a new stream: its notifications
 * are numbered from 1 (Envelope.seq), and the first one after the client enables them is a
 * hello. A report is notified only when the client enabled notifications and it fits MTU - 3;
 * otherwise it is dropped and counted. A full socket buffer (the link cannot keep up) drops
 * and counts too. The kernel resumes advertising after a disconnection.
 *
 * Config characteristic: reads the tag's configuration as Envelope{beacon_config}; a write
 * goes to @c on_config (the program applies it or refuses it).
 *
 * Ownership: the struct owns its sockets. Event loop only; open may block up to 2 s (set-up).
 */
#ifndef RELAY_BLE_H
#define RELAY_BLE_H

#include <poll.h>
#include <stdbool.h>
#include <stdint.h>

#include "bt_link.h"
#include "gatt_server.h"
#include "log.h"
#include "relay.h"

#ifdef __cplusplus
extern "C" {
#endif

struct relay_ble_stats {
	uint64_t accepted;
	uint64_t refused; /**< a second central while one is connected */
	uint64_t disconnects;
	uint64_t sent;         /**< notifications written */
	uint64_t dropped_busy; /**< socket buffer full */
	uint64_t dropped_mtu;  /**< envelope longer than MTU - 3 */
	uint64_t dropped_off;  /**< no client, or notifications not enabled */
	uint64_t pdus_in;
};

struct relay_ble {
	struct bt_mgmt mgmt;
	int listen_fd;
	int fd; /**< the connected central, -1 when none */
	uint32_t tag_id;
	bool greeted; /**< hello sent in this connection */
	struct gatt_server gatt;
	struct relay relay; /**< hand this to the node */
	const struct lg *log;
	struct relay_ble_stats stats;
};

/**
 * @brief Power controller @p dev ("hci0"), advertise, listen.
 * @param cfg the configuration the config characteristic reads
 * @param on_config called with a written configuration (NULL: writes refused)
 * @retval 0 success
 * @retval -EINVAL bad device name
 * @retval -ENODEV no such controller
 * @retval -errno socket, management or bind failure
 */
__attribute__((warn_unused_result)) int relay_ble_open(struct relay_ble *r, const char *dev,
						       uint32_t tag_id,
						       const lodestone_v1_BeaconConfig *cfg,
						       gatt_config_fn on_config, void *ctx,
						       const struct lg *log);

void relay_ble_close(struct relay_ble *r);

/** @brief Accept, answer ATT requests, notice disconnections. Never blocks. */
void relay_ble_service(struct relay_ble *r, uint64_t now_us);

/** @brief The listener and the connection, POLLIN. */
int relay_ble_pollfds(const struct relay_ble *r, struct pollfd *p, int max);

/** @brief Build the advertising and scan response data for tag @p id (for tests). */
void relay_ble_adv_data(uint32_t id, uint8_t adv[31], size_t *adv_len, uint8_t scan[31],
			size_t *scan_len);

#ifdef __cplusplus
}
#endif
#endif /* RELAY_BLE_H */
