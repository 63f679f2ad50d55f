/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file twr_frame.h
 * @brief Ranging frames: IEEE 802.15.4-2011 data frames carrying the four DS-TWR messages.
 *
 * MAC header (9 octets, little-endian): frame control 0x8841 (data frame, PAN id compression,
 * short destination and source addresses, frame version 0, no security, no ACK request),
 * sequence number, destination PAN id, destination address, source address. Then the payload:
 * one function code octet, the 16-bit exchange id, and per message:
 *
 *     POLL      tag -> beacon   (nothing more)                                   3 octets
 *     RESPONSE  beacon -> tag   resp_tx_sched (40-bit, beacon clock)             8 octets
 *     FINAL     tag -> beacon   (nothing more)                                   3 octets
 *     REPORT    beacon -> tag   poll_rx, resp_tx, final_rx (40-bit each)        18 octets
 *
 * The chip appends the 2-octet FCS. REPORT's timestamps are what the beacon's chip measured
 * (RX_STAMP, TX_STAMP): the range never depends on a predicted time. RESPONSE's resp_tx_sched
 * (the time the beacon scheduled it for) is only a TDMA time reference for tags.
 * proto/PROTOCOL.md, section "UWB ranging frames", is the normative description.
 *
 * Decoder invariants (tested in test/unit/firmware/twr/test_twr_frame.c and fuzzed by
 * test/fuzz/fuzz_twr_frame.c): it reads only in[0 .. len); it accepts exactly one frame control
 * value and exactly the length its function code defines (a truncated or padded frame is
 * -EBADMSG); an unknown function code is -ENOMSG; encode(decode(x)) == x for every accepted x.
 */
#ifndef TWR_FRAME_H
#define TWR_FRAME_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define TWR_FRAME_FC       0x8841u
#define TWR_FRAME_MHR_LEN  9u
#define TWR_FRAME_MAX_LEN  (TWR_FRAME_MHR_LEN + 18u)
#define TWR_ADDR_BROADCAST 0xFFFFu

enum twr_msg {
	TWR_MSG_POLL = 0xA1,
	TWR_MSG_RESPONSE = 0xA2,
	TWR_MSG_FINAL = 0xA3,
	TWR_MSG_REPORT = 0xA4,
};

struct twr_frame {
	uint8_t seq; /**< 802.15.4 sequence number (per sender) */
	uint16_t pan_id;
	uint16_t dst;
	uint16_t src;
	uint8_t type;   /**< enum twr_msg */
	uint16_t xid;   /**< exchange id, chosen by the tag, echoed by the beacon */
	uint64_t ts[3]; /**< RESPONSE: ts[0] = resp_tx_sched; REPORT: poll_rx, resp_tx, final_rx */
};

/** @brief Length of a frame of @p type (without FCS), 0 for an unknown type. */
size_t twr_frame_len(uint8_t type);

/**
 * @brief Encode @p f.
 * @retval 0 success, *@p len set
 * @retval -EINVAL unknown type
 * @retval -ENOSPC @p cap too small
 */
__attribute__((warn_unused_result)) int twr_frame_encode(const struct twr_frame *f, uint8_t *out,
							 size_t cap, size_t *len);

/**
 * @brief Decode a received MAC frame (FCS already removed by the driver).
 * @retval 0 a ranging frame
 * @retval -EBADMSG not an 802.15.4 frame of our shape, or truncated / padded
 * @retval -ENOMSG well-formed header but an unknown function code
 */
__attribute__((warn_unused_result)) int twr_frame_decode(const uint8_t *in, size_t len,
							 struct twr_frame *f);

#ifdef __cplusplus
}
#endif
#endif /* TWR_FRAME_H */
