/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file ls_link.h
 * @brief The message-per-unit links of proto/PROTOCOL.md: 64-byte USB HID reports, BLE GATT
 *        notifications and CAN ISO-TP messages carry one Envelope each, without a stream
 *        header. This file has their codecs and constants, and the per-stream sequence check.
 *
 * Everything here is pure (no I/O, no clock, no allocation) and portable: the tag (C11,
 * ARMv6) and the daemon (C++) use the same functions.
 *
 * Invariants (test/unit/proto/test_link.c): ls_hid_decode() reads only report[0 .. len) and
 * accepts exactly the reports ls_hid_encode() can produce; every rejection is one distinct
 * negative code; ls_seq_check() counts every envelope in exactly one class.
 */
#ifndef LS_LINK_H
#define LS_LINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "ls_msg.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- USB HID tag (PROTOCOL.md "USB HID tag") ------------------------------------------ */

#define LS_HID_REPORT_LEN   64u /**< one input report, no report id */
#define LS_HID_MAX_ENVELOPE 63u /**< byte 0 is the length */
#define LS_HID_USAGE_PAGE   0xFF00u
#define LS_HID_USAGE        0x0001u

/** Rejections of ls_hid_decode(). */
enum ls_hid_error {
	LS_HID_SHORT = -1,      /**< fewer than 64 bytes */
	LS_HID_OVERSIZE = -2,   /**< more than 64 bytes */
	LS_HID_BAD_LENGTH = -3, /**< length byte 0 or > 63 */
	LS_HID_MALFORMED = -4,  /**< the bytes are not an Envelope */
};

/**
 * @brief Put @p env into one 64-byte report. A RangeReport envelope that does not fit loses
 *        its diagnostic quality fields first (PROTOCOL.md); anything else that does not fit
 *        is refused.
 * @param[out] stripped set true when the quality fields were dropped to make it fit (may be
 *                      NULL)
 * @retval 0 success, @p report filled (unused bytes zero)
 * @retval -EMSGSIZE the envelope does not fit even without the quality fields
 * @retval -EINVAL the envelope cannot be encoded
 */
__attribute__((warn_unused_result)) int
ls_hid_encode(const ls_envelope *env, uint8_t report[LS_HID_REPORT_LEN], bool *stripped);

/**
 * @brief Decode one input report of @p len bytes as read from hidraw.
 * @return 0, or an @ref ls_hid_error
 */
__attribute__((warn_unused_result)) int ls_hid_decode(const uint8_t *report, size_t len,
						      ls_envelope *env);

/** @brief "short", "oversize", "bad-length", "malformed" or "ok". */
const char *ls_hid_error_name(int code);

/* ---- Sequence numbers (PROTOCOL.md "Sequence numbers") ---------------------------------- */

/** Counters of one receiving stream; zero it (or call ls_seq_reset()) when a stream starts. */
struct ls_seq {
	bool started;
	uint32_t last;         /**< highest seq accepted */
	uint64_t accepted;     /**< in order (possibly after a gap) */
	uint64_t lost;         /**< missing seq numbers between accepted ones */
	uint64_t duplicate;    /**< equal to the last accepted */
	uint64_t out_of_order; /**< lower than the last accepted */
	uint64_t unnumbered;   /**< seq 0 (allowed for hello and error only) */
};

enum ls_seq_verdict {
	LS_SEQ_OK = 0,
	LS_SEQ_UNNUMBERED = 1, /**< 0: pass on, not tracked */
	LS_SEQ_DUPLICATE = -1,
	LS_SEQ_OUT_OF_ORDER = -2,
};

/** @brief Forget the stream (a new connection, a replugged device). Counters are kept. */
void ls_seq_restart(struct ls_seq *s);

/**
 * @brief Classify @p seq. The first numbered envelope of a stream is accepted whatever its
 *        number; after that a higher one is accepted (a jump counts the missing ones as lost),
 *        an equal one is a duplicate and a lower one is out of order: drop those two.
 * @return an @ref ls_seq_verdict (>= 0: deliver)
 */
int ls_seq_check(struct ls_seq *s, uint32_t seq);

/* ---- BLE GATT relay (PROTOCOL.md "BLE GATT relay") ------------------------------------- */

/** 128-bit UUIDs, in the little-endian byte order ATT puts on the air. */
extern const uint8_t ls_gatt_service_uuid[16]; /**< 6e4c0001-7a1d-4c8e-9b3f-4c4f44455354 */
extern const uint8_t ls_gatt_range_uuid[16];   /**< 6e4c0002-...: notify, one Envelope each */
extern const uint8_t ls_gatt_config_uuid[16];  /**< 6e4c0003-...: read / write beacon_config */
extern const uint8_t ls_gatt_stats_uuid[16];   /**< 6e4c0004-...: read, Envelope{stats} */

#define LS_ATT_CID           4u   /**< L2CAP fixed channel of ATT on LE */
#define LS_ATT_MTU_DEFAULT   23u  /**< before an MTU exchange (Core v5.3 Vol 3 Part F §3.2.8) */
#define LS_ATT_MTU_MIN_RELAY 67u  /**< notifications need 64 bytes of payload */
#define LS_ATT_MTU_MAX       247u /**< what this side offers */

/** ATT opcodes (Core v5.3 Vol 3 Part F §3.4.8). */
enum ls_att_op {
	LS_ATT_ERROR_RSP = 0x01,
	LS_ATT_MTU_REQ = 0x02,
	LS_ATT_MTU_RSP = 0x03,
	LS_ATT_FIND_INFO_REQ = 0x04,
	LS_ATT_FIND_INFO_RSP = 0x05,
	LS_ATT_FIND_BY_TYPE_REQ = 0x06,
	LS_ATT_FIND_BY_TYPE_RSP = 0x07,
	LS_ATT_READ_BY_TYPE_REQ = 0x08,
	LS_ATT_READ_BY_TYPE_RSP = 0x09,
	LS_ATT_READ_REQ = 0x0A,
	LS_ATT_READ_RSP = 0x0B,
	LS_ATT_READ_BLOB_REQ = 0x0C,
	LS_ATT_READ_BLOB_RSP = 0x0D,
	LS_ATT_READ_BY_GROUP_REQ = 0x10,
	LS_ATT_READ_BY_GROUP_RSP = 0x11,
	LS_ATT_WRITE_REQ = 0x12,
	LS_ATT_WRITE_RSP = 0x13,
	LS_ATT_NOTIFY = 0x1B,
	LS_ATT_INDICATE = 0x1D,
	LS_ATT_CONFIRM = 0x1E,
	LS_ATT_WRITE_CMD = 0x52,
};

/** ATT error codes (§3.4.1.1). */
enum ls_att_err {
	LS_ATT_E_INVALID_HANDLE = 0x01,
	LS_ATT_E_READ_NOT_PERMITTED = 0x02,
	LS_ATT_E_WRITE_NOT_PERMITTED = 0x03,
	LS_ATT_E_INVALID_PDU = 0x04,
	LS_ATT_E_REQ_NOT_SUPPORTED = 0x06,
	LS_ATT_E_INVALID_OFFSET = 0x07,
	LS_ATT_E_NOT_FOUND = 0x0A,
	LS_ATT_E_NOT_LONG = 0x0B,
	LS_ATT_E_INVALID_LENGTH = 0x0D,
	LS_ATT_E_UNSUPPORTED_GROUP = 0x10,
	LS_ATT_E_CONFIG_REFUSED = 0x80, /**< application error: the config write was refused */
};

/** 16-bit UUIDs of the GATT declarations (Assigned Numbers §3.5, §3.7). */
enum ls_gatt_uuid16 {
	LS_UUID_PRIMARY_SERVICE = 0x2800,
	LS_UUID_CHARACTERISTIC = 0x2803,
	LS_UUID_CCCD = 0x2902,
	LS_UUID_GAP_SERVICE = 0x1800,
	LS_UUID_GATT_SERVICE = 0x1801,
	LS_UUID_DEVICE_NAME = 0x2A00,
	LS_UUID_APPEARANCE = 0x2A01,
};

/** Characteristic properties (§3.3.1.1). */
enum {
	LS_GATT_PROP_READ = 0x02,
	LS_GATT_PROP_WRITE = 0x08,
	LS_GATT_PROP_NOTIFY = 0x10,
};

/* ---- CAN backbone (PROTOCOL.md "CAN backbone") ------------------------------------------ */

#define LS_CAN_TO_GATEWAY_BASE 0x600u /**< beacon n sends on 0x600 + n */
#define LS_CAN_TO_BEACON_BASE  0x700u /**< the gateway sends to beacon n on 0x700 + n */
#define LS_CAN_MAX_BEACON      254u
#define LS_CAN_MAX_MESSAGE     1024u /**< one ISO-TP message: one Envelope */

/** @brief CAN id beacon @p id sends on. Precondition: id <= LS_CAN_MAX_BEACON. */
static inline uint32_t ls_can_beacon_tx_id(uint32_t id)
{
	return LS_CAN_TO_GATEWAY_BASE + id;
}

/** @brief CAN id the gateway sends to beacon @p id on. Precondition: id <= LS_CAN_MAX_BEACON. */
static inline uint32_t ls_can_beacon_rx_id(uint32_t id)
{
	return LS_CAN_TO_BEACON_BASE + id;
}

#ifdef __cplusplus
}
#endif
#endif /* LS_LINK_H */
