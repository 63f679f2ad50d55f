/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * DS-TWR state machine. See twr.h for the exchange and the contract.
 *
 * TDMA slot grid. Tags agree on one "sync beacon" and lay their slots on its 40-bit chip clock.
 * The clock wraps every 2^40 ticks, and tags that started at different times must still agree
 * on which slot a given time belongs to, so the grid divides the whole circle: MN slots of
 * 2^40 / MN ticks each, MN a multiple of slot_count and chosen so a slot is as close as
 * possible to slot_us. Slot j covers [ceil(j 2^40 / MN), ceil((j+1) 2^40 / MN)) and belongs to
 * the tag whose slot_index is j mod slot_count. A tag maps its own clock to the beacon's with
 * the last RESPONSE it received or overheard from the sync beacon (the frame carries the time
 * the beacon scheduled it for) and the carrier-integrator clock ratio; with 40 ppm of relative
 * drift a 4 s old sync is off by < 160 us, well inside the slot guards.
 */
#include <assert.h>
#include <errno.h>
#include <math.h>
#include <string.h>

#include "twr.h"
#include "twr_bias.h"

#define TICKS_PER_US      63897.6
#define SLOT_GUARD_US     150u /* start of slot: sync error + other tag's last frame */
#define SLOT_END_GUARD_US 150u
#define SLOT_LEAD_US      3000u /* wake this long before a slot to program the delayed POLL */
#define SLOT_MIN_LEAD_US  400u  /* less than this and the delayed POLL could be late */
#define SYNC_MAX_AGE_US   4000000u
#define BUSY_EXTEND_US    5000u /* an unsynced tag that hears traffic waits this much more */
#define PROC_ALLOWANCE_US 300u  /* chip time elapsed between an event and its handling */

static uint64_t us_to_ticks(uint64_t us)
{
	return (uint64_t)twr_us_to_ticks((int64_t)us);
}

static bool is_tdma(const struct twr *t)
{
	return t->cfg.role == TWR_ROLE_TAG && t->cfg.slot_count > 1;
}

const char *twr_state_name(enum twr_state s)
{
	static const char *const names[] = {
		[TWR_S_OFF] = "off",
		[TWR_S_IDLE] = "idle",
		[TWR_S_SYNC_LISTEN] = "sync-listen",
		[TWR_S_POLL_SENT] = "poll-sent",
		[TWR_S_WAIT_RESP] = "wait-response",
		[TWR_S_FINAL_SENT] = "final-sent",
		[TWR_S_WAIT_REPORT] = "wait-report",
		[TWR_S_LISTEN] = "listen",
		[TWR_S_RESP_SENT] = "response-sent",
		[TWR_S_WAIT_FINAL] = "wait-final",
		[TWR_S_REPORT_SENT] = "report-sent",
	};

	return (unsigned)s < sizeof(names) / sizeof(names[0]) ? names[s] : "?";
}

int twr_init(struct twr *t, const struct twr_config *cfg)
{
	memset(t, 0, sizeof(*t));
	if (cfg->role != TWR_ROLE_TAG && cfg->role != TWR_ROLE_BEACON) {
		return -EINVAL;
	}
	if (cfg->reply_us == 0 || cfg->addr == TWR_ADDR_BROADCAST) {
		return -EINVAL;
	}
	if (cfg->role == TWR_ROLE_TAG) {
		if (cfg->n_beacons == 0 || cfg->n_beacons > TWR_MAX_BEACONS ||
		    cfg->slot_count == 0 || cfg->slot_index >= cfg->slot_count) {
			return -EINVAL;
		}
		if (cfg->slot_count > 1 &&
		    (cfg->slot_us < 1000u ||
		     cfg->slot_us < cfg->exchange_us + SLOT_GUARD_US + SLOT_END_GUARD_US)) {
			return -EINVAL;
		}
	}
	t->cfg = *cfg;
	if (t->cfg.role == TWR_ROLE_TAG && t->cfg.sync_beacon == 0) {
		t->cfg.sync_beacon = cfg->beacons[0];
	}
	if (t->cfg.role == TWR_ROLE_TAG && t->cfg.slot_count > 1) {
		bool listed = false;

		for (unsigned i = 0; i < t->cfg.n_beacons; i++) {
			listed = listed || t->cfg.beacons[i] == t->cfg.sync_beacon;
		}
		if (!listed) {
			memset(t, 0, sizeof(*t));
			return -EINVAL; /* the slots' time reference must be a beacon it ranges to */
		}
	}
	for (unsigned i = 0; i < t->cfg.n_beacons; i++) {
		t->beacon[i].addr = t->cfg.beacons[i];
	}
	if (is_tdma(t)) {
		const double slot_ticks = (double)t->cfg.slot_us * TICKS_PER_US;
		double m = round((double)(UINT64_C(1) << 40) / (slot_ticks * t->cfg.slot_count));

		t->mn = (uint64_t)(m < 1.0 ? 1.0 : m) * t->cfg.slot_count;
	}
	t->state = TWR_S_OFF;
	t->deadline_us = TWR_NO_TIMEOUT;
	t->rx_deadline_us = TWR_NO_TIMEOUT;
	return 0;
}

bool twr_wants_ticks(const struct twr *t)
{
	return is_tdma(t) && t->state == TWR_S_IDLE;
}

double twr_beacon_rate(const struct twr *t, unsigned i, uint64_t now_us)
{
	if (i >= t->cfg.n_beacons || t->beacon[i].attempts == 0 ||
	    now_us <= t->beacon[i].first_us) {
		return 0.0;
	}
	return (double)t->beacon[i].successes * 1e6 / (double)(now_us - t->beacon[i].first_us);
}

/* ---------------------------------------------------------------------------------------- */
/* Frames                                                                                    */

static void put_frame(struct twr *t, struct twr_output *out, uint8_t type, uint16_t dst,
		      const uint64_t *ts)
{
	struct twr_frame f = {
		.seq = t->tx_seq++,
		.pan_id = t->cfg.pan_id,
		.dst = dst,
		.src = t->cfg.addr,
		.type = type,
		.xid = t->xid,
	};

	if (ts != NULL) {
		memcpy(f.ts, ts, sizeof(f.ts));
	}
	int ret = twr_frame_encode(&f, out->frame, sizeof(out->frame), &out->len);

	assert(ret == 0);
	(void)ret;
	out->tx = true;
}

/* Decode and filter a received frame. Returns 0 for a frame addressed to us (or, with
 * @p any_dst, to anyone on our PAN); counts and returns negative otherwise. */
static int accept_frame(struct twr *t, const struct twr_input *in, struct twr_frame *f,
			bool any_dst)
{
	t->stats.frames++;
	int ret = twr_frame_decode(in->frame, in->len, f);

	if (ret == -ENOMSG) {
		t->stats.unknown_type++;
		return ret;
	}
	if (ret != 0) {
		t->stats.malformed++;
		return ret;
	}
	if (f->pan_id != t->cfg.pan_id) {
		t->stats.foreign_pan++;
		return -EPERM;
	}
	if (!any_dst && f->dst != t->cfg.addr && f->dst != TWR_ADDR_BROADCAST) {
		t->stats.not_for_us++;
		return -EPERM;
	}
	return 0;
}

/* Re-arm the receiver for what the state still waits for, after a frame that was not it. */
static void rearm_rx(struct twr *t, const struct twr_input *in, struct twr_output *out)
{
	if (t->rx_deadline_us == TWR_NO_TIMEOUT) {
		out->rx_on = true;
		out->rx_on_timeout_us = 0;
		return;
	}
	if (in->now_us + 20u >= t->rx_deadline_us) {
		/* No time left: let the host deadline end the wait. */
		t->deadline_us = in->now_us;
		return;
	}
	out->rx_on = true;
	out->rx_on_timeout_us = (uint32_t)(t->rx_deadline_us - in->now_us);
}

static void note_ticks(struct twr *t, const struct twr_input *in)
{
	t->last_ticks = in->ts;
	t->last_ticks_us = in->now_us;
}

/* ---------------------------------------------------------------------------------------- */
/* Tag: TDMA timing                                                                          */

static uint64_t slot_boundary(const struct twr *t, uint64_t j)
{
	/* ceil(j * 2^40 / MN); j < MN < 2^23 so j << 40 < 2^63. */
	return ((j << 40) + t->mn - 1) / t->mn;
}

static uint64_t slot_of(const struct twr *t, uint64_t beacon_ts)
{
	return (beacon_ts * t->mn) >> 40;
}

static uint64_t tag_to_beacon(const struct twr *t, uint64_t tag_ts)
{
	double d = (double)twr_ts_diff(tag_ts, t->sync.tag_ts) * (1.0 + t->sync.ratio);

	return twr_ts_add(t->sync.beacon_ts, (int64_t)llround(d));
}

static uint64_t beacon_to_tag(const struct twr *t, uint64_t beacon_ts)
{
	double d = (double)twr_ts_diff(beacon_ts, t->sync.beacon_ts) / (1.0 + t->sync.ratio);

	return twr_ts_add(t->sync.tag_ts, (int64_t)llround(d));
}

static void sync_update(struct twr *t, const struct twr_input *in, const struct twr_frame *f)
{
	if (!is_tdma(t) || f->type != TWR_MSG_RESPONSE || f->src != t->cfg.sync_beacon) {
		return;
	}
	t->sync.valid = true;
	t->sync.beacon_ts = f->ts[0];
	t->sync.tag_ts = in->ts;
	t->sync.ratio = (double)in->clock_offset_ppm * 1e-6;
	t->sync.host_us = in->now_us;
	t->stats.syncs++;
}

static bool sync_fresh(struct twr *t, uint64_t now_us)
{
	if (t->sync.valid && now_us - t->sync.host_us > SYNC_MAX_AGE_US) {
		t->sync.valid = false;
		t->stats.sync_lost++;
	}
	return t->sync.valid;
}

/* ---------------------------------------------------------------------------------------- */
/* Tag: exchanges                                                                            */

static void tag_poll(struct twr *t, const struct twr_input *in, struct twr_output *out,
		     bool delayed, uint64_t dx)
{
	unsigned idx;

	if (is_tdma(t) && !t->sync.valid) {
		/* Unsynced: range to the sync beacon first, its RESPONSE brings the time. */
		idx = 0;
		for (unsigned i = 0; i < t->cfg.n_beacons; i++) {
			if (t->cfg.beacons[i] == t->cfg.sync_beacon) {
				idx = i;
			}
		}
	} else {
		idx = t->rr;
		t->rr = (uint8_t)((t->rr + 1u) % t->cfg.n_beacons);
	}
	t->cur = (uint8_t)idx;
	t->peer = t->cfg.beacons[idx];
	t->xid++;
	memset(&t->ts, 0, sizeof(t->ts));
	struct twr_beacon_stats *b = &t->beacon[idx];

	if (b->attempts++ == 0) {
		b->first_us = in->now_us;
	}
	out->trx_off = out->trx_off || t->rx_listening || t->state == TWR_S_SYNC_LISTEN;
	t->rx_listening = false;
	put_frame(t, out, TWR_MSG_POLL, t->peer, NULL);
	out->delayed = delayed;
	out->dx = dx;
	out->wait_resp = true;
	out->rx_timeout_us = t->cfg.resp_timeout_us;
	uint64_t until_tx = 0;

	if (delayed && in->have_now_ticks) {
		int64_t dt = twr_ts_diff(dx, in->now_ticks);

		until_tx = dt > 0 ? (uint64_t)twr_ticks_to_us(dt) : 0;
	}
	t->state = TWR_S_POLL_SENT;
	t->rx_deadline_us = TWR_NO_TIMEOUT;
	t->deadline_us = in->now_us + until_tx + t->cfg.frame_us + t->cfg.resp_timeout_us +
			 t->cfg.backstop_us;
}

/* Start the next exchange now, or set the time to. */
static void tag_next(struct twr *t, const struct twr_input *in, struct twr_output *out)
{
	t->state = TWR_S_IDLE;
	t->rx_deadline_us = TWR_NO_TIMEOUT;
	if (!is_tdma(t)) {
		if (t->cfg.gap_us == 0) {
			tag_poll(t, in, out, false, 0);
		} else {
			t->deadline_us = in->now_us + t->cfg.gap_us;
		}
		return;
	}
	if (!sync_fresh(t, in->now_us)) {
		t->state = TWR_S_SYNC_LISTEN;
		/* Listen 1.5 superframes plus a per-tag share of one (from the address, so tags
		 * that boot together do not decide together). */
		uint64_t sf = (uint64_t)t->cfg.slot_us * t->cfg.slot_count;
		uint64_t jitter = sf * ((t->cfg.addr * 7919u) % 1000u) / 1000u;

		t->listen_until_us = in->now_us + sf + sf / 2 + jitter;
		t->deadline_us = t->listen_until_us;
		out->trx_off = true;
		out->rx_on = true;
		out->rx_on_timeout_us = 0;
		t->rx_listening = true;
		return;
	}
	uint64_t now_ticks;

	if (in->have_now_ticks) {
		now_ticks = in->now_ticks;
	} else {
		uint64_t el = in->now_us - t->last_ticks_us + PROC_ALLOWANCE_US;

		now_ticks = twr_ts_add(t->last_ticks, (int64_t)us_to_ticks(el));
	}
	const uint64_t n = t->cfg.slot_count, k = t->cfg.slot_index;
	const uint64_t b_now = tag_to_beacon(t, now_ticks);
	const uint64_t j = slot_of(t, b_now);

	if (j % n == k) {
		uint64_t end = slot_boundary(t, j + 1) & TWR_TS_MASK;
		int64_t left = twr_ts_diff(end, b_now);
		int64_t need =
			(int64_t)us_to_ticks((uint64_t)t->cfg.exchange_us + SLOT_END_GUARD_US);

		if (left >= need) {
			tag_poll(t, in, out, false, 0);
			return;
		}
	}
	uint64_t jn = j + ((k + n - j % n) % n);

	if (jn == j) {
		jn += n;
	}
	const uint64_t start_b =
		twr_ts_add(slot_boundary(t, jn % t->mn),
			   (int64_t)us_to_ticks((uint64_t)SLOT_GUARD_US + t->cfg.shr_us));
	const uint64_t start_t = beacon_to_tag(t, start_b);
	const int64_t dt = twr_ts_diff(start_t, now_ticks);
	const int64_t lead = (int64_t)us_to_ticks(SLOT_LEAD_US);

	if (in->have_now_ticks && dt >= (int64_t)us_to_ticks(SLOT_MIN_LEAD_US) && dt <= lead) {
		/* Close enough: the chip starts the POLL on the slot to the nanosecond. */
		tag_poll(t, in, out, true, start_t);
		return;
	}
	/* Wake shortly before the slot and look at SYS_TIME again. */
	int64_t wait = dt - lead / 2;

	t->deadline_us = in->now_us + (wait > 0 ? (uint64_t)twr_ticks_to_us(wait) : 0u);
	if (!t->rx_listening) {
		out->rx_on = true;
		out->rx_on_timeout_us = 0;
		t->rx_listening = true;
	}
}

static void tag_fail(struct twr *t, const struct twr_input *in, struct twr_output *out,
		     enum twr_event ev)
{
	struct twr_beacon_stats *b = &t->beacon[t->cur];

	if (ev == TWR_EV_RX_ERROR) {
		b->rx_errors++;
		t->stats.rx_errors++;
	} else if (ev == TWR_EV_TX_FAILED || ev == TWR_EV_RADIO_ERROR) {
		b->tx_failed++;
		t->stats.tx_failed++;
	} else {
		b->timeouts++;
		t->stats.timeouts++;
	}
	/* The transceiver may still be waiting (a host timeout, a radio error): idle it. */
	out->trx_off = true;
	/* A receive error can come before the answer did (a false preamble): the beacon may still
	 * be sending. Do not start the next exchange on top of it. */
	uint64_t hold = t->rx_deadline_us;

	if ((ev == TWR_EV_RX_ERROR || ev == TWR_EV_RX_TIMEOUT) && hold != TWR_NO_TIMEOUT &&
	    hold > in->now_us) {
		t->state = TWR_S_IDLE;
		t->rx_deadline_us = TWR_NO_TIMEOUT;
		t->deadline_us = hold;
		return;
	}
	tag_next(t, in, out);
}

static float nlos_indicator(float rx_dbm, float fp_dbm)
{
	/* APS006 part 2: rx - fp below 6 dB is LOS, above 10 dB NLOS. */
	float gap = rx_dbm - fp_dbm;

	if (gap <= 6.0f) {
		return 0.0f;
	}
	if (gap >= 10.0f) {
		return 1.0f;
	}
	return (gap - 6.0f) / 4.0f;
}

static void tag_report(struct twr *t, const struct twr_input *in, const struct twr_frame *f,
		       struct twr_output *out)
{
	struct twr_beacon_stats *b = &t->beacon[t->cur];
	double tof;

	t->ts.poll_rx = f->ts[0];
	t->ts.resp_tx = f->ts[1];
	t->ts.final_rx = f->ts[2];
	if (twr_ds_tof(&t->ts, &tof) != 0) {
		/* Intervals impossible for one exchange: a corrupted REPORT, never a range. */
		b->report_mismatch++;
		t->stats.report_mismatch++;
		tag_next(t, in, out);
		return;
	}
	struct twr_range *r = &out->r;
	double raw_m = tof * TWR_TICK_M;
	float bias_mm = t->cfg.bias_correction
				? twr_bias_mm(t->cfg.channel, t->cfg.prf_mhz, t->resp_rx_dbm)
				: 0.0f;

	memset(r, 0, sizeof(*r));
	r->beacon = t->peer;
	r->xid = t->xid;
	r->seq = ++t->range_seq;
	r->host_us = in->now_us;
	r->tof_ticks = tof;
	r->raw_range_mm = (int32_t)lround(raw_m * 1000.0);
	r->bias_correction_mm = (int32_t)lroundf(-bias_mm);
	r->range_mm = (int32_t)lround(raw_m * 1000.0 - (double)bias_mm);
	r->rx_power_dbm = t->resp_rx_dbm;
	r->fp_power_dbm = t->resp_fp_dbm;
	r->clock_offset_ppm = t->resp_ppm;
	r->nlos = nlos_indicator(t->resp_rx_dbm, t->resp_fp_dbm);
	r->ts = t->ts;
	out->range = true;
	b->successes++;
	b->last_us = in->now_us;
	t->stats.ranges++;
	tag_next(t, in, out);
}

static void tag_rx(struct twr *t, const struct twr_input *in, struct twr_output *out)
{
	struct twr_frame f;
	const bool overhear = t->state == TWR_S_IDLE || t->state == TWR_S_SYNC_LISTEN;

	note_ticks(t, in);
	if (accept_frame(t, in, &f, overhear) != 0) {
		goto ignore;
	}
	sync_update(t, in, &f);
	switch (t->state) {
	case TWR_S_SYNC_LISTEN:
		if (t->sync.valid) {
			/* The receiver is off after this frame; tag_next() re-arms it if it waits. */
			t->rx_listening = false;
			tag_next(t, in, out);
			return;
		}
		/* Traffic from someone else: the channel is in use, wait a little longer. */
		t->listen_until_us = in->now_us + BUSY_EXTEND_US > t->listen_until_us
					     ? in->now_us + BUSY_EXTEND_US
					     : t->listen_until_us;
		t->deadline_us = t->listen_until_us;
		out->rx_on = true;
		return;
	case TWR_S_IDLE:
		if (t->rx_listening) {
			out->rx_on = true;
		}
		return;
	case TWR_S_WAIT_RESP:
		if (f.type != TWR_MSG_RESPONSE || f.src != t->peer || f.xid != t->xid) {
			t->stats.unexpected++;
			goto ignore;
		}
		t->ts.resp_rx = in->ts;
		t->resp_rx_dbm = in->rx_power_dbm;
		t->resp_fp_dbm = in->fp_power_dbm;
		t->resp_ppm = in->clock_offset_ppm;
		put_frame(t, out, TWR_MSG_FINAL, t->peer, NULL);
		out->delayed = true;
		out->dx = twr_ts_add(in->ts, (int64_t)us_to_ticks(t->cfg.reply_us));
		out->wait_resp = true;
		out->rx_timeout_us = t->cfg.report_timeout_us;
		t->state = TWR_S_FINAL_SENT;
		t->rx_deadline_us = TWR_NO_TIMEOUT;
		t->deadline_us = in->now_us + t->cfg.reply_us + t->cfg.frame_us +
				 t->cfg.report_timeout_us + t->cfg.backstop_us;
		return;
	case TWR_S_WAIT_REPORT:
		if (f.type != TWR_MSG_REPORT) {
			t->stats.unexpected++;
			goto ignore;
		}
		if (f.src != t->peer || f.xid != t->xid) {
			t->beacon[t->cur].report_mismatch++;
			t->stats.report_mismatch++;
			goto ignore;
		}
		tag_report(t, in, &f, out);
		return;
	default:
		t->stats.unexpected++;
		goto ignore;
	}
ignore:
	if (t->state == TWR_S_WAIT_RESP || t->state == TWR_S_WAIT_REPORT) {
		rearm_rx(t, in, out);
	} else if (t->state == TWR_S_SYNC_LISTEN || (t->state == TWR_S_IDLE && t->rx_listening)) {
		out->rx_on = true;
	}
}

static void tag_event(struct twr *t, enum twr_event ev, const struct twr_input *in,
		      struct twr_output *out)
{
	switch (ev) {
	case TWR_EV_START:
	case TWR_EV_RESET:
		t->start_us = t->start_us ? t->start_us : in->now_us;
		t->rx_listening = false;
		tag_next(t, in, out);
		return;
	case TWR_EV_TIMEOUT:
		if (t->state == TWR_S_IDLE && !is_tdma(t) && t->cfg.gap_us != 0) {
			/* The gap after the last exchange is over (tag_next() would wait again). */
			tag_poll(t, in, out, false, 0);
		} else if (t->state == TWR_S_IDLE) {
			tag_next(t, in, out);
		} else if (t->state == TWR_S_SYNC_LISTEN) {
			/* Heard nobody: start with the sync beacon, unsynced. */
			tag_poll(t, in, out, false, 0);
		} else if (t->state != TWR_S_OFF) {
			tag_fail(t, in, out, TWR_EV_RX_TIMEOUT);
		}
		return;
	case TWR_EV_TX_DONE:
		note_ticks(t, in);
		if (t->state == TWR_S_POLL_SENT) {
			t->ts.poll_tx = in->ts;
			t->state = TWR_S_WAIT_RESP;
			t->rx_deadline_us = in->now_us + t->cfg.resp_timeout_us;
		} else if (t->state == TWR_S_FINAL_SENT) {
			t->ts.final_tx = in->ts;
			t->state = TWR_S_WAIT_REPORT;
			t->rx_deadline_us = in->now_us + t->cfg.report_timeout_us;
		} else {
			t->stats.unexpected++;
		}
		return;
	case TWR_EV_RX_FRAME:
		tag_rx(t, in, out);
		return;
	case TWR_EV_RX_TIMEOUT:
	case TWR_EV_RX_ERROR:
		if (t->state == TWR_S_WAIT_RESP || t->state == TWR_S_WAIT_REPORT ||
		    t->state == TWR_S_POLL_SENT || t->state == TWR_S_FINAL_SENT) {
			tag_fail(t, in, out, ev);
		} else if (t->state == TWR_S_SYNC_LISTEN ||
			   (t->state == TWR_S_IDLE && t->rx_listening)) {
			if (ev == TWR_EV_RX_ERROR) {
				t->stats.rx_errors++;
			}
			out->rx_on = true;
		}
		return;
	case TWR_EV_TX_FAILED:
	case TWR_EV_RADIO_ERROR:
		if (t->state != TWR_S_IDLE && t->state != TWR_S_SYNC_LISTEN &&
		    t->state != TWR_S_OFF) {
			tag_fail(t, in, out, ev);
		} else {
			/* Lost the receiver or a TX while idle: start over from the state's entry. */
			t->stats.tx_failed++;
			t->rx_listening = false;
			t->deadline_us = in->now_us + 1000u;
			t->state = TWR_S_IDLE;
		}
		return;
	}
}

/* ---------------------------------------------------------------------------------------- */
/* Beacon                                                                                    */

static void beacon_listen(struct twr *t, struct twr_output *out)
{
	t->state = TWR_S_LISTEN;
	t->deadline_us = TWR_NO_TIMEOUT;
	t->rx_deadline_us = TWR_NO_TIMEOUT;
	out->rx_on = true;
	out->rx_on_timeout_us = 0;
}

static void beacon_respond(struct twr *t, const struct twr_input *in, const struct twr_frame *f,
			   struct twr_output *out)
{
	uint64_t sched[3] = {0, 0, 0};

	t->peer = f->src;
	t->xid = f->xid;
	memset(&t->ts, 0, sizeof(t->ts));
	t->ts.poll_rx = in->ts;
	out->dx = twr_ts_add(in->ts, (int64_t)us_to_ticks(t->cfg.reply_us));
	/* The time this RESPONSE will carry its RMARKER out of the antenna, for TDMA sync. */
	sched[0] = twr_ts_tx_time(out->dx, t->cfg.tx_antenna_delay);
	put_frame(t, out, TWR_MSG_RESPONSE, t->peer, sched);
	out->delayed = true;
	out->wait_resp = true;
	out->rx_timeout_us = t->cfg.final_timeout_us;
	t->state = TWR_S_RESP_SENT;
	t->deadline_us = in->now_us + t->cfg.reply_us + t->cfg.frame_us + t->cfg.final_timeout_us +
			 t->cfg.backstop_us;
}

static void beacon_rx(struct twr *t, const struct twr_input *in, struct twr_output *out)
{
	struct twr_frame f;

	if (accept_frame(t, in, &f, false) != 0) {
		goto ignore;
	}
	if (f.type == TWR_MSG_POLL) {
		if (t->state == TWR_S_WAIT_FINAL) {
			t->stats.preempted++;
		}
		beacon_respond(t, in, &f, out);
		return;
	}
	if (t->state == TWR_S_WAIT_FINAL && f.type == TWR_MSG_FINAL && f.src == t->peer &&
	    f.xid == t->xid) {
		uint64_t rep[3];

		t->ts.final_rx = in->ts;
		rep[0] = t->ts.poll_rx;
		rep[1] = t->ts.resp_tx;
		rep[2] = t->ts.final_rx;
		put_frame(t, out, TWR_MSG_REPORT, t->peer, rep);
		out->delayed = false;
		out->wait_resp = true; /* back to listening as soon as the REPORT is out */
		out->rx_timeout_us = 0;
		t->state = TWR_S_REPORT_SENT;
		t->deadline_us = in->now_us + t->cfg.frame_us + t->cfg.report_timeout_us +
				 t->cfg.backstop_us;
		return;
	}
	t->stats.unexpected++;
ignore:
	if (t->state == TWR_S_WAIT_FINAL) {
		rearm_rx(t, in, out);
	} else {
		beacon_listen(t, out);
	}
}

static void beacon_event(struct twr *t, enum twr_event ev, const struct twr_input *in,
			 struct twr_output *out)
{
	switch (ev) {
	case TWR_EV_START:
	case TWR_EV_RESET:
		t->start_us = t->start_us ? t->start_us : in->now_us;
		beacon_listen(t, out);
		return;
	case TWR_EV_TIMEOUT:
		if (t->state != TWR_S_LISTEN && t->state != TWR_S_OFF) {
			t->stats.timeouts++;
			out->trx_off = true;
			beacon_listen(t, out);
		}
		return;
	case TWR_EV_TX_DONE:
		if (t->state == TWR_S_RESP_SENT) {
			t->ts.resp_tx = in->ts;
			t->state = TWR_S_WAIT_FINAL;
			t->rx_deadline_us = in->now_us + t->cfg.final_timeout_us;
		} else if (t->state == TWR_S_REPORT_SENT) {
			/* The receiver came on by itself after the REPORT (WAIT4RESP). */
			t->stats.exchanges++;
			t->state = TWR_S_LISTEN;
			t->deadline_us = TWR_NO_TIMEOUT;
			t->rx_deadline_us = TWR_NO_TIMEOUT;
		} else {
			t->stats.unexpected++;
		}
		return;
	case TWR_EV_RX_FRAME:
		beacon_rx(t, in, out);
		return;
	case TWR_EV_RX_TIMEOUT:
	case TWR_EV_RX_ERROR:
		if (ev == TWR_EV_RX_ERROR) {
			t->stats.rx_errors++;
		} else if (t->state == TWR_S_WAIT_FINAL) {
			t->stats.timeouts++;
		}
		beacon_listen(t, out);
		return;
	case TWR_EV_TX_FAILED:
	case TWR_EV_RADIO_ERROR:
		t->stats.tx_failed++;
		out->trx_off = true;
		beacon_listen(t, out);
		return;
	}
}

int twr_on_event(struct twr *t, enum twr_event ev, const struct twr_input *in,
		 struct twr_output *out, uint64_t *next_timeout_us)
{
	memset(out, 0, sizeof(*out));
	if (ev == TWR_EV_RESET) {
		t->stats.resets++;
		t->rx_listening = false;
	}
	if (t->cfg.role == TWR_ROLE_TAG) {
		tag_event(t, ev, in, out);
	} else {
		beacon_event(t, ev, in, out);
	}
	*next_timeout_us = t->deadline_us;
	return 0;
}
