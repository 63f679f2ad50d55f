/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file sim_node.h
 * @brief One beacon or tag of a simulation: its configuration, simulated DW1000, simulated Pi
 *        and the real firmware (firmware/app/node.c) running on them.
 *
 * The scheduler wakes the node (its IRQ line, or the time the firmware asked for); each wake is
 * one service call of the firmware on the host's clock. Shared by every scenario that runs the
 * firmware: `lodestone-sim ranging` (sim_ranging.c) and the world model's radio level
 * (world/radio.cpp).
 */
#ifndef SIM_NODE_H
#define SIM_NODE_H

#include <stdbool.h>
#include <stdint.h>

#include "config.h"
#include "dw1000_model.h"
#include "log.h"
#include "node.h"
#include "sim_hal.h"

#ifdef __cplusplus
extern "C" {
#endif

struct sim_node {
	struct node_config cfg;
	struct dw1000_model chip;
	struct sim_host host;
	struct node fw;
	struct lg log;
	bool started;
	bool failed; /**< node_start() refused: the node stays silent */
	/** For tags: every range the firmware reports (installed at start), may be NULL. */
	node_range_fn on_range;
	void *on_range_ctx;
	/** The relay the firmware hands its RangeReports to (a tag's live output), may be NULL. */
	struct relay *relay;
};

/**
 * @brief Bring up node @p idx of channel @p ch: chip (with @p mp), host, log (firmware logs to
 *        stderr at @p log_level, 0 = silent), first wake at @p boot_ps.
 * @p s->cfg, on_range, on_range_ctx and relay must be set before.
 * @retval 0 / -ENOMEM / -ENOSPC (channel full)
 */
__attribute__((warn_unused_result)) int
sim_node_init(struct sim_node *s, int idx, const struct dw1000_model_params *mp,
	      struct sim_sched *sched, struct sim_channel *ch, const struct sim_host_params *hp,
	      uint64_t host_seed, struct sim_pos pos, int64_t boot_ps);

void sim_node_free(struct sim_node *s);

/** @brief The scheduler's wake callback (obj = struct sim_node). */
void sim_node_wake(void *obj, int64_t t_ps);

#ifdef __cplusplus
}
#endif
#endif /* SIM_NODE_H */
