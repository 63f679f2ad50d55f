/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file relay.h
 * @brief Where a tag's RangeReports go: one interface, several transports.
 *
 * The tag's node publishes every range to a struct relay. Implementations: the socket relay
 * (relay_socket.h: UNIX or TCP stream server, one framed Envelope per range, see
 * proto/PROTOCOL.md "Tag relay socket"), the USB HID gadget (relay_hid.h), the BLE GATT server
 * (relay_ble.h), and in the simulator an in-memory collector. relay_any.h picks one from the
 * configuration's `relay` value.
 *
 * publish() is called from the event loop and must not block: a transport that cannot take a
 * report now drops it and counts the drop.
 */
#ifndef RELAY_H
#define RELAY_H

#include <stdint.h>

#include "ls_msg.h"

#ifdef __cplusplus
extern "C" {
#endif

struct relay_ops {
	/** Hand over one report. 0 = taken (or dropped and counted), -errno = transport broken. */
	int (*publish)(void *ctx, const lodestone_v1_RangeReport *r, uint64_t now_us);
};

struct relay {
	const struct relay_ops *ops;
	void *ctx;
};

enum relay_kind {
	RELAY_NONE = 0, /**< "none" */
	RELAY_SOCKET,   /**< "unix:/path", "tcp:HOST:PORT" */
	RELAY_HID,      /**< "hid:/dev/hidgN" */
	RELAY_BLE,      /**< "ble:hciN" */
};

/** @brief Which relay the configuration value @p spec names; -EINVAL when none. Pure. */
int relay_kind_of(const char *spec);

#define RELAY_SOFTWARE "lodestone-tag/0.1.0"

/**
 * @brief The first envelope of every stream a tag relays (PROTOCOL.md "Tag relay socket"):
 *        hello with protocol version 1, device_id "tag-<id>", CAPABILITY_RANGES, software.
 *        @p env->seq is left 0 for the caller to number.
 */
void relay_make_hello(ls_envelope *env, uint32_t tag_id, uint64_t now_us);

/** @brief Envelope{sent_us: now_us, range: *rep}; seq left 0 for the caller. */
void relay_make_range(ls_envelope *env, const lodestone_v1_RangeReport *rep, uint64_t now_us);

#ifdef __cplusplus
}
#endif
#endif /* RELAY_H */
