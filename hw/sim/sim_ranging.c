/* SPDX-License-Identifier: BSD-3-Clause */
#define _POSIX_C_SOURCE 200809L /* clock_gettime */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "config.h"
#include "dw1000_model.h"
#include "node.h"
#include "sim_channel.h"
#include "sim_hal.h"
#include "sim_node.h"
#include "sim_ranging.h"
#include "twr_time.h"

#define MAX_NODES (SIM_MAX_BEACONS + SIM_MAX_TAGS)
#define TAG_ID0   0x100u
#define TWO_PI    6.283185307179586

struct world;

/* A node of this scenario: the shared firmware host plus where it sits in the world. */
struct rnode {
	struct sim_node n;
	struct world *w;
	int idx;
};

struct world {
	const struct sim_ranging_opts *o;
	struct sim_sched sched;
	struct sim_channel ch;
	struct rnode nodes[MAX_NODES];
	int n;
	struct sim_ranging_result *r;
	/* statistics */
	double *err;
	size_t n_err, cap_err;
	double sum_ss;
	double sum_poll_to_final_us;
	int64_t brownout_ps;
};

void sim_ranging_opts_default(struct sim_ranging_opts *o)
{
	memset(o, 0, sizeof(*o));
	o->beacons = 5;
	o->tags = 1;
	o->dmin_m = 1.0;
	o->dmax_m = 30.0;
	o->ppm = 20.0;
	o->seconds = 10.0;
	o->seed = 1;
	o->noise = true;
	o->nlos_fraction = 0.0;
	o->los_std_m = 0.05;
	dw1000_radio_default(&o->radio);
	o->reply_us = 0; /* derived from the radio settings */
	o->tdma = true;
	o->slot_us = 40000;
	o->fail_spi_node = -1;
	o->brownout_node = -1;
	o->late_node = -1;
	o->late_count = 1;
	o->fail_spi_count = 1;
	o->log_level = 4; /* warn */
}

static double wall_now(void)
{
	struct timespec ts;

	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static void on_range(void *ctx, const struct twr_range *rg, const lodestone_v1_RangeReport *rep)
{
	struct rnode *tag = ctx;
	struct world *w = tag->w;
	int b = (int)rg->beacon - 1;
	double truth = sim_channel_distance(&w->ch, tag->idx, b);
	double e = (double)rep->range_mm / 1000.0 - truth;
	double ss;

	(void)rep;
	if (w->n_err == w->cap_err) {
		size_t cap = w->cap_err ? 2 * w->cap_err : 4096;
		double *p = realloc(w->err, cap * sizeof(*p));

		if (p == NULL) {
			return;
		}
		w->err = p;
		w->cap_err = cap;
	}
	w->err[w->n_err++] = e;
	if (twr_ss_tof(&rg->ts, &ss) == 0) {
		w->sum_ss += ss * TWR_TICK_M + (double)rg->bias_correction_mm / 1000.0 - truth;
	}
	w->sum_poll_to_final_us += (double)twr_ts_diff(rg->ts.final_tx, rg->ts.poll_tx) / 63897.6;
	if (w->brownout_ps > 0) {
		int64_t t = tag->n.host.t_ps;
		struct sim_ranging_fault *f = &w->r->brownout;
		int bn = w->o->brownout_node;

		if (t > w->brownout_ps && (bn == b || bn == tag->idx)) {
			if (f->ranges_after++ == 0) {
				f->resume_s = (double)(t - w->brownout_ps) * 1e-12;
			}
		}
	}
}

/* ---------------------------------------------------------------------------------------- */
/* Faults                                                                                    */

static void fault_event(void *obj, uint64_t arg, int64_t t_ps)
{
	struct world *w = obj;
	const struct sim_ranging_opts *o = w->o;

	switch (arg) {
	case 0: {
		struct sim_node *s = &w->nodes[o->brownout_node].n;

		dw1000_model_brownout(&s->chip, t_ps);
		w->brownout_ps = t_ps;
		w->r->brownout.applied = true;
		break;
	}
	case 1: {
		struct sim_node *s = &w->nodes[o->fail_spi_node].n;

		s->host.fail_from = s->host.spi_calls + 1;
		s->host.fail_count = o->fail_spi_count;
		w->r->spi.applied = true;
		break;
	}
	case 2: {
		struct sim_node *s = &w->nodes[o->late_node].n;

		s->chip.fault.late_tx = o->late_count;
		w->r->late.applied = true;
		break;
	}
	default:
		break;
	}
}

/* ---------------------------------------------------------------------------------------- */
/* Set-up                                                                                    */

static int check_opts(const struct sim_ranging_opts *o)
{
	const int n = (int)(o->beacons + o->tags);

	if (o->beacons < 1 || o->beacons > SIM_MAX_BEACONS || o->tags < 1 ||
	    o->tags > SIM_MAX_TAGS || !(o->dmin_m > 0.0) || o->dmax_m < o->dmin_m ||
	    !(o->seconds > 0.0) || o->ppm < 0.0 || o->ppm > 100.0 || o->nlos_fraction < 0.0 ||
	    o->nlos_fraction > 1.0 || dw1000_radio_check(&o->radio, NULL) != 0) {
		return -EINVAL;
	}
	if (o->fail_spi_node >= n || o->brownout_node >= n || o->late_node >= n) {
		return -EINVAL;
	}
	return 0;
}

static void node_config_for(const struct sim_ranging_opts *o, int i, struct node_config *c)
{
	const bool tag = i >= (int)o->beacons;

	node_config_default(c, tag ? NODE_TAG : NODE_BEACON);
	c->dw.radio = o->radio;
	c->reply_us = o->reply_us;
	c->health_ms = 250;
	c->log_level = o->log_level;
	if (!tag) {
		c->id = (uint16_t)(i + 1);
		snprintf(c->name, sizeof(c->name), "beacon-%u", c->id);
		return;
	}
	unsigned k = (unsigned)i - o->beacons;

	c->id = (uint16_t)(TAG_ID0 + k);
	snprintf(c->name, sizeof(c->name), "tag-%u", k);
	for (unsigned b = 0; b < o->beacons; b++) {
		c->beacons[b] = (uint16_t)(b + 1);
	}
	c->n_beacons = (uint8_t)o->beacons;
	c->gap_us = o->gap_us;
	if (o->tags > 1 && o->tdma) {
		c->slot_count = (uint8_t)o->tags;
		c->slot_index = (uint8_t)k;
		c->slot_us = o->slot_us;
		c->sync_beacon = 1;
	}
}

static int world_build(struct world *w, const struct sim_ranging_opts *o)
{
	struct sim_channel_params cp;
	struct sim_host_params hp;
	struct sim_rng rng;
	int ret;

	sim_rng_seed(&rng, sim_seed_mix(o->seed, 0));
	if ((ret = sim_sched_init(&w->sched)) != 0) {
		return ret;
	}
	sim_channel_params_default(&cp);
	cp.noise = o->noise;
	cp.los_std_m = o->los_std_m;
	if ((ret = sim_channel_init(&w->ch, &w->sched, &cp, sim_seed_mix(o->seed, 1))) != 0) {
		return ret;
	}
	sim_host_params_default(&hp);
	w->n = (int)(o->beacons + o->tags);
	for (int i = 0; i < w->n; i++) {
		struct rnode *rn = &w->nodes[i];
		struct sim_node *s = &rn->n;
		struct dw1000_model_params mp;
		const bool tag = i >= (int)o->beacons;
		struct sim_pos pos = {0.0, 0.0, 1.0};

		rn->w = w;
		rn->idx = i;
		node_config_for(o, i, &s->cfg);
		if (tag) {
			s->on_range = on_range;
			s->on_range_ctx = rn;
		}
		/* Tag 0 publishes live when asked to (lodestone-sim --relay). */
		s->relay = i == (int)o->beacons ? o->tag_relay : NULL;
		dw1000_model_params_default(&mp);
		mp.seed = sim_seed_mix(o->seed, 100 + (uint64_t)i);
		if (o->ppm_random) {
			mp.ppm = o->ppm * (2.0 * sim_rng_uniform(&rng) - 1.0);
		} else {
			mp.ppm = tag ? o->ppm : -o->ppm;
		}
		mp.drift_ppm = 0.2;
		mp.drift_period_s = 45.0 + 30.0 * sim_rng_uniform(&rng);
		mp.drift_phase = TWO_PI * sim_rng_uniform(&rng);
		mp.car_noise_ppm = o->noise ? 0.02 : 0.0;
		if (!tag) {
			double d = o->beacons > 1 ? o->dmin_m + (o->dmax_m - o->dmin_m) * i /
									(double)(o->beacons - 1)
						  : o->dmin_m;
			double th = TWO_PI * sim_rng_uniform(&rng);

			pos.x = d * cos(th);
			pos.y = d * sin(th);
		} else if (i > (int)o->beacons) {
			double th = TWO_PI * sim_rng_uniform(&rng),
			       rr = 0.5 * sim_rng_uniform(&rng);

			pos.x = rr * cos(th);
			pos.y = rr * sin(th);
		}
		/* Boot: beacons in the first 20 ms, tags 30-80 ms. */
		double boot_ms =
			tag ? 30.0 + 50.0 * sim_rng_uniform(&rng) : 20.0 * sim_rng_uniform(&rng);

		ret = sim_node_init(s, i, &mp, &w->sched, &w->ch, &hp,
				    sim_seed_mix(o->seed, 200 + (uint64_t)i), pos,
				    (int64_t)(boot_ms * 1e9));
		if (ret != 0) {
			return ret;
		}
		s->chip.fault.rx_error_rate_hz = o->rx_error_rate_hz;
		s->chip.fault.rx_error_prob = o->rx_error_prob;
	}
	if ((ret = sim_channel_finalize(&w->ch)) != 0) {
		return ret;
	}
	/* NLOS: that fraction of the tag-beacon links, drawn per link. */
	for (int t = (int)o->beacons; t < w->n; t++) {
		for (int b = 0; b < (int)o->beacons; b++) {
			if (sim_rng_uniform(&rng) < o->nlos_fraction) {
				sim_channel_set_link(&w->ch, t, b, true, cp.nlos_mean_m,
						     cp.nlos_loss_db);
			}
		}
	}
	if (o->brownout_node >= 0) {
		ret = sim_sched_at(&w->sched, (int64_t)(o->brownout_t * 1e12), fault_event, w, 0);
	}
	if (ret == 0 && o->fail_spi_node >= 0) {
		ret = sim_sched_at(&w->sched, (int64_t)(o->fail_spi_t * 1e12), fault_event, w, 1);
	}
	if (ret == 0 && o->late_node >= 0) {
		ret = sim_sched_at(&w->sched, (int64_t)(o->late_t * 1e12), fault_event, w, 2);
	}
	return ret;
}

static void world_free(struct world *w)
{
	for (int i = 0; i < w->n; i++) {
		sim_node_free(&w->nodes[i].n);
	}
	sim_channel_free(&w->ch);
	sim_sched_free(&w->sched);
	free(w->err);
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;

	return (x > y) - (x < y);
}

static void summarize(struct world *w, struct sim_ranging_result *r)
{
	const struct sim_ranging_opts *o = w->o;
	double sum = 0.0, sum2 = 0.0;
	uint64_t attempts = 0, successes = 0;
	double rate_sum = 0.0;
	struct dw1000_frame_timing ft;
	const size_t lens[4] = {14, 19, 14, 29};

	r->ranges = w->n_err;
	for (size_t i = 0; i < w->n_err; i++) {
		sum += w->err[i];
	}
	r->bias_m = w->n_err ? sum / (double)w->n_err : 0.0;
	for (size_t i = 0; i < w->n_err; i++) {
		double d = w->err[i] - r->bias_m;

		sum2 += d * d;
		w->err[i] = fabs(w->err[i]);
	}
	r->std_m = w->n_err > 1 ? sqrt(sum2 / (double)(w->n_err - 1)) : 0.0;
	if (w->n_err > 0) {
		qsort(w->err, w->n_err, sizeof(double), cmp_double);
		r->p95_abs_m = w->err[(size_t)floor(0.95 * (double)(w->n_err - 1))];
		r->max_abs_m = w->err[w->n_err - 1];
		for (size_t i = 0; i < w->n_err; i++) {
			if (w->err[i] >
			    1.0 + 5.0 * w->ch.p.nlos_mean_m * (o->nlos_fraction > 0.0)) {
				r->bad_ranges++;
			}
		}
	}
	r->sstwr_bias_m = w->n_err ? w->sum_ss / (double)w->n_err : 0.0;
	r->poll_to_final_us = w->n_err ? w->sum_poll_to_final_us / (double)w->n_err : 0.0;
	r->model_std_m = o->noise ? o->los_std_m : 0.0;
	r->collisions = w->ch.stats.collisions;
	r->lost_snr = w->ch.stats.lost_snr;
	r->n_tags = o->tags;
	for (int i = 0; i < w->n; i++) {
		const struct sim_node *s = &w->nodes[i].n;

		r->rx_errors_injected += s->chip.stats.rx_injected;
		r->rx_errors += s->fw.dev.stats.rx_errors;
		r->rx_timeouts += s->fw.dev.stats.rx_timeouts;
		r->tx_late += s->fw.dev.stats.tx_late;
		r->spi_errors += s->fw.stats.spi_errors;
		r->model_violations += s->chip.stats.violations;
		r->report_mismatch += s->fw.twr.stats.report_mismatch;
		r->foreign_pan += s->fw.twr.stats.foreign_pan;
		r->malformed += s->fw.twr.stats.malformed;
		if (i < (int)o->beacons) {
			continue;
		}
		struct sim_ranging_tag *tg = &r->tag[i - (int)o->beacons];
		uint64_t first = UINT64_MAX;

		tg->id = s->cfg.id;
		for (unsigned b = 0; b < s->fw.twr.cfg.n_beacons; b++) {
			tg->attempts += s->fw.twr.beacon[b].attempts;
			tg->ranges += s->fw.twr.beacon[b].successes;
			if (s->fw.twr.beacon[b].attempts && s->fw.twr.beacon[b].first_us < first) {
				first = s->fw.twr.beacon[b].first_us;
			}
		}
		double span_s = first == UINT64_MAX ? 0.0 : o->seconds - (double)first * 1e-6;

		tg->ranges_per_s = span_s > 0.0 ? (double)tg->ranges / span_s : 0.0;
		rate_sum += tg->ranges_per_s;
		attempts += tg->attempts;
		successes += tg->ranges;
	}
	r->ranges_per_s_per_tag = rate_sum / (double)o->tags;
	r->success_rate = attempts ? (double)successes / (double)attempts : 0.0;
	r->airtime_us = 0.0;
	for (int i = 0; i < 4; i++) {
		dw1000_frame_timing(&o->radio, lens[i], &ft);
		r->airtime_us += (double)ft.total_ps / 1e6;
	}
	r->airtime_limit_ranges_per_s = 1e6 / r->airtime_us;
	if (o->brownout_node >= 0 && r->brownout.applied) {
		const struct sim_node *s = &w->nodes[o->brownout_node].n;
		struct sim_ranging_fault *f = &r->brownout;

		f->at_s = o->brownout_t;
		f->resets_detected = s->fw.stats.resets_detected;
		f->reinits = s->fw.stats.reinits;
		f->detect_s =
			s->fw.stats.resets_detected
				? (double)s->fw.stats.last_reset_detected_us * 1e-6 - o->brownout_t
				: -1.0;
		f->reinit_s = s->fw.stats.reinits
				      ? (double)s->fw.stats.last_reinit_us * 1e-6 - o->brownout_t
				      : -1.0;
		if (f->ranges_after == 0) {
			f->resume_s = -1.0;
		}
	}
	if (o->fail_spi_node >= 0 && r->spi.applied) {
		r->spi.at_s = o->fail_spi_t;
		r->spi.spi_errors_seen = w->nodes[o->fail_spi_node].n.fw.stats.spi_errors;
		r->spi.reinits = w->nodes[o->fail_spi_node].n.fw.stats.reinits;
	}
	if (o->late_node >= 0 && r->late.applied) {
		r->late.at_s = o->late_t;
		r->late.spi_errors_seen = w->nodes[o->late_node].n.fw.dev.stats.tx_late;
	}
}

int sim_ranging_run(const struct sim_ranging_opts *o, struct sim_ranging_result *r)
{
	struct world *w;
	int ret;
	const double t0 = wall_now();
	double last_progress = t0;

	memset(r, 0, sizeof(*r));
	if ((ret = check_opts(o)) != 0) {
		return ret;
	}
	w = calloc(1, sizeof(*w));
	if (w == NULL) {
		return -ENOMEM;
	}
	w->o = o;
	w->r = r;
	if ((ret = world_build(w, o)) != 0) {
		goto out;
	}
	const int64_t end_ps = (int64_t)(o->seconds * 1e12);

	for (int64_t t = 0; t < end_ps;) {
		t += (int64_t)(o->chunk_us ? o->chunk_us : 100000u) * SIM_PS_PER_US;
		if (t > end_ps) {
			t = end_ps;
		}
		sim_sched_run_until(&w->sched, t);
		if (o->pace != NULL) {
			o->pace(o->pace_ctx, (double)t * 1e-12);
		}
		double now = wall_now();

		if (o->progress && now - last_progress >= 1.0) {
			last_progress = now;
			fprintf(stderr,
				"lodestone-sim: %.1f / %.1f s virtual, %zu ranges, %.1fx real "
				"time\n",
				(double)t * 1e-12, o->seconds, w->n_err,
				(double)t * 1e-12 / (now - t0));
		}
	}
	for (int i = 0; i < w->n; i++) {
		if (w->nodes[i].n.failed) {
			ret = -EIO;
		}
	}
	summarize(w, r);
	r->virtual_s = o->seconds;
	r->events = w->sched.executed;
	r->wall_s = wall_now() - t0;
out:
	world_free(w);
	free(w);
	return ret;
}

static void json_fault(FILE *f, const char *name, const struct sim_ranging_fault *x, bool last)
{
	fprintf(f,
		"  \"%s\": {\"applied\": %s, \"at_s\": %.6f, \"spi_errors\": %u, "
		"\"resets_detected\": %u, \"reinits\": %u, \"detect_s\": %.6f, \"reinit_s\": %.6f, "
		"\"resume_s\": %.6f, \"ranges_after\": %llu}%s\n",
		name, x->applied ? "true" : "false", x->at_s, x->spi_errors_seen,
		x->resets_detected, x->reinits, x->detect_s, x->reinit_s, x->resume_s,
		(unsigned long long)x->ranges_after, last ? "" : ",");
}

int sim_ranging_json(const struct sim_ranging_opts *o, const struct sim_ranging_result *r, FILE *f)
{
	fprintf(f, "{\n");
	fprintf(f, "  \"ranges\": %llu,\n", (unsigned long long)r->ranges);
	fprintf(f, "  \"ranges_per_s_per_tag\": %.3f,\n", r->ranges_per_s_per_tag);
	fprintf(f, "  \"bias_m\": %.6f,\n", r->bias_m);
	fprintf(f, "  \"std_m\": %.6f,\n", r->std_m);
	fprintf(f, "  \"p95_abs_m\": %.6f,\n", r->p95_abs_m);
	fprintf(f, "  \"max_abs_m\": %.6f,\n", r->max_abs_m);
	fprintf(f, "  \"success_rate\": %.6f,\n", r->success_rate);
	fprintf(f, "  \"collisions\": %llu,\n", (unsigned long long)r->collisions);
	fprintf(f, "  \"sstwr_bias_m\": %.6f,\n", r->sstwr_bias_m);
	fprintf(f, "  \"model_std_m\": %.6f,\n", r->model_std_m);
	fprintf(f, "  \"bad_ranges\": %llu,\n", (unsigned long long)r->bad_ranges);
	fprintf(f, "  \"airtime_us\": %.3f,\n", r->airtime_us);
	fprintf(f, "  \"airtime_limit_ranges_per_s\": %.3f,\n", r->airtime_limit_ranges_per_s);
	fprintf(f, "  \"poll_to_final_us\": %.3f,\n", r->poll_to_final_us);
	fprintf(f, "  \"lost_snr\": %llu,\n", (unsigned long long)r->lost_snr);
	fprintf(f, "  \"rx_errors\": %llu,\n", (unsigned long long)r->rx_errors);
	fprintf(f, "  \"rx_errors_injected\": %llu,\n", (unsigned long long)r->rx_errors_injected);
	fprintf(f, "  \"rx_timeouts\": %llu,\n", (unsigned long long)r->rx_timeouts);
	fprintf(f, "  \"tx_late\": %llu,\n", (unsigned long long)r->tx_late);
	fprintf(f, "  \"spi_errors\": %llu,\n", (unsigned long long)r->spi_errors);
	fprintf(f, "  \"report_mismatch\": %llu,\n", (unsigned long long)r->report_mismatch);
	fprintf(f, "  \"foreign_pan\": %llu,\n", (unsigned long long)r->foreign_pan);
	fprintf(f, "  \"malformed\": %llu,\n", (unsigned long long)r->malformed);
	fprintf(f, "  \"model_violations\": %llu,\n", (unsigned long long)r->model_violations);
	fprintf(f, "  \"per_tag\": [");
	for (unsigned i = 0; i < r->n_tags; i++) {
		fprintf(f,
			"%s{\"id\": %u, \"ranges\": %llu, \"attempts\": %llu, \"ranges_per_s\": "
			"%.3f}",
			i ? ", " : "", r->tag[i].id, (unsigned long long)r->tag[i].ranges,
			(unsigned long long)r->tag[i].attempts, r->tag[i].ranges_per_s);
	}
	fprintf(f, "],\n");
	json_fault(f, "brownout", &r->brownout, false);
	json_fault(f, "spi_fault", &r->spi, false);
	json_fault(f, "late_tx", &r->late, false);
	fprintf(f,
		"  \"config\": {\"beacons\": %u, \"tags\": %u, \"distance_min_m\": %.3f, "
		"\"distance_max_m\": %.3f, \"ppm\": %.3f, \"ppm_random\": %s, \"seconds\": %.3f, "
		"\"seed\": %llu, \"noise\": %s, \"nlos_fraction\": %.3f, \"channel\": %u, "
		"\"prf_mhz\": %u, \"preamble_length\": %u, \"data_rate_kbps\": %u, \"reply_us\": "
		"%u, "
		"\"tdma\": %s, \"slot_us\": %u},\n",
		o->beacons, o->tags, o->dmin_m, o->dmax_m, o->ppm, o->ppm_random ? "true" : "false",
		o->seconds, (unsigned long long)o->seed, o->noise ? "true" : "false",
		o->nlos_fraction, o->radio.channel, o->radio.prf_mhz, o->radio.preamble_len,
		o->radio.data_rate_kbps, o->reply_us, o->tdma && o->tags > 1 ? "true" : "false",
		o->slot_us);
	fprintf(f, "  \"virtual_s\": %.3f,\n  \"wall_s\": %.3f,\n  \"events\": %llu\n}\n",
		r->virtual_s, r->wall_s, (unsigned long long)r->events);
	return ferror(f) ? -EIO : 0;
}
