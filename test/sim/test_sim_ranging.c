/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The "must show" list, as tests: the real firmware (node + driver + TWR core) on
 * simulated DW1000s. Each test prints the numbers it checks, so `ctest -V` is the report.
 * Portable: runs natively (ASan + UBSan) and as ARMv6 code under qemu.
 */
#include <errno.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "sim_ranging.h"

static double single_tag_rate;

static void base(struct sim_ranging_opts *o)
{
	sim_ranging_opts_default(o);
	o->beacons = 5;
	o->tags = 1;
	o->dmin_m = 1.0;
	o->dmax_m = 30.0;
	o->ppm = 20.0;
	o->log_level = 0;
}

static void show(const char *what, const struct sim_ranging_result *r)
{
	printf("%s: ranges %llu, %.1f /s per tag, bias %.4f m, std %.4f m (model %.4f), p95 %.4f "
	       "m, "
	       "success %.4f, collisions %llu, sstwr bias %.3f m, bad %llu\n",
	       what, (unsigned long long)r->ranges, r->ranges_per_s_per_tag, r->bias_m, r->std_m,
	       r->model_std_m, r->p95_abs_m, r->success_rate, (unsigned long long)r->collisions,
	       r->sstwr_bias_m, (unsigned long long)r->bad_ranges);
}

static void test_no_noise_ranges_are_right_to_the_tick(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result r;

	base(&o);
	o.noise = false;
	o.seconds = 5.0;
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("no noise, 5 beacons 1-30 m, +-20 ppm", &r);
	assert_true(r.ranges > 1000);
	assert_true(fabs(r.bias_m) < 0.01);
	assert_true(r.std_m < 0.01);
	assert_true(r.sstwr_bias_m > 1.0); /* the simulator really models the clock offset */
	assert_int_equal(r.model_violations, 0);
	assert_int_equal(r.bad_ranges, 0);
}

static void test_noise_is_what_the_channel_was_given(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result r;

	base(&o);
	o.seconds = 10.0;
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("noise 0.05 m, 5 beacons 1-30 m, +-20 ppm", &r);
	assert_true(fabs(r.std_m - r.model_std_m) < 0.1 * r.model_std_m);
	assert_true(fabs(r.bias_m) < 0.01);
	assert_true(r.sstwr_bias_m > 1.0);
}

static void test_one_tag_at_6m8_with_128_preamble_makes_100_ranges_per_second(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result r;

	base(&o);
	o.seconds = 5.0;
	assert_int_equal(o.radio.data_rate_kbps, 6800);
	assert_int_equal(o.radio.preamble_len, 128);
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("one tag, 6.8 Mb/s, 128 symbols", &r);
	printf("  airtime of one exchange %.1f us -> airtime limit %.0f ranges/s; achieved %.1f "
	       "(%.0f %%), POLL to FINAL %.1f us\n",
	       r.airtime_us, r.airtime_limit_ranges_per_s, r.ranges_per_s_per_tag,
	       100.0 * r.ranges_per_s_per_tag / r.airtime_limit_ranges_per_s, r.poll_to_final_us);
	assert_true(r.ranges_per_s_per_tag >= 100.0);
	single_tag_rate = r.ranges_per_s_per_tag;
}

static void test_four_tags_share_the_channel_without_collisions(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result r;

	base(&o);
	o.tags = 4;
	o.seconds = 8.0;
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("four tags, TDMA 4 x 40 ms", &r);
	assert_int_equal(r.collisions, 0);
	assert_true(single_tag_rate > 0.0);
	for (unsigned i = 0; i < 4; i++) {
		double share = r.tag[i].ranges_per_s / (single_tag_rate / 4.0);

		printf("  tag %u: %.1f ranges/s = %.1f %% of a quarter of one tag's %.1f\n",
		       r.tag[i].id, r.tag[i].ranges_per_s, 100.0 * share, single_tag_rate);
		assert_true(share >= 0.90);
	}
}

static void test_spi_failure_is_an_error_never_a_wrong_range(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result r;

	base(&o);
	o.seconds = 4.0;
	o.fail_spi_node = 5; /* the tag */
	o.fail_spi_t = 1.0;
	o.fail_spi_count = 1;
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("tag: one SPI transfer fails at 1 s", &r);
	assert_int_equal(r.spi.spi_errors_seen, 1);
	assert_int_equal(r.bad_ranges, 0);
	/* Five in a row: the node takes the chip down and brings it back. */
	o.fail_spi_count = 5;
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("tag: five SPI transfers fail at 1 s", &r);
	printf("  spi errors %u, re-inits %u\n", r.spi.spi_errors_seen, r.spi.reinits);
	assert_true(r.spi.spi_errors_seen >= 3);
	assert_true(r.spi.reinits >= 1);
	assert_int_equal(r.bad_ranges, 0);
	assert_true(r.ranges > 1000);
}

static void test_brownout_is_detected_and_ranging_resumes_within_a_second(void **state)
{
	(void)state;
	const int nodes[] = {2, 5}; /* a beacon, the tag */

	for (size_t i = 0; i < 2; i++) {
		struct sim_ranging_opts o;
		struct sim_ranging_result r;

		base(&o);
		o.seconds = 4.0;
		o.brownout_node = nodes[i];
		o.brownout_t = 2.0;
		assert_int_equal(sim_ranging_run(&o, &r), 0);
		show(i == 0 ? "beacon 3 browns out at 2 s" : "tag browns out at 2 s", &r);
		printf("  detected after %.1f ms, re-initialized after %.1f ms, first range after "
		       "%.1f ms, %llu ranges after\n",
		       1e3 * r.brownout.detect_s, 1e3 * r.brownout.reinit_s,
		       1e3 * r.brownout.resume_s, (unsigned long long)r.brownout.ranges_after);
		assert_int_equal(r.brownout.resets_detected, 1);
		assert_true(r.brownout.reinit_s >= 0.0 && r.brownout.reinit_s < 1.0);
		assert_true(r.brownout.resume_s >= 0.0 && r.brownout.resume_s < 1.0);
		assert_true(r.brownout.ranges_after > 100);
		assert_int_equal(r.bad_ranges, 0);
	}
}

static void test_rx_errors_never_wedge_the_receiver(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result r;

	base(&o);
	o.seconds = 4.0;
	o.rx_error_rate_hz = 300.0; /* on every chip, while it listens */
	o.rx_error_prob = 0.05;     /* and 5 % of good receptions */
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("spurious RX errors (300 /s while listening, 5 % of frames)", &r);
	printf("  injected %llu, driver saw %llu RX errors, %llu timeouts\n",
	       (unsigned long long)r.rx_errors_injected, (unsigned long long)r.rx_errors,
	       (unsigned long long)r.rx_timeouts);
	assert_true(r.rx_errors_injected > 1000);
	assert_true(r.ranges_per_s_per_tag > 100.0);
	assert_int_equal(r.bad_ranges, 0);
	/* Late delayed TX, injected on a beacon: refused, recovered, counted. */
	base(&o);
	o.seconds = 3.0;
	o.late_node = 0;
	o.late_t = 1.0;
	o.late_count = 5;
	assert_int_equal(sim_ranging_run(&o, &r), 0);
	show("beacon 1: five late delayed TX at 1 s", &r);
	assert_int_equal(r.tx_late, 5);
	assert_int_equal(r.bad_ranges, 0);
}

static void test_ranging_works_on_channels_2_and_5_at_every_data_rate(void **state)
{
	(void)state;
	static const struct {
		struct dw1000_radio r;
		double seconds;
	} cases[] = {
		{{.channel = 5,
		  .prf_mhz = 64,
		  .preamble_len = 128,
		  .preamble_code = 9,
		  .data_rate_kbps = 6800},
		 1.0},
		{{.channel = 2,
		  .prf_mhz = 64,
		  .preamble_len = 64,
		  .preamble_code = 10,
		  .data_rate_kbps = 6800},
		 1.0},
		{{.channel = 5,
		  .prf_mhz = 16,
		  .preamble_len = 256,
		  .preamble_code = 3,
		  .data_rate_kbps = 850},
		 1.0},
		{{.channel = 2,
		  .prf_mhz = 16,
		  .preamble_len = 1024,
		  .preamble_code = 4,
		  .data_rate_kbps = 110},
		 2.0},
	};

	for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++) {
		struct sim_ranging_opts o;
		struct sim_ranging_result r;
		char what[96];

		base(&o);
		o.noise = false;
		o.radio = cases[i].r;
		o.seconds = cases[i].seconds;
		assert_int_equal(sim_ranging_run(&o, &r), 0);
		snprintf(what, sizeof(what), "channel %u, %u MHz, %u symbols, %u kb/s",
			 o.radio.channel, o.radio.prf_mhz, o.radio.preamble_len,
			 o.radio.data_rate_kbps);
		show(what, &r);
		assert_true(r.ranges > 50);
		assert_true(fabs(r.bias_m) < 0.05);
		assert_true(r.success_rate > 0.95);
		assert_int_equal(r.model_violations, 0);
	}
}

/* twr.gap_us: the tag pauses that long after each exchange, so the period of one range grows
 * by exactly the gap (a bug once made a tag with a gap never range again). */
static void test_a_gap_between_exchanges_adds_to_the_period(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result r0, r;

	base(&o);
	o.seconds = 3.0;
	assert_int_equal(sim_ranging_run(&o, &r0), 0);
	const uint32_t gaps[] = {1000, 8000, 25000};

	for (size_t i = 0; i < sizeof(gaps) / sizeof(gaps[0]); i++) {
		o.gap_us = gaps[i];
		assert_int_equal(sim_ranging_run(&o, &r), 0);
		double want = 1.0 / r0.ranges_per_s_per_tag + gaps[i] * 1e-6;
		double got = 1.0 / r.ranges_per_s_per_tag;

		printf("  gap %u us: period %.3f ms, expected %.3f ms\n", gaps[i], got * 1e3,
		       want * 1e3);
		assert_true(fabs(got - want) < 0.02 * want);
		assert_true(r.success_rate > 0.99);
	}
}

static void test_same_seed_same_run(void **state)
{
	(void)state;
	struct sim_ranging_opts o;
	struct sim_ranging_result a, b;

	base(&o);
	o.seconds = 1.0;
	o.nlos_fraction = 0.4;
	assert_int_equal(sim_ranging_run(&o, &a), 0);
	assert_int_equal(sim_ranging_run(&o, &b), 0);
	assert_int_equal(a.ranges, b.ranges);
	assert_int_equal(a.events, b.events);
	assert_true(a.bias_m == b.bias_m && a.std_m == b.std_m);
	o.seed = 2;
	assert_int_equal(sim_ranging_run(&o, &b), 0);
	assert_true(a.std_m != b.std_m);
	/* NLOS links: positive bias, heavy tail. */
	assert_true(a.bias_m > 0.05);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_no_noise_ranges_are_right_to_the_tick),
		cmocka_unit_test(test_noise_is_what_the_channel_was_given),
		cmocka_unit_test(test_one_tag_at_6m8_with_128_preamble_makes_100_ranges_per_second),
		cmocka_unit_test(test_four_tags_share_the_channel_without_collisions),
		cmocka_unit_test(test_spi_failure_is_an_error_never_a_wrong_range),
		cmocka_unit_test(test_brownout_is_detected_and_ranging_resumes_within_a_second),
		cmocka_unit_test(test_rx_errors_never_wedge_the_receiver),
		cmocka_unit_test(test_ranging_works_on_channels_2_and_5_at_every_data_rate),
		cmocka_unit_test(test_a_gap_between_exchanges_adds_to_the_period),
		cmocka_unit_test(test_same_seed_same_run),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
