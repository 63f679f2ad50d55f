/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file gatt_server.h
 * @brief The tag's GATT server as a pure ATT state machine: one PDU in, at most one PDU out.
 *
 * The attribute table is fixed (proto/PROTOCOL.md "BLE GATT relay" lists every handle): the
 * GAP service (device name, appearance), the GATT service, and the Lodestone service with the
 * range characteristic (notify; one Envelope per notification), the config characteristic
 * (read / write: Envelope{beacon_config}) and the stats characteristic (read:
 * Envelope{stats}). Requests are answered as Core v5.3 Vol 3 Part F/G require, with the
 * documented error for anything else; commands that are not understood are ignored (§3.3).
 *
 * No I/O, no clock, no allocation: the shell (firmware/app/relay_ble.c) reads PDUs from the
 * L2CAP ATT channel, passes them here, and writes back what comes out. Tests drive it with
 * byte arrays (test/unit/firmware/ble/test_gatt_server.c).
 *
 * Invariants: gatt_server_handle() reads only pdu[0 .. len) and writes only rsp[0 .. cap)
 * and never more than the negotiated MTU; a notification never exceeds MTU - 3 bytes of
 * value: a message that does not fit is dropped and counted, never split.
 */
#ifndef GATT_SERVER_H
#define GATT_SERVER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "ls_link.h"
#include "ls_msg.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Handles of the attribute table (PROTOCOL.md). */
enum gatt_handle {
	GATT_H_GAP = 1,
	GATT_H_NAME_DECL = 2,
	GATT_H_NAME = 3,
	GATT_H_APPEARANCE_DECL = 4,
	GATT_H_APPEARANCE = 5,
	GATT_H_GATT = 6,
	GATT_H_LODESTONE = 7,
	GATT_H_RANGE_DECL = 8,
	GATT_H_RANGE = 9,
	GATT_H_RANGE_CCCD = 10,
	GATT_H_CONFIG_DECL = 11,
	GATT_H_CONFIG = 12,
	GATT_H_STATS_DECL = 13,
	GATT_H_STATS = 14,
	GATT_H_LAST = 14,
};

#define GATT_VALUE_MAX \
	160 /**< config and stats values [bytes]; an Envelope{stats} needs up to 124 */

struct gatt_server_stats {
	uint64_t requests;       /**< PDUs handled */
	uint64_t errors;         /**< Error Responses sent */
	uint64_t notified;       /**< notifications built */
	uint64_t dropped_mtu;    /**< envelope longer than MTU - 3 */
	uint64_t dropped_off;    /**< notifications not enabled by the client */
	uint64_t config_writes;  /**< accepted */
	uint64_t config_refused; /**< undecodable, or refused by on_config */
};

/**
 * Called for a write to the config characteristic, with the decoded BeaconConfig.
 * @return 0 to accept (the new value is stored and read back), -errno to refuse
 */
typedef int (*gatt_config_fn)(void *ctx, const lodestone_v1_BeaconConfig *cfg);

struct gatt_server {
	/* per connection */
	uint16_t mtu;   /**< ATT_MTU in force */
	bool notify_on; /**< CCCD bit 0 of the range characteristic */
	uint32_t seq;   /**< Envelope.seq of the last notification in this connection */
	/* the values */
	char name[33]; /**< GAP device name */
	uint8_t config[GATT_VALUE_MAX];
	size_t config_len;
	uint8_t stats_value[GATT_VALUE_MAX];
	size_t stats_len;
	gatt_config_fn on_config;
	void *on_config_ctx;
	struct gatt_server_stats stats;
};

/** @brief Set up with GAP name @p name (truncated to 32 bytes), no connection. */
void gatt_server_init(struct gatt_server *s, const char *name);

/** @brief A new connection: MTU back to 23, notifications off, seq restarts. */
void gatt_server_connect(struct gatt_server *s);

/**
 * @brief Set the value the config characteristic reads (the tag's configuration now).
 * @retval 0 success
 * @retval -EMSGSIZE encoding exceeds GATT_VALUE_MAX
 */
__attribute__((warn_unused_result)) int gatt_server_set_config(struct gatt_server *s,
							       const lodestone_v1_BeaconConfig *c);

/**
 * @brief Set the value the stats characteristic reads.
 * @retval 0 success
 * @retval -EMSGSIZE encoding exceeds GATT_VALUE_MAX
 */
__attribute__((warn_unused_result)) int gatt_server_set_stats(struct gatt_server *s,
							      const lodestone_v1_LinkStats *st);

/**
 * @brief Handle one ATT PDU from the client.
 * @param rsp  room for the answer; at least LS_ATT_MTU_MAX bytes
 * @return length of the answer to send (0: none, e.g. for a command)
 */
size_t gatt_server_handle(struct gatt_server *s, const uint8_t *pdu, size_t len, uint8_t *rsp,
			  size_t cap);

/**
 * @brief Build the notification of @p env on the range characteristic, numbering it with the
 *        connection's next seq (written into @p env->seq).
 * @param out room for at least LS_ATT_MTU_MAX bytes
 * @param[out] len PDU length
 * @retval 0 built
 * @retval -ENOTCONN the client has not enabled notifications (counted)
 * @retval -EMSGSIZE the envelope does not fit MTU - 3 (counted; seq not used up)
 * @retval -EINVAL the envelope cannot be encoded
 */
__attribute__((warn_unused_result)) int gatt_server_notify(struct gatt_server *s, ls_envelope *env,
							   uint8_t *out, size_t cap, size_t *len);

#ifdef __cplusplus
}
#endif
#endif /* GATT_SERVER_H */
