/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file relay_any.h
 * @brief The tag's relay chosen by the configuration's `relay` value:
 *        "unix:/path", "tcp:HOST:PORT" (relay_socket.h), "hid:/dev/hidgN" (relay_hid.h),
 *        "ble:hciN" (relay_ble.h) or "none".
 *
 * Ownership: the struct holds the chosen relay by value (the largest is a few tens of KiB:
 * keep it static or on the heap, not on a small stack).
 */
#ifndef RELAY_ANY_H
#define RELAY_ANY_H

#include <poll.h>
#include <stdint.h>

#include "log.h"
#include "relay.h"
#include "relay_ble.h"
#include "relay_hid.h"
#include "relay_socket.h"

#ifdef __cplusplus
extern "C" {
#endif

struct relay_any {
	enum relay_kind kind;
	union {
		struct relay_socket sock;
		struct relay_hid hid;
		struct relay_ble ble;
	} u;
};

#define RELAY_ANY_MAX_POLLFDS (1 + RELAY_MAX_CLIENTS)

/**
 * @brief Open the relay @p spec names ("none" opens nothing and succeeds).
 * @param cfg, on_config, ctx  BLE only: the config characteristic (relay_ble_open())
 * @return 0 or -errno from the chosen relay's open
 */
__attribute__((warn_unused_result)) int relay_any_open(struct relay_any *r, const char *spec,
						       uint32_t tag_id,
						       const lodestone_v1_BeaconConfig *cfg,
						       gatt_config_fn on_config, void *ctx,
						       const struct lg *log);

/** @brief The relay to hand to the node; NULL for "none". */
struct relay *relay_any_relay(struct relay_any *r);

int relay_any_pollfds(const struct relay_any *r, struct pollfd *p, int max);
void relay_any_service(struct relay_any *r, uint64_t now_us);
void relay_any_close(struct relay_any *r);

#ifdef __cplusplus
}
#endif
#endif /* RELAY_ANY_H */
