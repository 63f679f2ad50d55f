/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file sim_air.h
 * @brief What travels between a simulated chip and the radio channel.
 *
 * A transmitting chip describes its frame (struct sim_tx) to the channel; the channel hands
 * every other chip a struct sim_arrival: the same frame as that receiver sees it, with the
 * propagation delay, excess delay (multipath / NLOS), received and first-path power, and
 * whether it rises above the noise.
 */
#ifndef SIM_AIR_H
#define SIM_AIR_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_FRAME_MAX 127u

struct sim_tx {
	uint64_t frame_id;
	int tx_node;
	uint8_t bytes[SIM_FRAME_MAX]; /**< including the FCS */
	uint16_t len;
	/* PHY settings from the transmitter's registers */
	uint8_t channel;
	uint8_t prf_mhz;
	uint8_t pcode;
	uint16_t preamble_len;
	uint16_t rate_kbps;
	bool ranging_bit;
	bool tuned; /**< TX tuning registers right for the channel (else hardly any power) */
	/* times at the transmitting antenna [ps] */
	int64_t t_start_ps;   /**< preamble begins */
	int64_t t_rmarker_ps; /**< RMARKER (start of PHR) */
	int64_t t_end_ps;     /**< last bit */
	double tx_dbm;        /**< total transmitted power */
	double ppm;           /**< transmitter clock offset at t_rmarker_ps */
};

struct sim_arrival {
	struct sim_tx tx;
	int rx_node;
	/* times at the receiving antenna [ps] */
	int64_t t_start_ps;
	int64_t t_rmarker_ps;
	int64_t t_end_ps;
	double rx_dbm;   /**< total received power */
	double fp_dbm;   /**< first-path power */
	double excess_m; /**< excess path (LOS noise + NLOS bias) included in the times */
	bool detectable; /**< survives the SNR draw (packet loss vs SNR) */
};

#ifdef __cplusplus
}
#endif
#endif /* SIM_AIR_H */
