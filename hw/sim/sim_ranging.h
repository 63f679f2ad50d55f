/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file sim_ranging.h
 * @brief The ranging scenario behind `lodestone-sim ranging`: N beacons, M tags, real firmware
 *        (firmware/app/node.c over the DW1000 driver) on simulated chips and hosts.
 *
 * Layout: tag 0 at the origin 1 m above the floor, the other tags within 0.5 m of it; beacon i
 * at distance dmin + (dmax - dmin) i / (N - 1) from tag 0, same height, at a random bearing.
 * Crystals: with ppm_random false (the default) tags run at +ppm and beacons at -ppm, the
 * worst case the tolerance allows (relative offset 2 ppm); true draws each uniformly in
 * [-ppm, ppm]. Every crystal also drifts by up to 0.2 ppm over a minute. With more than one
 * tag and tdma set, tag k gets slot k of M.
 *
 * The statistics compare every RangeReport with the true distance of its link; the same
 * exchange's timestamps are also computed single-sided (Ra - Db) / 2 without clock correction,
 * with the same bias correction, for sstwr_bias_m.
 */
#ifndef SIM_RANGING_H
#define SIM_RANGING_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "dw1000_tune.h"
#include "relay.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SIM_MAX_BEACONS 16
#define SIM_MAX_TAGS    16

struct sim_ranging_opts {
	unsigned beacons;
	unsigned tags;
	double dmin_m, dmax_m;
	double ppm;
	bool ppm_random;
	double seconds; /**< virtual time */
	uint64_t seed;
	bool noise;
	double nlos_fraction; /**< of tag-beacon links */
	double los_std_m;
	struct dw1000_radio radio;
	uint32_t reply_us;
	uint32_t gap_us; /**< tags: pause between exchanges (twr.gap_us) */
	bool tdma;       /**< slots when tags > 1 */
	uint32_t slot_us;
	/* faults; node indices: beacons 0 .. N-1, tags N .. N+M-1; -1 = none */
	int fail_spi_node;
	double fail_spi_t;       /**< from this virtual time [s] ... */
	uint32_t fail_spi_count; /**< ... this many transfers fail */
	int brownout_node;
	double brownout_t;
	int late_node;
	double late_t;
	uint32_t late_count;
	double rx_error_rate_hz; /**< spurious RX errors on every chip */
	double rx_error_prob;    /**< per good reception, every chip */
	bool progress;           /**< progress lines on stderr for long runs */
	/* live output (lodestone-sim --relay): tag 0 publishes through this relay, and pace()
	 * is called every chunk_us of virtual time (it may sleep to keep the run in real time
	 * and service the relay's sockets) */
	struct relay *tag_relay;
	void (*pace)(void *ctx, double virtual_s);
	void *pace_ctx;
	uint32_t chunk_us; /**< 0: 100 ms */
	int log_level;     /**< firmware logs to stderr (default warn) */
};

struct sim_ranging_tag {
	unsigned id;
	uint64_t ranges;
	uint64_t attempts;
	double ranges_per_s;
};

struct sim_ranging_fault {
	bool applied;
	double at_s;
	uint32_t spi_errors_seen; /**< node's driver-level SPI errors */
	uint32_t resets_detected;
	uint32_t reinits;
	double detect_s; /**< brownout -> detected [virtual s], -1 if never */
	double reinit_s; /**< brownout -> re-initialized */
	double resume_s; /**< brownout -> first range to/from that node again */
	uint64_t ranges_after;
};

struct sim_ranging_result {
	uint64_t ranges;
	double ranges_per_s_per_tag;
	double bias_m, std_m, p95_abs_m, max_abs_m;
	double success_rate;
	uint64_t collisions;
	double sstwr_bias_m;
	double model_std_m;
	uint64_t bad_ranges; /**< |error| > 1 m + 5 NLOS means: would be a wrong range */
	double airtime_us;   /**< POLL + RESPONSE + FINAL + REPORT on air */
	double airtime_limit_ranges_per_s;
	double poll_to_final_us; /**< mean POLL RMARKER to FINAL RMARKER, measured */
	uint64_t rx_errors_injected, rx_errors, rx_timeouts, tx_late, lost_snr, spi_errors;
	uint64_t model_violations;
	uint64_t report_mismatch, foreign_pan, malformed;
	unsigned n_tags;
	struct sim_ranging_tag tag[SIM_MAX_TAGS];
	struct sim_ranging_fault brownout, spi, late;
	double virtual_s;
	double wall_s;
	uint64_t events;
};

void sim_ranging_opts_default(struct sim_ranging_opts *o);

/**
 * @brief Run the scenario.
 * @retval 0 / -EINVAL (bad options) / -ENOMEM / negative errno of a node that failed to start
 */
__attribute__((warn_unused_result)) int sim_ranging_run(const struct sim_ranging_opts *o,
							struct sim_ranging_result *r);

/** @brief Write the result and the options as one JSON object. */
int sim_ranging_json(const struct sim_ranging_opts *o, const struct sim_ranging_result *r, FILE *f);

#ifdef __cplusplus
}
#endif
#endif /* SIM_RANGING_H */
