/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "dw1000_model.h"
#include "dw1000_tune.h"
#include "sim_channel.h"

#define C_VACUUM 299792458.0
#define N_AIR    1.000293
#define PI       3.141592653589793
#define RING_CAP 4096u

void sim_channel_params_default(struct sim_channel_params *p)
{
	memset(p, 0, sizeof(*p));
	p->noise = true;
	p->los_std_m = 0.05;
	p->coherence_s = 0.02;
	p->jitter_std_m = 0.0;
	p->nlos_mean_m = 0.35;
	p->nlos_sigma = 0.7;
	p->nlos_loss_db = 8.0;
	p->nlos_fp_db = 6.0;
	p->los_fp_db = 1.5;
	p->antenna_gain_dbi = 0.0;
	p->per_width_db = 1.0;
	/* Approximate DW1000 figures at 1 % PER: 110 kb/s, 850 kb/s, 6.8 Mb/s [dBm/500 MHz]. */
	p->sensitivity_dbm[0] = -106.0;
	p->sensitivity_dbm[1] = -101.0;
	p->sensitivity_dbm[2] = -93.0;
	p->capture_db = 6.0;
}

int sim_channel_init(struct sim_channel *ch, struct sim_sched *sched,
		     const struct sim_channel_params *p, uint64_t seed)
{
	memset(ch, 0, sizeof(*ch));
	ch->sched = sched;
	ch->p = *p;
	ch->seed = seed;
	ch->ring_cap = RING_CAP;
	ch->ring = calloc(ch->ring_cap, sizeof(*ch->ring));
	return ch->ring == NULL ? -ENOMEM : 0;
}

void sim_channel_free(struct sim_channel *ch)
{
	free(ch->links);
	free(ch->ring);
	ch->links = NULL;
	ch->ring = NULL;
}

int sim_channel_add(struct sim_channel *ch, struct dw1000_model *m, struct sim_pos pos)
{
	if (ch->n >= SIM_CHANNEL_MAX_NODES || ch->links != NULL) {
		return -ENOSPC;
	}
	ch->node[ch->n] = m;
	ch->pos[ch->n] = pos;
	return ch->n++;
}

int sim_channel_finalize(struct sim_channel *ch)
{
	ch->links = calloc((size_t)ch->n * (size_t)ch->n, sizeof(*ch->links));
	if (ch->links == NULL) {
		return -ENOMEM;
	}
	for (int a = 0; a < ch->n; a++) {
		for (int b = a + 1; b < ch->n; b++) {
			struct sim_link *l = &ch->links[a * ch->n + b];

			sim_rng_seed(&l->rng,
				     sim_seed_mix(ch->seed, (uint64_t)a * 1000u + (uint64_t)b));
			l->nlos_mean_m = ch->p.nlos_mean_m;
			l->extra_loss_db = ch->p.nlos_loss_db;
		}
	}
	return 0;
}

struct sim_link *sim_channel_link(struct sim_channel *ch, int a, int b)
{
	if (a > b) {
		int t = a;

		a = b;
		b = t;
	}
	return &ch->links[a * ch->n + b];
}

void sim_channel_set_pos(struct sim_channel *ch, int node, struct sim_pos pos)
{
	ch->pos[node] = pos;
}

void sim_channel_set_link(struct sim_channel *ch, int a, int b, bool nlos, double mean_m,
			  double extra_loss_db)
{
	struct sim_link *l = sim_channel_link(ch, a, b);

	l->nlos = nlos;
	l->nlos_mean_m = mean_m;
	l->extra_loss_db = extra_loss_db;
}

void sim_channel_set_hook(struct sim_channel *ch, sim_link_hook hook, void *ctx)
{
	ch->hook = hook;
	ch->hook_ctx = ctx;
}

double sim_channel_distance(const struct sim_channel *ch, int a, int b)
{
	double dx = ch->pos[a].x - ch->pos[b].x;
	double dy = ch->pos[a].y - ch->pos[b].y;
	double dz = ch->pos[a].z - ch->pos[b].z;

	return sqrt(dx * dx + dy * dy + dz * dz);
}

void sim_channel_note_collision(struct sim_channel *ch)
{
	ch->stats.collisions++;
}

/* Advance a unit Ornstein-Uhlenbeck process by dt with correlation time tau. */
static double ou_step(double z, double dt_s, double tau_s, struct sim_rng *r)
{
	double rho = tau_s > 0.0 ? exp(-dt_s / tau_s) : 0.0;

	return z * rho + sqrt(1.0 - rho * rho) * sim_rng_normal(r);
}

/* Excess path length of link l at time t [m]: LOS noise + (NLOS) positive heavy-tailed bias. */
static double link_excess_m(struct sim_channel *ch, struct sim_link *l,
			    const struct sim_link_view *v, int64_t t_ps)
{
	if (!ch->p.noise) {
		/* Noise off: an NLOS link keeps its mean bias, nothing random. */
		return v->nlos ? v->nlos_mean_m : 0.0;
	}
	if (!l->started) {
		l->z_los = sim_rng_normal(&l->rng);
		l->z_nlos = sim_rng_normal(&l->rng);
		l->started = true;
	} else if (t_ps > l->t_last_ps) {
		double dt = (double)(t_ps - l->t_last_ps) * 1e-12;

		l->z_los = ou_step(l->z_los, dt, ch->p.coherence_s, &l->rng);
		l->z_nlos = ou_step(l->z_nlos, dt, ch->p.coherence_s, &l->rng);
	}
	l->t_last_ps = t_ps;
	double e = ch->p.los_std_m * l->z_los;

	if (v->nlos) {
		/* Lognormal with mean nlos_mean_m: exp(s z - s^2 / 2). */
		double s = ch->p.nlos_sigma;

		e += v->nlos_mean_m * exp(s * l->z_nlos - s * s / 2.0);
	}
	return e;
}

static int rate_index(uint16_t kbps)
{
	return kbps == 110 ? 0 : (kbps == 850 ? 1 : 2);
}

static void arrival_event(void *obj, uint64_t arg, int64_t t_ps)
{
	struct sim_channel *ch = obj;
	struct sim_arrival *a = &ch->ring[arg % ch->ring_cap];

	(void)t_ps;
	dw1000_model_arrival(ch->node[a->rx_node], a);
}

void sim_channel_transmit(struct sim_channel *ch, const struct sim_tx *tx)
{
	const double fc = dw1000_channel_hz(tx->channel);
	const double lambda = C_VACUUM / N_AIR / fc;

	ch->stats.frames++;
	for (int rx = 0; rx < ch->n; rx++) {
		if (rx == tx->tx_node) {
			continue;
		}
		struct sim_link *l = sim_channel_link(ch, tx->tx_node, rx);
		struct sim_link_view v = {l->nlos, l->nlos_mean_m, l->extra_loss_db};

		if (ch->hook != NULL) {
			ch->hook(ch->hook_ctx, tx->tx_node, rx, tx->t_rmarker_ps, &v);
		}
		double d = sim_channel_distance(ch, tx->tx_node, rx);
		double excess = link_excess_m(ch, l, &v, tx->t_rmarker_ps);

		if (ch->p.noise && ch->p.jitter_std_m > 0.0) {
			excess += ch->p.jitter_std_m * sim_rng_normal(&l->rng);
		}
		double path = d + excess;

		if (path < 0.0) {
			path = 0.0;
		}
		const int64_t delay_ps = (int64_t)llround(path * N_AIR / C_VACUUM * 1e12);
		/* Friis free-space loss at the centre frequency (clamped below 10 cm). */
		double dd = d < 0.1 ? 0.1 : d;
		double fspl = 20.0 * log10(4.0 * PI * dd / lambda);
		double rx_dbm = tx->tx_dbm + 2.0 * ch->p.antenna_gain_dbi - fspl -
				(v.nlos ? v.extra_loss_db : 0.0);
		double fp_dbm =
			rx_dbm - (v.nlos ? ch->p.los_fp_db + ch->p.nlos_fp_db : ch->p.los_fp_db);

		if (ch->p.noise) {
			rx_dbm += 0.5 * sim_rng_normal(&l->rng);
			fp_dbm += 0.5 * sim_rng_normal(&l->rng);
		}
		/* Packet loss: logistic around the level where PER is 50 %, which lies
		 * per_width * ln(99) below the 1 % sensitivity. */
		double s1 = ch->p.sensitivity_dbm[rate_index(tx->rate_kbps)];
		double w = ch->p.per_width_db > 0.0 ? ch->p.per_width_db : 1.0;
		double s50 = s1 - w * log(99.0);
		double per = 1.0 / (1.0 + exp((rx_dbm - s50) / w));
		bool ok = sim_rng_uniform(&l->rng) >= per;

		ch->stats.arrivals++;
		if (!ok) {
			ch->stats.lost_snr++;
		}
		uint64_t k = ch->ring_next++;
		struct sim_arrival *a = &ch->ring[k % ch->ring_cap];

		a->tx = *tx;
		a->rx_node = rx;
		a->t_start_ps = tx->t_start_ps + delay_ps;
		a->t_rmarker_ps = tx->t_rmarker_ps + delay_ps;
		a->t_end_ps = tx->t_end_ps + delay_ps;
		a->rx_dbm = rx_dbm;
		a->fp_dbm = fp_dbm;
		a->excess_m = excess;
		a->detectable = ok;
		if (sim_sched_at(ch->sched, a->t_start_ps, arrival_event, ch, k) != 0) {
			abort();
		}
	}
}
