/* SPDX-License-Identifier: BSD-3-Clause */
/**
 * @file sim_channel.h
 * @brief The radio channel between simulated DW1000s.
 *
 * For every frame a chip sends, every other chip gets an arrival: propagation at c / 1.000293
 * over the distance between the nodes' positions; an excess delay per link made of LOS noise
 * (a unit Ornstein-Uhlenbeck process scaled by los_std_m, so frames of one exchange see nearly
 * the same multipath and a DS-TWR range carries noise of std ~ los_std_m) and, on NLOS links,
 * a positive heavy-tailed bias (lognormal, also correlated in time); free-space path loss at the
 * channel's centre frequency plus extra NLOS attenuation; a first-path power below the total
 * (more so in NLOS); and packet loss as a logistic function of received power around the
 * data rate's sensitivity. Collisions are decided by the receiving chip (two frames
 * overlapping at one receiver).
 *
 * Positions and per-link NLOS may change at any time (sim_channel_set_pos(),
 * sim_channel_set_link()), or be supplied per frame by a world model through the link hook,
 * which sees both nodes and the time and may override the NLOS state, bias and loss of the
 * link (walls, walkers). The channel never reads a clock: only event times.
 */
#ifndef SIM_CHANNEL_H
#define SIM_CHANNEL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "sim_air.h"
#include "sim_sched.h"

#ifdef __cplusplus
extern "C" {
#endif

struct dw1000_model;

struct sim_pos {
	double x, y, z; /**< [m] */
};

struct sim_channel_params {
	bool noise;                /**< false: no random noise at all (LOS excess 0, no jitter) */
	double los_std_m;          /**< LOS excess-delay std per link [m] */
	double coherence_s;        /**< its correlation time */
	double jitter_std_m;       /**< independent per-reception timing jitter [m] */
	double nlos_mean_m;        /**< mean positive bias of an NLOS link [m] */
	double nlos_sigma;         /**< lognormal shape of that bias */
	double nlos_loss_db;       /**< extra attenuation through the obstruction */
	double nlos_fp_db;         /**< first path attenuated this much more than the total */
	double los_fp_db;          /**< LOS: first path below total by this much */
	double antenna_gain_dbi;   /**< each end */
	double per_width_db;       /**< width of the loss-vs-power logistic */
	double sensitivity_dbm[3]; /**< 1 % PER level at 110k, 850k, 6.8M */
	double capture_db;         /**< a frame this much stronger survives an overlap */
};

/** Per-link state and overrides. */
struct sim_link {
	bool nlos;
	double nlos_mean_m; /**< this link's NLOS bias mean */
	double extra_loss_db;
	double z_los; /**< OU state, unit variance */
	double z_nlos;
	int64_t t_last_ps;
	bool started;
	struct sim_rng rng;
};

/** What a world model may say about a link at one instant (any field it leaves alone stays). */
struct sim_link_view {
	bool nlos;
	double nlos_mean_m;
	double extra_loss_db;
};

typedef void (*sim_link_hook)(void *ctx, int a, int b, int64_t t_ps, struct sim_link_view *v);

struct sim_channel_stats {
	uint64_t frames;
	uint64_t arrivals;
	uint64_t lost_snr;   /**< arrivals below the noise draw */
	uint64_t collisions; /**< receptions corrupted by overlap (reported by the chips) */
};

#define SIM_CHANNEL_MAX_NODES 64

struct sim_channel {
	struct sim_sched *sched;
	struct sim_channel_params p;
	struct dw1000_model *node[SIM_CHANNEL_MAX_NODES];
	struct sim_pos pos[SIM_CHANNEL_MAX_NODES];
	int n;
	struct sim_link *links;   /**< n * n, used for a < b */
	struct sim_arrival *ring; /**< arrivals waiting for their preamble-start event */
	size_t ring_cap;
	uint64_t ring_next;
	sim_link_hook hook;
	void *hook_ctx;
	uint64_t seed;
	struct sim_channel_stats stats;
};

void sim_channel_params_default(struct sim_channel_params *p);

__attribute__((warn_unused_result)) int sim_channel_init(struct sim_channel *ch,
							 struct sim_sched *sched,
							 const struct sim_channel_params *p,
							 uint64_t seed);
void sim_channel_free(struct sim_channel *ch);

/** @brief Register a chip at a position; returns its node index or -ENOSPC. */
int sim_channel_add(struct sim_channel *ch, struct dw1000_model *m, struct sim_pos pos);

/**
 * @brief Allocate per-link state once all nodes are added.
 * @retval 0 / -ENOMEM
 */
__attribute__((warn_unused_result)) int sim_channel_finalize(struct sim_channel *ch);

void sim_channel_set_pos(struct sim_channel *ch, int node, struct sim_pos pos);
/** @brief Make link (a, b) NLOS with bias mean @p mean_m and extra loss, or LOS. */
void sim_channel_set_link(struct sim_channel *ch, int a, int b, bool nlos, double mean_m,
			  double extra_loss_db);
struct sim_link *sim_channel_link(struct sim_channel *ch, int a, int b);
double sim_channel_distance(const struct sim_channel *ch, int a, int b);
void sim_channel_set_hook(struct sim_channel *ch, sim_link_hook hook, void *ctx);

/** @brief Called by a chip whose frame begins to leave its antenna. */
void sim_channel_transmit(struct sim_channel *ch, const struct sim_tx *tx);

/** @brief Called by a chip whose reception was destroyed by an overlapping frame. */
void sim_channel_note_collision(struct sim_channel *ch);

#ifdef __cplusplus
}
#endif
#endif /* SIM_CHANNEL_H */
