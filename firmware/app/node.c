/* SPDX-License-Identifier: BSD-3-Clause */
#include <errno.h>
#include <string.h>

#include "node.h"

#define SPI_RETRY_US      1000u
#define REINIT_RETRY_US   100000u
#define SPI_ERRORS_REINIT 3u
#define MAX_EVENTS        32
#define MAX_CHAIN         6

static uint64_t now_us(struct node *n)
{
	uint64_t t = 0;

	(void)n->ops->time_us(n->hal_ctx, &t);
	return t;
}

static uint64_t min3(uint64_t a, uint64_t b, uint64_t c)
{
	uint64_t m = a < b ? a : b;

	return m < c ? m : c;
}

void node_range_report(const struct node *n, const struct twr_range *r,
		       lodestone_v1_RangeReport *rep)
{
	memset(rep, 0, sizeof(*rep));
	rep->tag_id = n->cfg->id;
	rep->beacon_id = r->beacon;
	rep->seq = r->seq;
	rep->range_mm = r->range_mm;
	rep->tag_time_us = r->host_us;
	rep->has_quality = true;
	rep->quality.rx_power_dbm = r->rx_power_dbm;
	rep->quality.fp_power_dbm = r->fp_power_dbm;
	rep->quality.clock_offset_ppm = r->clock_offset_ppm;
	rep->quality.nlos = r->nlos;
	rep->quality.bias_correction_mm = r->bias_correction_mm;
}

static void publish(struct node *n, const struct twr_range *r)
{
	lodestone_v1_RangeReport rep;

	node_range_report(n, r, &rep);
	n->stats.ranges++;
	if (n->on_range != NULL) {
		n->on_range(n->on_range_ctx, r, &rep);
	}
	if (n->relay != NULL && n->relay->ops->publish(n->relay->ctx, &rep, r->host_us) != 0) {
		n->stats.relay_errors++;
	}
	lg_printf(n->log, LG_DEBUG, "range beacon %u seq %u %d mm rx %.1f dBm", r->beacon, r->seq,
		  (int)r->range_mm, (double)r->rx_power_dbm);
}

static void spi_error(struct node *n, int ret, const char *what)
{
	n->stats.spi_errors++;
	n->spi_error_run++;
	n->retry_at_us = now_us(n) + SPI_RETRY_US;
	lg_printf(n->log, LG_WARN, "%s failed: %d (%u in a row)", what, ret, n->spi_error_run);
	if (n->spi_error_run >= SPI_ERRORS_REINIT) {
		n->dev.up = false; /* bring it up again at the next service */
	}
}

/* Carry out the core's requests; a request that fails becomes the event the core hears next. */
static void apply(struct node *n, struct twr_output *out)
{
	for (int i = 0; i < MAX_CHAIN; i++) {
		enum twr_event follow;
		int ret = 0;

		if (out->range) {
			publish(n, &out->r);
		}
		if (out->trx_off && (ret = dw1000_trx_off(&n->dev)) != 0) {
			spi_error(n, ret, "trx off");
			follow = TWR_EV_RADIO_ERROR;
		} else if (out->tx) {
			struct dw1000_tx tx = {
				.frame = out->frame,
				.len = out->len,
				.delayed = out->delayed,
				.dx_time = out->dx,
				.wait_resp = out->wait_resp,
				.rx_timeout_us = out->rx_timeout_us,
			};

			ret = dw1000_tx(&n->dev, &tx, NULL);
			if (ret == 0) {
				n->spi_error_run = 0;
				return;
			}
			if (ret == -ETIME) {
				lg_printf(n->log, LG_DEBUG, "delayed TX late");
				follow = TWR_EV_TX_FAILED;
			} else {
				spi_error(n, ret, "tx");
				follow = TWR_EV_RADIO_ERROR;
			}
		} else if (out->rx_on) {
			ret = dw1000_rx_enable(&n->dev, out->rx_on_timeout_us);
			if (ret == 0) {
				return;
			}
			spi_error(n, ret, "rx enable");
			follow = TWR_EV_RADIO_ERROR;
		} else {
			return;
		}
		struct twr_input in = {.now_us = now_us(n)};

		if (twr_on_event(&n->twr, follow, &in, out, &n->twr_deadline_us) != 0) {
			return;
		}
		if (follow == TWR_EV_RADIO_ERROR && !n->dev.up) {
			return; /* chip going down: the re-init restarts the core */
		}
	}
}

static void feed(struct node *n, enum twr_event ev, const struct twr_input *in)
{
	struct twr_output out;

	if (twr_on_event(&n->twr, ev, in, &out, &n->twr_deadline_us) == 0) {
		apply(n, &out);
	}
}

static int bring_up(struct node *n, bool first)
{
	int ret = dw1000_init(&n->dev, n->ops, n->hal_ctx, &n->dwcfg);
	uint64_t t = now_us(n);

	if (ret != 0) {
		if (!first) {
			n->stats.reinit_failures++;
		}
		n->retry_at_us = t + REINIT_RETRY_US;
		lg_printf(n->log, LG_ERR, "DW1000 bring-up failed: %d", ret);
		return ret;
	}
	n->spi_error_run = 0;
	n->health_at_us = t + (uint64_t)n->cfg->health_ms * 1000u;
	if (!first) {
		n->stats.reinits++;
		n->stats.last_reinit_us = t;
		lg_printf(n->log, LG_WARN, "DW1000 re-initialized");
	}
	struct twr_input in = {.now_us = t};

	feed(n, first ? TWR_EV_START : TWR_EV_RESET, &in);
	return 0;
}

int node_start(struct node *n, const struct node_config *cfg, const struct dw1000_hal_ops *ops,
	       void *hal_ctx, struct relay *relay, const struct lg *log)
{
	struct twr_config tc;
	int ret;

	memset(n, 0, sizeof(*n));
	n->cfg = cfg;
	n->dwcfg = cfg->dw;
	n->dwcfg.short_addr = cfg->id;
	n->ops = ops;
	n->hal_ctx = hal_ctx;
	n->relay = relay;
	n->log = log;
	n->twr_deadline_us = TWR_NO_TIMEOUT;
	n->retry_at_us = TWR_NO_TIMEOUT;
	node_twr_config(cfg, &tc);
	if ((ret = twr_init(&n->twr, &tc)) != 0) {
		return ret;
	}
	if ((ret = bring_up(n, true)) != 0) {
		return ret;
	}
	n->started = true;
	lg_printf(n->log, LG_INFO, "up: %s id %u, channel %u, %u kb/s, preamble %u",
		  cfg->role == NODE_TAG ? "tag" : "beacon", cfg->id, cfg->dw.radio.channel,
		  cfg->dw.radio.data_rate_kbps, cfg->dw.radio.preamble_len);
	return 0;
}

static void health(struct node *n, uint64_t t)
{
	bool reset_seen = false;
	int ret = dw1000_health_check(&n->dev, &reset_seen);

	n->health_at_us = t + (uint64_t)n->cfg->health_ms * 1000u;
	if (ret != 0) {
		spi_error(n, ret, "health check");
		return;
	}
	if (reset_seen) {
		n->stats.resets_detected++;
		n->stats.last_reset_detected_us = t;
		lg_printf(n->log, LG_WARN,
			  "DW1000 lost its configuration (brownout?): re-initializing");
		(void)bring_up(n, false);
	}
}

static void to_input(const struct dw1000_event *ev, uint64_t t, struct twr_input *in)
{
	memset(in, 0, sizeof(*in));
	in->now_us = t;
	if (ev->type == DW1000_EV_TX_DONE) {
		in->ts = ev->tx_ts;
	} else if (ev->type == DW1000_EV_RX_FRAME) {
		in->ts = ev->rx.rx_ts;
		in->frame = ev->frame;
		in->len = ev->len;
		in->rx_power_dbm = ev->rx.rx_power_dbm;
		in->fp_power_dbm = ev->rx.fp_power_dbm;
		in->clock_offset_ppm = ev->rx.clock_offset_ppm;
	}
}

int node_service(struct node *n, uint64_t *next_wake_us)
{
	uint64_t t = now_us(n);

	if (!n->dev.up) {
		if (t >= n->retry_at_us || n->retry_at_us == TWR_NO_TIMEOUT) {
			(void)bring_up(n, false);
		}
		if (!n->dev.up) {
			*next_wake_us = n->retry_at_us;
			return 0;
		}
	}
	n->retry_at_us = TWR_NO_TIMEOUT;
	if (t >= n->health_at_us) {
		health(n, t);
	}
	for (int i = 0; i < MAX_EVENTS && n->dev.up; i++) {
		struct dw1000_event ev;
		int ret = dw1000_poll(&n->dev, &ev);
		enum twr_event te;

		if (ret != 0) {
			spi_error(n, ret, "event poll");
			break;
		}
		n->spi_error_run = 0;
		if (ev.type == DW1000_EV_NONE) {
			break;
		}
		switch (ev.type) {
		case DW1000_EV_TX_DONE:
			te = TWR_EV_TX_DONE;
			break;
		case DW1000_EV_RX_FRAME:
			te = TWR_EV_RX_FRAME;
			break;
		case DW1000_EV_RX_TIMEOUT:
			te = TWR_EV_RX_TIMEOUT;
			break;
		default:
			te = TWR_EV_RX_ERROR;
			break;
		}
		struct twr_input in;

		to_input(&ev, now_us(n), &in);
		feed(n, te, &in);
	}
	t = now_us(n);
	if (n->dev.up && t >= n->twr_deadline_us) {
		struct twr_input in = {.now_us = t};

		if (twr_wants_ticks(&n->twr)) {
			int ret = dw1000_sys_time(&n->dev, &in.now_ticks);

			if (ret != 0) {
				spi_error(n, ret, "sys time");
			} else {
				in.have_now_ticks = true;
				in.now_us = now_us(n);
			}
		}
		feed(n, TWR_EV_TIMEOUT, &in);
	}
	*next_wake_us = min3(n->twr_deadline_us, n->health_at_us, n->retry_at_us);
	if (!n->dev.up && n->retry_at_us == TWR_NO_TIMEOUT) {
		*next_wake_us = now_us(n);
	}
	return 0;
}

int node_stop(struct node *n)
{
	if (!n->started) {
		return 0;
	}
	n->started = false;
	return dw1000_trx_off(&n->dev);
}
