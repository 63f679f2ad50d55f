/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file node.h
 * @brief One beacon or tag: the DW1000 driver, the TWR core and the relay, joined.
 *
 * The same code is the heart of lodestone-beacon and lodestone-tag on a Pi and of every node in
 * lodestone-sim: only the HAL underneath differs. node_service() never blocks: it drains the
 * chip's events (the IRQ line is level-held), feeds them to the TWR core, carries out what the
 * core asks, runs the periodic health check (a chip found reset is brought up again and the
 * core told so) and returns the next time it wants to run. The caller wakes it on an IRQ edge
 * or at that time (Linux: poll() on the GPIO line request fd; simulation: the scheduler).
 *
 * Errors: an SPI failure never produces a range (the exchange is abandoned and counted); three
 * failures in a row, or a failed health check, take the chip down and bring it up again.
 */
#ifndef NODE_H
#define NODE_H

#include <stdbool.h>
#include <stdint.h>

#include "config.h"
#include "dw1000.h"
#include "lodestone.pb.h"
#include "log.h"
#include "relay.h"
#include "twr.h"

#ifdef __cplusplus
extern "C" {
#endif

struct node_stats {
	uint32_t spi_errors; /**< driver calls that failed with -EIO */
	uint32_t reinits;    /**< successful bring-ups after the first */
	uint32_t reinit_failures;
	uint32_t resets_detected; /**< health checks that found the chip reset */
	uint32_t ranges;          /**< ranges published */
	uint32_t relay_errors;
	uint64_t last_reset_detected_us;
	uint64_t last_reinit_us;
};

/** Optional observer of every range (the simulator's statistics). */
typedef void (*node_range_fn)(void *ctx, const struct twr_range *r,
			      const lodestone_v1_RangeReport *rep);

struct node {
	const struct node_config *cfg;
	struct dw1000_config dwcfg; /**< cfg->dw with short_addr = cfg->id */
	struct dw1000 dev;
	const struct dw1000_hal_ops *ops;
	void *hal_ctx;
	struct twr twr;
	struct relay *relay;
	node_range_fn on_range;
	void *on_range_ctx;
	const struct lg *log;
	uint64_t twr_deadline_us;
	uint64_t health_at_us;
	uint64_t retry_at_us;   /**< after an SPI error: look again then */
	unsigned spi_error_run; /**< consecutive SPI errors */
	bool started;
	struct node_stats stats;
};

/**
 * @brief Bring the chip up and start the protocol. May sleep (chip bring-up, ~7 ms).
 * @param relay may be NULL (beacons)
 * @retval 0 success
 * @retval -EINVAL bad configuration; -EIO, -ENODEV, -ETIMEDOUT from dw1000_init()
 */
__attribute__((warn_unused_result)) int node_start(struct node *n, const struct node_config *cfg,
						   const struct dw1000_hal_ops *ops, void *hal_ctx,
						   struct relay *relay, const struct lg *log);

/**
 * @brief Do everything that is due. Never blocks (except to re-initialize a reset chip).
 * @param[out] next_wake_us host time of the next call if no IRQ comes first
 * @retval 0 (errors are counted and recovered from, see struct node_stats)
 */
__attribute__((warn_unused_result)) int node_service(struct node *n, uint64_t *next_wake_us);

/** @brief Turn the transceiver off (clean shutdown). @retval 0 / -EIO */
__attribute__((warn_unused_result)) int node_stop(struct node *n);

/** @brief Fill a RangeReport from a range (tag id from the configuration). */
void node_range_report(const struct node *n, const struct twr_range *r,
		       lodestone_v1_RangeReport *rep);

#ifdef __cplusplus
}
#endif
#endif /* NODE_H */
