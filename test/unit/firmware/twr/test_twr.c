/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The DS-TWR state machine, driven by hand: a tag core and a beacon core exchange the frames
 * they ask to send, with timestamps from two crystals that disagree by 40 ppm and a known
 * distance. Junk is injected in the middle of an exchange and must be counted and ignored.
 */
#include <errno.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "twr.h"

#define F_TICK 63897600000.0
#define WRAP   (UINT64_C(1) << 40)

struct clk {
	double epoch; /* ticks at t = 0 */
	double ppm;
};

static uint64_t at(const struct clk *c, double t)
{
	return (uint64_t)llround(c->epoch + t * F_TICK * (1.0 + c->ppm * 1e-6)) % WRAP;
}

/* True time at which clock @p c shows @p ts, the reading nearest to true time @p near. */
static double when(const struct clk *c, uint64_t ts, double near)
{
	double rate = F_TICK * (1.0 + c->ppm * 1e-6);
	int64_t d = twr_ts_diff(ts, at(c, near));

	return near + (double)d / rate;
}

static void config(struct twr_config *c, enum twr_role role, uint16_t addr)
{
	memset(c, 0, sizeof(*c));
	c->role = role;
	c->pan_id = 0xDECA;
	c->addr = addr;
	c->reply_us = 600;
	c->resp_timeout_us = 700;
	c->final_timeout_us = 700;
	c->report_timeout_us = 900;
	c->exchange_us = 2500;
	c->shr_us = 140;
	c->frame_us = 200;
	c->backstop_us = 2000;
	c->channel = 2;
	c->prf_mhz = 64;
	c->bias_correction = true;
	c->beacons[0] = 1;
	c->beacons[1] = 2;
	c->n_beacons = 2;
	c->slot_count = 1;
}

struct world {
	struct twr tag, bcn;
	struct clk ct, cb;
	double d_m;
	double t; /* true time [s] */
	uint64_t next;
};

static struct twr_input input(double t)
{
	struct twr_input in;

	memset(&in, 0, sizeof(in));
	in.now_us = (uint64_t)llround(t * 1e6) + 1000000u;
	in.rx_power_dbm = -77.0f; /* APS011's zero-bias level at 64 MHz PRF */
	in.fp_power_dbm = -78.0f;
	return in;
}

/* The TX time of an output, in true time. */
static double tx_time(const struct clk *c, const struct twr_output *o, double now)
{
	if (!o->delayed) {
		return now + 10e-6;
	}
	return when(c, twr_ts_dx(o->dx), now);
}

static void rx(struct twr *t, const struct clk *c, const uint8_t *frame, size_t len, double when_s,
	       struct twr_output *out)
{
	struct twr_input in = input(when_s);
	uint64_t next;

	in.ts = at(c, when_s);
	in.frame = frame;
	in.len = len;
	in.clock_offset_ppm = 0.0f;
	assert_int_equal(twr_on_event(t, TWR_EV_RX_FRAME, &in, out, &next), 0);
}

static void tx_done(struct twr *t, const struct clk *c, double when_s, struct twr_output *out)
{
	struct twr_input in = input(when_s);
	uint64_t next;

	in.ts = at(c, when_s);
	assert_int_equal(twr_on_event(t, TWR_EV_TX_DONE, &in, out, &next), 0);
}

static void start(struct world *w, double d_m, double ppm_tag, double ppm_bcn, double epoch_t,
		  double epoch_b, uint8_t n_beacons)
{
	struct twr_config c;
	struct twr_output out;
	struct twr_input in = input(0.0);

	memset(w, 0, sizeof(*w));
	config(&c, TWR_ROLE_TAG, 0x100);
	c.n_beacons = n_beacons;
	assert_int_equal(twr_init(&w->tag, &c), 0);
	config(&c, TWR_ROLE_BEACON, 1);
	assert_int_equal(twr_init(&w->bcn, &c), 0);
	w->ct = (struct clk){epoch_t, ppm_tag};
	w->cb = (struct clk){epoch_b, ppm_bcn};
	w->d_m = d_m;
	assert_int_equal(twr_on_event(&w->bcn, TWR_EV_START, &in, &out, &w->next), 0);
	assert_true(out.rx_on);
}

/* Run one exchange to beacon 1; optionally hand the tag @p junk before the REPORT. */
static void one_exchange(struct world *w, struct twr_output *tag_out, const uint8_t *junk[],
			 const size_t junk_len[], size_t n_junk, struct twr_output *final_out)
{
	const double tof = w->d_m / TWR_C_AIR_M_PER_S;
	struct twr_output bo, to, scratch;
	double t_poll = tx_time(&w->ct, tag_out, w->t);

	assert_true(tag_out->tx);
	tx_done(&w->tag, &w->ct, t_poll, &scratch);
	rx(&w->bcn, &w->cb, tag_out->frame, tag_out->len, t_poll + tof, &bo);
	assert_true(bo.tx && bo.delayed);
	double t_resp = tx_time(&w->cb, &bo, t_poll + tof);

	tx_done(&w->bcn, &w->cb, t_resp, &scratch);
	rx(&w->tag, &w->ct, bo.frame, bo.len, t_resp + tof, &to);
	assert_true(to.tx && to.delayed);
	double t_final = tx_time(&w->ct, &to, t_resp + tof);

	tx_done(&w->tag, &w->ct, t_final, &scratch);
	rx(&w->bcn, &w->cb, to.frame, to.len, t_final + tof, &bo);
	assert_true(bo.tx && !bo.delayed);
	double t_rep = t_final + tof + 400e-6;

	tx_done(&w->bcn, &w->cb, t_rep, &scratch);
	for (size_t i = 0; i < n_junk; i++) {
		struct twr_output jo;

		rx(&w->tag, &w->ct, junk[i], junk_len[i], t_rep + tof - 50e-6, &jo);
		assert_false(jo.range);
		assert_true(jo.rx_on); /* re-armed for the REPORT it still waits for */
	}
	rx(&w->tag, &w->ct, bo.frame, bo.len, t_rep + tof + 60e-6, final_out);
	w->t = t_rep + 200e-6;
}

static void test_exchange_gives_the_true_range_with_40_ppm_between_the_clocks(void **state)
{
	(void)state;
	const double dists[] = {0.5, 3.0, 12.0, 29.5};

	for (size_t i = 0; i < 4; i++) {
		struct world w;
		struct twr_output out, last;
		struct twr_input in = input(0.0);

		/* Tag clock starts 2 ms before its wrap, the beacon's half a period away. */
		start(&w, dists[i], 20.0, -20.0, (double)WRAP - 127795200.0, 5e11, 1);
		assert_int_equal(twr_on_event(&w.tag, TWR_EV_START, &in, &out, &w.next), 0);
		for (int k = 0; k < 10; k++) {
			one_exchange(&w, &out, NULL, NULL, 0, &last);
			assert_true(last.range);
			assert_int_equal(last.r.beacon, 1);
			assert_int_equal(last.r.seq, (uint32_t)k + 1);
			assert_int_equal(last.r.bias_correction_mm, 0); /* -77 dBm: no bias */
			assert_true(abs(last.r.range_mm - (int32_t)lround(dists[i] * 1000)) <= 3);
			assert_float_equal(last.r.nlos, 0.0f, 0.0f);
			out = last; /* it carries the next POLL */
		}
		assert_int_equal(w.tag.stats.ranges, 10);
		assert_int_equal(w.tag.stats.report_mismatch, 0);
	}
}

static void test_junk_before_the_report_is_counted_and_ignored(void **state)
{
	(void)state;
	struct world w;
	struct twr_output out, last;
	struct twr_input in = input(0.0);
	struct twr_frame f = {.seq = 1,
			      .pan_id = 0xBEEF,
			      .dst = 0x100,
			      .src = 1,
			      .type = TWR_MSG_REPORT,
			      .xid = 1};
	uint8_t foreign[TWR_FRAME_MAX_LEN], other_xid[TWR_FRAME_MAX_LEN],
		other_dst[TWR_FRAME_MAX_LEN];
	size_t lf, lx, ld;

	start(&w, 5.0, 20.0, -20.0, 1e9, 2e9, 1);
	assert_int_equal(twr_on_event(&w.tag, TWR_EV_START, &in, &out, &w.next), 0);
	assert_int_equal(twr_frame_encode(&f, foreign, sizeof(foreign), &lf), 0);
	f.pan_id = 0xDECA;
	f.xid = 999; /* a REPORT for another exchange */
	assert_int_equal(twr_frame_encode(&f, other_xid, sizeof(other_xid), &lx), 0);
	f.xid = 1;
	f.dst = 0x0102; /* for another tag */
	assert_int_equal(twr_frame_encode(&f, other_dst, sizeof(other_dst), &ld), 0);
	const uint8_t *junk[] = {foreign, other_xid, other_dst, other_xid};
	const size_t lens[] = {lf, lx, ld, 10 /* truncated */};

	one_exchange(&w, &out, junk, lens, 4, &last);
	assert_true(last.range);
	assert_true(abs(last.r.range_mm - 5000) <= 3);
	assert_int_equal(w.tag.stats.foreign_pan, 1);
	assert_int_equal(w.tag.stats.report_mismatch, 1);
	assert_int_equal(w.tag.beacon[0].report_mismatch, 1);
	assert_int_equal(w.tag.stats.not_for_us, 1);
	assert_int_equal(w.tag.stats.malformed, 1);
	assert_int_equal(w.tag.beacon[0].successes, 1);
}

static void test_timeouts_and_errors_count_per_beacon_and_move_on(void **state)
{
	(void)state;
	struct world w;
	struct twr_output out;
	struct twr_input in = input(0.0);
	uint64_t next;

	start(&w, 5.0, 0, 0, 0, 0, 2);
	assert_int_equal(twr_on_event(&w.tag, TWR_EV_START, &in, &out, &next), 0);
	assert_true(out.tx && !out.delayed && out.wait_resp);
	tx_done(&w.tag, &w.ct, 0.001, &out);
	in = input(0.002);
	assert_int_equal(twr_on_event(&w.tag, TWR_EV_RX_TIMEOUT, &in, &out, &next), 0);
	assert_int_equal(w.tag.beacon[0].timeouts, 1);
	assert_true(out.tx); /* next POLL at once, to the next beacon */
	tx_done(&w.tag, &w.ct, 0.003, &out);
	in = input(0.004);
	assert_int_equal(twr_on_event(&w.tag, TWR_EV_RX_ERROR, &in, &out, &next), 0);
	assert_int_equal(w.tag.beacon[1].rx_errors, 1);
	assert_true(out.tx);
	/* A late FINAL, then silence until the host deadline. */
	in = input(0.005);
	assert_int_equal(twr_on_event(&w.tag, TWR_EV_TX_FAILED, &in, &out, &next), 0);
	assert_int_equal(w.tag.beacon[0].tx_failed, 1);
	assert_true(out.tx);
	in = input(0.5);
	assert_int_equal(twr_on_event(&w.tag, TWR_EV_TIMEOUT, &in, &out, &next), 0);
	assert_int_equal(w.tag.beacon[1].timeouts, 1);
	assert_int_equal(w.tag.beacon[0].attempts, 3); /* the last POLL went out already */
	assert_int_equal(w.tag.beacon[1].attempts, 2);
	assert_true(twr_beacon_rate(&w.tag, 0, 2000000) == 0.0);
}

static void test_tag_with_a_gap_polls_once_the_gap_is_over(void **state)
{
	(void)state;
	struct twr_config c;
	struct twr tag;
	struct twr_output out;
	struct twr_input in = input(0.0);
	uint64_t next;

	config(&c, TWR_ROLE_TAG, 0x100);
	c.gap_us = 80000; /* about 12 exchanges a second */
	assert_int_equal(twr_init(&tag, &c), 0);
	assert_int_equal(twr_on_event(&tag, TWR_EV_START, &in, &out, &next), 0);
	assert_false(out.tx);
	assert_int_equal(next, in.now_us + 80000);
	/* the gap passes: a POLL, not another gap */
	in = input(0.080);
	assert_int_equal(twr_on_event(&tag, TWR_EV_TIMEOUT, &in, &out, &next), 0);
	assert_true(out.tx && out.wait_resp);
	assert_int_equal(tag.beacon[0].attempts, 1);
	/* the exchange fails: the tag waits the gap again, then polls the next beacon */
	tx_done(&tag, &(struct clk){0, 0}, 0.081, &out);
	in = input(0.082);
	assert_int_equal(twr_on_event(&tag, TWR_EV_RX_TIMEOUT, &in, &out, &next), 0);
	assert_false(out.tx);
	assert_int_equal(next, in.now_us + 80000);
	in = input(0.162);
	assert_int_equal(twr_on_event(&tag, TWR_EV_TIMEOUT, &in, &out, &next), 0);
	assert_true(out.tx);
	assert_int_equal(tag.beacon[1].attempts, 1);
}

static void test_beacon_abandons_an_exchange_for_a_new_poll(void **state)
{
	(void)state;
	struct world w;
	struct twr_output out, bo;
	struct twr_input in = input(0.0);
	struct twr_frame p = {
		.seq = 1, .pan_id = 0xDECA, .dst = 1, .src = 0x100, .type = TWR_MSG_POLL, .xid = 5};
	uint8_t b[TWR_FRAME_MAX_LEN];
	size_t len;

	start(&w, 5.0, 0, 0, 0, 0, 1);
	assert_int_equal(twr_frame_encode(&p, b, sizeof(b), &len), 0);
	rx(&w.bcn, &w.cb, b, len, 0.001, &bo);
	assert_true(bo.tx);
	tx_done(&w.bcn, &w.cb, 0.0016, &bo);
	assert_int_equal(w.bcn.state, TWR_S_WAIT_FINAL);
	p.src = 0x101;
	p.xid = 9;
	assert_int_equal(twr_frame_encode(&p, b, sizeof(b), &len), 0);
	rx(&w.bcn, &w.cb, b, len, 0.0018, &bo);
	assert_true(bo.tx);
	assert_int_equal(w.bcn.stats.preempted, 1);
	assert_int_equal(w.bcn.peer, 0x101);
	/* Its RESPONSE timeout: back to listening. */
	in = input(0.1);
	assert_int_equal(twr_on_event(&w.bcn, TWR_EV_TIMEOUT, &in, &out, &w.next), 0);
	assert_true(out.rx_on && out.trx_off);
	assert_int_equal(w.bcn.state, TWR_S_LISTEN);
}

static void test_tdma_tag_syncs_from_an_overheard_response_and_polls_in_its_slot(void **state)
{
	(void)state;
	struct twr_config c;
	struct twr tag;
	struct twr_output out;
	struct twr_input in = input(0.0);
	uint64_t next;
	const struct clk ct = {3e10, 15.0}, cb = {(double)WRAP - 3e9, -12.0};

	config(&c, TWR_ROLE_TAG, 0x102);
	c.slot_count = 4;
	c.slot_index = 2;
	c.slot_us = 10000;
	assert_int_equal(twr_init(&tag, &c), 0);
	assert_int_equal(twr_on_event(&tag, TWR_EV_START, &in, &out, &next), 0);
	assert_int_equal(tag.state, TWR_S_SYNC_LISTEN);
	assert_true(out.rx_on && !out.tx);
	/* Another tag's exchange: beacon 1's RESPONSE to tag 0x100. */
	struct twr_frame f = {.seq = 3,
			      .pan_id = 0xDECA,
			      .dst = 0x100,
			      .src = 1,
			      .type = TWR_MSG_RESPONSE,
			      .xid = 77};
	const double t_resp = 0.010;

	f.ts[0] = at(&cb, t_resp);
	uint8_t b[TWR_FRAME_MAX_LEN];
	size_t len;

	assert_int_equal(twr_frame_encode(&f, b, sizeof(b), &len), 0);
	in = input(t_resp + 100e-6);
	in.ts = at(&ct, t_resp);
	in.frame = b;
	in.len = len;
	in.clock_offset_ppm = -27.0f; /* beacon slower by 27 ppm */
	assert_int_equal(twr_on_event(&tag, TWR_EV_RX_FRAME, &in, &out, &next), 0);
	assert_true(tag.sync.valid);
	assert_int_equal(tag.state, TWR_S_IDLE);
	assert_int_equal(tag.stats.not_for_us, 0); /* overheard on purpose */
	/* Step the host clock through its wakes until the POLL goes out. */
	double t = t_resp + 100e-6;

	for (int i = 0; i < 20 && !out.tx; i++) {
		if (next != TWR_NO_TIMEOUT) {
			t = ((double)next - 1000000.0) / 1e6;
		}
		in = input(t);
		in.have_now_ticks = twr_wants_ticks(&tag);
		in.now_ticks = at(&ct, t);
		assert_int_equal(twr_on_event(&tag, TWR_EV_TIMEOUT, &in, &out, &next), 0);
	}
	assert_true(out.tx && out.delayed);
	/* When that POLL starts, the beacon's clock must be inside slot 2 of 4. */
	double t_poll = when(&ct, out.dx, t);
	uint64_t b_now = at(&cb, t_poll);
	uint64_t j = (b_now * tag.mn) >> 40;

	assert_int_equal(j % 4, 2);
	/* ... just after its start (guard + preamble), not late in it. */
	uint64_t start_b = ((j << 40) + tag.mn - 1) / tag.mn;

	assert_true(twr_ts_diff(b_now, start_b) > 0);
	assert_true(twr_ts_diff(b_now, start_b) < twr_us_to_ticks(400));
}

static void test_bad_configurations_are_refused(void **state)
{
	(void)state;
	struct twr_config c;
	struct twr t;

	config(&c, TWR_ROLE_TAG, 0x100);
	c.n_beacons = 0;
	assert_int_equal(twr_init(&t, &c), -EINVAL);
	config(&c, TWR_ROLE_TAG, 0x100);
	c.slot_count = 4;
	c.slot_index = 4;
	assert_int_equal(twr_init(&t, &c), -EINVAL);
	c.slot_index = 1;
	c.slot_us = 2000; /* shorter than one exchange */
	assert_int_equal(twr_init(&t, &c), -EINVAL);
	c.slot_us = 10000;
	c.sync_beacon = 9; /* not in its beacon list */
	assert_int_equal(twr_init(&t, &c), -EINVAL);
	c.sync_beacon = 2;
	assert_int_equal(twr_init(&t, &c), 0);
	config(&c, TWR_ROLE_BEACON, 0xFFFF);
	assert_int_equal(twr_init(&t, &c), -EINVAL);
	config(&c, (enum twr_role)7, 1);
	assert_int_equal(twr_init(&t, &c), -EINVAL);
	assert_string_equal(twr_state_name(TWR_S_WAIT_REPORT), "wait-report");
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_exchange_gives_the_true_range_with_40_ppm_between_the_clocks),
		cmocka_unit_test(test_junk_before_the_report_is_counted_and_ignored),
		cmocka_unit_test(test_timeouts_and_errors_count_per_beacon_and_move_on),
		cmocka_unit_test(test_tag_with_a_gap_polls_once_the_gap_is_over),
		cmocka_unit_test(test_beacon_abandons_an_exchange_for_a_new_poll),
		cmocka_unit_test(
			test_tdma_tag_syncs_from_an_overheard_response_and_polls_in_its_slot),
		cmocka_unit_test(test_bad_configurations_are_refused),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
