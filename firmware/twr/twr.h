/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file twr.h
 * @brief Asymmetric double-sided two-way ranging: the pure protocol state machine.
 *
 * One struct twr is one device (a tag or a beacon). It owns no I/O, no clock and no thread:
 * the shell (firmware/app/node.c) feeds it events with the time and whatever the radio
 * reported, and carries out what it asks for in struct twr_output (transmit a frame now or at
 * a chip time, turn the receiver on, publish a range). It returns the next host time at which
 * it wants a TWR_EV_TIMEOUT. Bitcraze's onEvent(dev, event) -> timeout shape, without the
 * statics, so any number of tags and beacons live in one simulation.
 *
 * The exchange (tag T, beacon B; every timestamp measured by the chip that owns it):
 *
 *     T --POLL-->      B   T: poll_tx              B: poll_rx
 *     T <--RESPONSE--  B   T: resp_rx              B: resp_tx  (delayed TX at poll_rx + reply)
 *     T --FINAL-->     B   T: final_tx (delayed TX at resp_rx + reply)    B: final_rx
 *     T <--REPORT--    B   carries poll_rx, resp_tx, final_rx as B's chip measured them
 *
 * The tag computes the range (twr_ds_tof(), 40-bit wrap everywhere), subtracts the APS011 range
 * bias for the RESPONSE's receive level, and reports the carrier-integrator clock offset. It
 * ranges to its beacon list round-robin. With slot_count > 1, tags share the channel by TDMA:
 * slots are laid on the 40-bit clock of one sync beacon, which every tag tracks from the
 * RESPONSE frames it sends or overhears (see twr.c for the slot grid).
 *
 * Bad input: a frame from another PAN, a truncated or unknown frame, a frame for another
 * device, or a REPORT for another exchange is counted in struct twr_stats and ignored (the
 * receiver is re-armed for what the state still waits for).
 */
#ifndef TWR_H
#define TWR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "twr_frame.h"
#include "twr_time.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TWR_MAX_BEACONS 16
#define TWR_NO_TIMEOUT  UINT64_MAX

enum twr_role {
	TWR_ROLE_TAG = 1,
	TWR_ROLE_BEACON = 2,
};

/** Configuration, fixed after twr_init(). Times are microseconds unless named otherwise. */
struct twr_config {
	enum twr_role role;
	uint16_t pan_id;
	uint16_t addr;              /**< this device's short address */
	uint16_t tx_antenna_delay;  /**< [ticks] beacon: to state resp_tx_sched */
	uint32_t reply_us;          /**< RMARKER-to-RMARKER reply time of RESPONSE and FINAL */
	uint32_t resp_timeout_us;   /**< tag: from POLL end to RESPONSE end, chip RX timeout */
	uint32_t final_timeout_us;  /**< beacon: from RESPONSE end to FINAL end */
	uint32_t report_timeout_us; /**< tag: from FINAL end to REPORT end */
	uint32_t exchange_us;       /**< tag: worst case from POLL preamble to REPORT handled */
	uint32_t shr_us;            /**< preamble + SFD airtime (delayed POLL at a slot start) */
	uint32_t frame_us;          /**< airtime of the longest ranging frame (host deadlines) */
	uint32_t gap_us;            /**< tag: idle time between exchanges */
	uint32_t backstop_us;       /**< host timeout added to every chip timeout */
	uint8_t channel;            /**< for the bias table */
	uint8_t prf_mhz;
	bool bias_correction;
	/* tag only */
	uint16_t beacons[TWR_MAX_BEACONS];
	uint8_t n_beacons;
	uint8_t slot_index;   /**< 0 .. slot_count-1 */
	uint8_t slot_count;   /**< 1 = no TDMA */
	uint32_t slot_us;     /**< slot length (>= 1000) */
	uint16_t sync_beacon; /**< TDMA time reference (0 = first in beacons) */
};

/** Per-beacon statistics kept by a tag. */
struct twr_beacon_stats {
	uint16_t addr;
	uint32_t attempts;        /**< POLLs started */
	uint32_t successes;       /**< ranges produced */
	uint32_t timeouts;        /**< RESPONSE or REPORT never came */
	uint32_t rx_errors;       /**< receive errors while waiting */
	uint32_t tx_failed;       /**< delayed TX late, or radio error */
	uint32_t report_mismatch; /**< REPORT for another exchange */
	uint64_t first_us;        /**< host time of the first attempt */
	uint64_t last_us;         /**< host time of the last success */
};

/** Counters of everything received or refused. Never reset by the core. */
struct twr_stats {
	uint32_t frames;          /**< frames handed in */
	uint32_t malformed;       /**< not our 802.15.4 shape, truncated or padded */
	uint32_t unknown_type;    /**< right header, unknown function code */
	uint32_t foreign_pan;     /**< another PAN id */
	uint32_t not_for_us;      /**< addressed to another device */
	uint32_t unexpected;      /**< valid but not what the state waits for */
	uint32_t report_mismatch; /**< REPORT whose exchange id or source is not ours */
	uint32_t exchanges;       /**< beacon: exchanges completed (REPORT sent) */
	uint32_t preempted;       /**< beacon: exchange abandoned for a new POLL */
	uint32_t timeouts;
	uint32_t rx_errors;
	uint32_t tx_failed;
	uint32_t resets; /**< TWR_EV_RESET seen */
	uint32_t syncs;  /**< TDMA sync updates */
	uint32_t sync_lost;
	uint32_t ranges; /**< tag: ranges produced */
};

/** One range, as the tag measured it. */
struct twr_range {
	uint16_t beacon;
	uint16_t xid;
	uint32_t seq;               /**< per-tag range sequence, +1 per range */
	uint64_t host_us;           /**< tag host time when computed */
	double tof_ticks;           /**< DS-TWR time of flight before bias correction */
	int32_t range_mm;           /**< corrected range */
	int32_t raw_range_mm;       /**< before bias correction */
	int32_t bias_correction_mm; /**< added to raw (= -bias) */
	float rx_power_dbm;         /**< of the RESPONSE */
	float fp_power_dbm;
	float clock_offset_ppm; /**< beacon clock relative to tag */
	float nlos;             /**< 0 .. 1 from the rx - fp power gap (APS006 part 2) */
	struct twr_timestamps ts;
};

enum twr_event {
	TWR_EV_START,       /**< radio up: begin */
	TWR_EV_TIMEOUT,     /**< the time returned last passed */
	TWR_EV_TX_DONE,     /**< frame sent; in.ts = TX_STAMP */
	TWR_EV_TX_FAILED,   /**< the requested TX could not start (late, radio error) */
	TWR_EV_RX_FRAME,    /**< frame received; in.frame/len/ts/quality; receiver now off */
	TWR_EV_RX_TIMEOUT,  /**< chip RX timeout; receiver off */
	TWR_EV_RX_ERROR,    /**< chip RX error; receiver reset and off */
	TWR_EV_RADIO_ERROR, /**< the radio failed (SPI): abandon the exchange */
	TWR_EV_RESET,       /**< chip re-initialized after a reset: start over, keep stats */
};

struct twr_input {
	uint64_t now_us;     /**< host monotonic time */
	bool have_now_ticks; /**< now_ticks is a fresh SYS_TIME */
	uint64_t now_ticks;
	uint64_t ts;          /**< TX_DONE: TX_STAMP; RX_FRAME: RX_STAMP [ticks] */
	const uint8_t *frame; /**< RX_FRAME: MAC frame without FCS */
	size_t len;
	float rx_power_dbm;
	float fp_power_dbm;
	float clock_offset_ppm; /**< remote clock relative to ours, carrier integrator */
};

struct twr_output {
	bool trx_off; /**< put the transceiver in idle first */
	bool tx;      /**< transmit frame[0 .. len) */
	uint8_t frame[TWR_FRAME_MAX_LEN];
	size_t len;
	bool delayed; /**< at dx (chip ticks, RMARKER time) */
	uint64_t dx;
	bool wait_resp;            /**< receiver on after the frame */
	uint32_t rx_timeout_us;    /**< with wait_resp; 0 = none */
	bool rx_on;                /**< (no tx) turn the receiver on */
	uint32_t rx_on_timeout_us; /**< 0 = none */
	bool range;                /**< a range was produced: r */
	struct twr_range r;
};

struct twr_sync {
	bool valid;
	uint64_t beacon_ts; /**< sync beacon's clock ... */
	uint64_t tag_ts;    /**< ... at this tag clock */
	double ratio;       /**< beacon ticks per tag tick - 1 */
	uint64_t host_us;
};

enum twr_state {
	TWR_S_OFF,
	/* tag */
	TWR_S_IDLE,
	TWR_S_SYNC_LISTEN,
	TWR_S_POLL_SENT,
	TWR_S_WAIT_RESP,
	TWR_S_FINAL_SENT,
	TWR_S_WAIT_REPORT,
	/* beacon */
	TWR_S_LISTEN,
	TWR_S_RESP_SENT,
	TWR_S_WAIT_FINAL,
	TWR_S_REPORT_SENT,
};

/** Protocol state of one device. Plain struct: embed it, set it up with twr_init(). */
struct twr {
	struct twr_config cfg;
	enum twr_state state;
	uint64_t deadline_us;    /**< next TWR_EV_TIMEOUT, TWR_NO_TIMEOUT = none */
	uint64_t rx_deadline_us; /**< end of the current receive wait (re-arming after junk) */
	bool rx_listening;       /**< tag: receiver left on to overhear sync */
	uint8_t tx_seq;
	uint16_t xid;
	uint16_t peer; /**< tag: current beacon; beacon: current tag */
	uint8_t cur;   /**< tag: index of the current beacon */
	uint8_t rr;    /**< tag: next index, round-robin */
	uint32_t range_seq;
	struct twr_timestamps ts;
	float resp_rx_dbm, resp_fp_dbm, resp_ppm;
	uint64_t last_ticks;    /**< latest chip timestamp seen ... */
	uint64_t last_ticks_us; /**< ... and the host time it was seen */
	uint64_t mn;            /**< TDMA: slots on the 40-bit circle (multiple of slot_count) */
	struct twr_sync sync;
	uint64_t listen_until_us;
	uint64_t start_us;
	struct twr_stats stats;
	struct twr_beacon_stats beacon[TWR_MAX_BEACONS];
};

/**
 * @brief Set up @p t for @p cfg (state OFF until TWR_EV_START).
 * @retval 0 success
 * @retval -EINVAL inconsistent configuration (no beacons for a tag, slot index out of range,
 *         slot shorter than 1 ms or shorter than one exchange, reply time of 0 ...)
 */
__attribute__((warn_unused_result)) int twr_init(struct twr *t, const struct twr_config *cfg);

/**
 * @brief Feed one event; fills @p out (zeroed first) and the next timeout.
 * @param[out] next_timeout_us absolute host time of the next TWR_EV_TIMEOUT, or TWR_NO_TIMEOUT
 * @retval 0 always (kept int for the house error contract; asserts on programmer errors)
 */
__attribute__((warn_unused_result)) int twr_on_event(struct twr *t, enum twr_event ev,
						     const struct twr_input *in,
						     struct twr_output *out,
						     uint64_t *next_timeout_us);

/** @brief True when the next TWR_EV_TIMEOUT should carry a fresh SYS_TIME (TDMA slot timing). */
bool twr_wants_ticks(const struct twr *t);

/** @brief Successful ranges per second to beacon index @p i since its first attempt. */
double twr_beacon_rate(const struct twr *t, unsigned i, uint64_t now_us);

/** @brief Name of a state, for logs. */
const char *twr_state_name(enum twr_state s);

#ifdef __cplusplus
}
#endif
#endif /* TWR_H */
