/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The simulated DW1000 and the radio channel, through the real driver: timestamps against
 * physics, the carrier integrator against the crystals, collisions and capture, the receiver
 * wedging after an error until it is reset, LDE and tuning checks, access rules, the 40-bit
 * wrap, brownout. And the scheduler's ordering.
 */
#include <errno.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "dw1000.h"
#include "dw1000_model.h"
#include "sim_channel.h"
#include "sim_hal.h"
#include "twr_bias.h"
#include "twr_time.h"

#define NODES 3

struct radio_bench {
	struct sim_sched sched;
	struct sim_channel ch;
	struct dw1000_model chip[NODES];
	struct sim_host host[NODES];
	struct dw1000 dev[NODES];
};

static void bench_open(struct radio_bench *b, const double ppm[NODES], const double x[NODES],
		       bool ldeload)
{
	struct sim_channel_params cp;
	struct sim_host_params hp;

	memset(b, 0, sizeof(*b));
	assert_int_equal(sim_sched_init(&b->sched), 0);
	sim_channel_params_default(&cp);
	cp.noise = false;
	assert_int_equal(sim_channel_init(&b->ch, &b->sched, &cp, 1), 0);
	sim_host_params_default(&hp);
	for (int i = 0; i < NODES; i++) {
		struct dw1000_model_params p;

		dw1000_model_params_default(&p);
		p.ppm = ppm[i];
		p.seed = (uint64_t)i + 1;
		assert_int_equal(dw1000_model_init(&b->chip[i], &p, &b->sched, &b->ch, i), 0);
		assert_int_equal(sim_channel_add(&b->ch, &b->chip[i], (struct sim_pos){x[i], 0, 1}),
				 i);
		sim_host_init(&b->host[i], &b->chip[i], &b->sched, &hp, (uint64_t)i, NULL, NULL);
	}
	assert_int_equal(sim_channel_finalize(&b->ch), 0);
	for (int i = 0; i < NODES; i++) {
		struct dw1000_config c;

		memset(&c, 0, sizeof(c));
		dw1000_radio_default(&c.radio);
		c.pan_id = 0xDECA;
		c.short_addr = (uint16_t)(i + 1);
		c.tx_antenna_delay = 16436;
		c.rx_antenna_delay = 16436;
		/* All three released from reset at the same instant: counters agree at 0 ppm. */
		b->host[i].t_ps = 0;
		assert_int_equal(dw1000_init(&b->dev[i], &sim_hal_ops, &b->host[i], &c), 0);
		if (!ldeload) {
			b->chip[i].lde_loaded = false;
		}
	}
	int64_t latest = 0;

	for (int i = 0; i < NODES; i++) {
		latest = b->host[i].t_ps > latest ? b->host[i].t_ps : latest;
	}
	for (int i = 0; i < NODES; i++) {
		b->host[i].t_ps = latest; /* same host time for the scripted steps */
	}
}

static void bench_close(struct radio_bench *b)
{
	for (int i = 0; i < NODES; i++) {
		dw1000_model_free(&b->chip[i]);
	}
	sim_channel_free(&b->ch);
	sim_sched_free(&b->sched);
}

static void run_for(struct radio_bench *b, int64_t dt_ps)
{
	int64_t t = b->host[0].t_ps + dt_ps;

	sim_sched_run_until(&b->sched, t);
	for (int i = 0; i < NODES; i++) {
		if (b->host[i].t_ps < t) {
			b->host[i].t_ps = t;
		}
	}
}

static const uint8_t frame[12] = {0x41, 0x88, 1, 0xCA, 0xDE, 2, 0, 1, 0, 0xA1, 0, 0};

static void send(struct radio_bench *b, int i)
{
	struct dw1000_tx tx = {.frame = frame, .len = sizeof(frame)};

	assert_int_equal(dw1000_tx(&b->dev[i], &tx, NULL), 0);
}

static int next_event(struct radio_bench *b, int i, struct dw1000_event *ev)
{
	assert_int_equal(dw1000_poll(&b->dev[i], ev), 0);
	return ev->type;
}

static void test_rx_timestamp_is_tx_timestamp_plus_flight_time_plus_level_bias(void **state)
{
	(void)state;
	const double ppm[NODES] = {0, 0, 0}, x[NODES] = {0, 12.0, 500.0};
	struct radio_bench b;
	struct dw1000_event tev, rev;

	bench_open(&b, ppm, x, true);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	send(&b, 0);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 0, &tev), DW1000_EV_TX_DONE);
	assert_int_equal(next_event(&b, 1, &rev), DW1000_EV_RX_FRAME);
	assert_int_equal(rev.len, sizeof(frame));
	assert_memory_equal(rev.frame, frame, sizeof(frame));
	/* Same counter epoch, no ppm: RX - TX is the flight time plus APS011's level bias. */
	double flight_ticks = 12.0 / TWR_TICK_M;
	double bias_ticks = twr_bias_mm(2, 64, rev.rx.rx_power_dbm) / 1000.0 / TWR_TICK_M;
	double got = (double)twr_ts_diff(rev.rx.rx_ts, tev.tx_ts);

	assert_float_equal(got, flight_ticks + bias_ticks, 1.5);
	/* The reported level follows free-space loss: -14.3 dBm - 20 log10(4 pi 12 m / lambda). */
	assert_float_equal(rev.rx.rx_power_dbm, -14.3 - 66.0, 1.0);
	assert_true(rev.rx.fp_power_dbm < rev.rx.rx_power_dbm);
	bench_close(&b);
}

static void test_carrier_integrator_reports_the_crystal_offset(void **state)
{
	(void)state;
	const double ppm[NODES] = {12.5, -7.5, 0}, x[NODES] = {0, 5.0, 900.0};
	struct radio_bench b;
	struct dw1000_event ev;

	bench_open(&b, ppm, x, true);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	send(&b, 0);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 1, &ev), DW1000_EV_RX_FRAME);
	/* Remote (12.5) minus local (-7.5): +20 ppm. */
	assert_float_equal(ev.rx.clock_offset_ppm, 20.0f, 0.01f);
	bench_close(&b);
}

static void test_overlapping_frames_collide_unless_one_is_much_stronger(void **state)
{
	(void)state;
	struct radio_bench b;
	struct dw1000_event ev;
	/* Receiver 1 between two transmitters at nearly the same distance. */
	const double ppm[NODES] = {0, 0, 0}, even[NODES] = {0, 5.0, 10.2},
		     uneven[NODES] = {0, 2.0, 28.0};

	bench_open(&b, ppm, even, true);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	send(&b, 0);
	send(&b, 2);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 1, &ev), DW1000_EV_RX_ERROR);
	assert_true(ev.status & DW1000_SYS_STATUS_RXFCE);
	assert_int_equal(b.ch.stats.collisions, 1);
	bench_close(&b);

	bench_open(&b, ppm, uneven, true);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	send(&b, 0);
	send(&b, 2);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 1, &ev), DW1000_EV_RX_FRAME); /* 23 dB capture */
	assert_int_equal(b.ch.stats.collisions, 0);
	bench_close(&b);
}

static void test_receiver_stays_deaf_after_an_error_until_it_is_reset(void **state)
{
	(void)state;
	const double ppm[NODES] = {0, 0, 0}, x[NODES] = {0, 5.0, 900.0};
	struct radio_bench b;
	struct dw1000_event ev;

	bench_open(&b, ppm, x, true);
	b.chip[1].fault.rx_error_prob = 1.0;
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	send(&b, 0);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_true(b.chip[1].rx_wedged);
	b.chip[1].fault.rx_error_prob = 0.0;
	/* Bypass the driver's recovery: clear the event and re-enable without a reset. */
	uint8_t clr[5] = {0xFF, 0xFF, 0xFF, 0xFF, 0x07};

	assert_int_equal(dw1000_write(&b.dev[1], DW1000_SYS_STATUS, 0, clr, 5), 0);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	assert_int_equal(next_event(&b, 0, &ev), DW1000_EV_TX_DONE);
	send(&b, 0);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 1, &ev), DW1000_EV_NONE);
	assert_int_equal(b.chip[1].stats.rx_missed_wedged, 1);
	/* With the soft reset the driver does, it hears the next one. */
	assert_int_equal(dw1000_rx_reset(&b.dev[1]), 0);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	assert_int_equal(next_event(&b, 0, &ev), DW1000_EV_TX_DONE);
	send(&b, 0);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 1, &ev), DW1000_EV_RX_FRAME);
	bench_close(&b);
}

static void test_without_lde_microcode_every_reception_is_lde_error(void **state)
{
	(void)state;
	const double ppm[NODES] = {0, 0, 0}, x[NODES] = {0, 5.0, 900.0};
	struct radio_bench b;
	struct dw1000_event ev;

	bench_open(&b, ppm, x, false);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	send(&b, 0);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 1, &ev), DW1000_EV_RX_ERROR);
	assert_true(ev.status & DW1000_SYS_STATUS_LDEERR);
	bench_close(&b);
}

static void test_mistuned_receiver_loses_frames(void **state)
{
	(void)state;
	const double ppm[NODES] = {0, 0, 0}, x[NODES] = {0, 5.0, 900.0};
	struct radio_bench b;
	struct dw1000_event ev;

	bench_open(&b, ppm, x, true);
	/* The 16 MHz value of DRX_TUNE2 on a 64 MHz link (a forgotten §2.5.5.3 step). */
	assert_int_equal(dw1000_write_reg(&b.dev[1], DW1000_DRX_TUNE2, 0x311A003Cu), 0);
	assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
	send(&b, 0);
	run_for(&b, 1000 * SIM_PS_PER_US);
	assert_int_equal(next_event(&b, 1, &ev), DW1000_EV_RX_ERROR);
	assert_true(ev.status & DW1000_SYS_STATUS_RXSFDTO);
	bench_close(&b);
}

static void test_access_rules_time_wrap_and_brownout(void **state)
{
	(void)state;
	const double ppm[NODES] = {0, 0, 0}, x[NODES] = {0, 5.0, 900.0};
	struct radio_bench b;
	uint64_t v;
	uint8_t one = 0x55;

	bench_open(&b, ppm, x, true);
	struct dw1000_model *m = &b.chip[0];
	struct sim_host *h = &b.host[0];
	const uint8_t w_id[1] = {0x80}, hdr_undoc[1] = {0x80 | 0x05};

	/* A write to the read-only DEV_ID and one to reserved file 0x05: ignored and counted. */
	(void)dw1000_model_spi(m, h->t_ps, 2000000, w_id, 1, &one, NULL, 1);
	(void)dw1000_model_spi(m, h->t_ps, 2000000, hdr_undoc, 1, &one, NULL, 1);
	assert_int_equal(m->stats.violations, 2);
	assert_int_equal(dw1000_read_reg(&b.dev[0], DW1000_DEV_ID, &v), 0);
	assert_int_equal(v, DW1000_DEVICE_ID);
	/* SYS_TIME: 512-tick steps, and back near zero one 2^40-tick period later. */
	assert_int_equal(dw1000_sys_time(&b.dev[0], &v), 0);
	assert_int_equal(v & 0x1FF, 0);
	h->t_ps = m->t_zero_ps + (int64_t)((double)(UINT64_C(1) << 40) / 0.0638976) + 1000000;
	assert_int_equal(dw1000_sys_time(&b.dev[0], &v), 0);
	assert_true(v < (uint64_t)twr_us_to_ticks(50));
	/* Brownout: PANADR back to its reset value, silently. */
	assert_int_equal(dw1000_read_reg(&b.dev[0], DW1000_PANADR, &v), 0);
	assert_int_equal(v, 0xDECA0001u);
	dw1000_model_brownout(m, h->t_ps);
	h->t_ps += 2000 * SIM_PS_PER_US;
	assert_int_equal(dw1000_read_reg(&b.dev[0], DW1000_PANADR, &v), 0);
	assert_int_equal(v, 0xFFFFFFFFu);
	assert_false(m->lde_loaded);
	bench_close(&b);
}

static void test_otp_reads_need_the_xti_clock(void **state)
{
	(void)state;
	const double ppm[NODES] = {0, 0, 0}, x[NODES] = {0, 5.0, 900.0};
	struct radio_bench b;
	uint32_t v;

	bench_open(&b, ppm, x, true);
	/* After bring-up the clocks are on auto (PLL): OTP reads are unreliable. */
	assert_int_equal(dw1000_otp_read(&b.dev[0], DW1000_OTP_XTAL_TRIM, &v), 0);
	assert_int_not_equal(v, 0x10F);
	b.dev[0].spi_hz = 2000000;
	uint8_t pm = 0x01;

	assert_int_equal(dw1000_write(&b.dev[0], DW1000_PMSC_CTRL0, 0, &pm, 1), 0);
	assert_int_equal(dw1000_otp_read(&b.dev[0], DW1000_OTP_XTAL_TRIM, &v), 0);
	assert_int_equal(v, 0x10F);
	bench_close(&b);
}

static void nlos_hook(void *ctx, int a, int b, int64_t t_ps, struct sim_link_view *v)
{
	(void)t_ps;
	if ((a == 0 && b == 1) || (a == 1 && b == 0)) {
		v->nlos = true;
		v->nlos_mean_m = *(const double *)ctx;
		v->extra_loss_db = 0.0; /* keep the level, and so the level bias, the same */
	}
}

/* What a world model does: move nodes, and say per frame which links are obstructed. */
static void test_world_positions_and_nlos_hook_change_the_flight_time(void **state)
{
	(void)state;
	const double ppm[NODES] = {0, 0, 0}, x[NODES] = {0, 6.0, 900.0};
	const double bias_m = 1.0;
	struct radio_bench b;
	struct dw1000_event tev, rev;
	double d[3];

	bench_open(&b, ppm, x, true);
	for (int k = 0; k < 3; k++) {
		if (k == 1) {
			sim_channel_set_pos(&b.ch, 1, (struct sim_pos){9.0, 0, 1});
		}
		if (k == 2) {
			b.ch.p.los_fp_db = 0.0;
			sim_channel_set_hook(&b.ch, nlos_hook, (void *)&bias_m);
		}
		assert_int_equal(dw1000_rx_enable(&b.dev[1], 0), 0);
		send(&b, 0);
		run_for(&b, 1000 * SIM_PS_PER_US);
		assert_int_equal(next_event(&b, 0, &tev), DW1000_EV_TX_DONE);
		assert_int_equal(next_event(&b, 1, &rev), DW1000_EV_RX_FRAME);
		d[k] = (double)twr_ts_diff(rev.rx.rx_ts, tev.tx_ts) * TWR_TICK_M;
	}
	/* Moved 3 m away: 3 m more flight (minus the level bias change); NLOS: 1 m more. */
	double bias6 =
		twr_bias_mm(2, 64, (float)(-14.3 - 20 * log10(4 * 3.14159265 * 6.0 / 0.0750576))) /
		1e3;
	double bias9 =
		twr_bias_mm(2, 64, (float)(-14.3 - 20 * log10(4 * 3.14159265 * 9.0 / 0.0750576))) /
		1e3;

	assert_float_equal(d[1] - d[0], 3.0 + bias9 - bias6, 0.02);
	assert_float_equal(d[2] - d[1], bias_m, 0.02);
	bench_close(&b);
}

static int order_log[8];
static int order_n;

static void order_ev(void *obj, uint64_t arg, int64_t t)
{
	(void)obj;
	(void)t;
	order_log[order_n++] = (int)arg;
}

static void test_scheduler_runs_in_time_then_scheduling_order(void **state)
{
	(void)state;
	struct sim_sched s;
	struct sim_rng a, c;

	order_n = 0;
	assert_int_equal(sim_sched_init(&s), 0);
	assert_int_equal(sim_sched_at(&s, 300, order_ev, NULL, 3), 0);
	assert_int_equal(sim_sched_at(&s, 100, order_ev, NULL, 1), 0);
	assert_int_equal(sim_sched_at(&s, 300, order_ev, NULL, 4), 0);
	assert_int_equal(sim_sched_at(&s, 200, order_ev, NULL, 2), 0);
	assert_int_equal(sim_sched_at(&s, 900, order_ev, NULL, 9), 0);
	sim_sched_run_until(&s, 500);
	assert_int_equal(order_n, 4);
	for (int i = 0; i < 4; i++) {
		assert_int_equal(order_log[i], i + 1);
	}
	assert_int_equal(s.now_ps, 500);
	sim_sched_free(&s);
	sim_rng_seed(&a, 42);
	sim_rng_seed(&c, 42);
	for (int i = 0; i < 100; i++) {
		assert_int_equal(sim_rng_u64(&a), sim_rng_u64(&c));
	}
	double sum = 0, sum2 = 0;

	for (int i = 0; i < 20000; i++) {
		double z = sim_rng_normal(&a);

		sum += z;
		sum2 += z * z;
	}
	assert_float_equal(sum / 20000, 0.0, 0.03);
	assert_float_equal(sum2 / 20000, 1.0, 0.05);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(
			test_rx_timestamp_is_tx_timestamp_plus_flight_time_plus_level_bias),
		cmocka_unit_test(test_carrier_integrator_reports_the_crystal_offset),
		cmocka_unit_test(test_overlapping_frames_collide_unless_one_is_much_stronger),
		cmocka_unit_test(test_receiver_stays_deaf_after_an_error_until_it_is_reset),
		cmocka_unit_test(test_without_lde_microcode_every_reception_is_lde_error),
		cmocka_unit_test(test_mistuned_receiver_loses_frames),
		cmocka_unit_test(test_access_rules_time_wrap_and_brownout),
		cmocka_unit_test(test_otp_reads_need_the_xti_clock),
		cmocka_unit_test(test_world_positions_and_nlos_hook_change_the_flight_time),
		cmocka_unit_test(test_scheduler_runs_in_time_then_scheduling_order),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
