/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file relay.h
 * @brief Where a tag's RangeReports go: one interface, several transports.
 *
 * The tag's node publishes every range to a struct relay. Implementations: the socket relay
 * (relay_socket.h: UNIX or TCP stream server, one framed Envelope per range, see
 * proto/PROTOCOL.md "Tag relay socket"), and in the simulator an in-memory collector. BLE GATT
 * and USB HID arrive with the hardware-transports work and implement the same two functions.
 *
 * publish() is called from the event loop and must not block: a transport that cannot take a
 * report now drops it and counts the drop.
 */
#ifndef RELAY_H
#define RELAY_H

#include <stdint.h>

#include "lodestone.pb.h"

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

#ifdef __cplusplus
}
#endif
#endif /* RELAY_H */
