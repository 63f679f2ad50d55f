/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Timestamp arithmetic and the DS-TWR formula, on timestamps built from physics: a known
 * distance / (c / 1.000293), known crystal offsets, known reply times, and counters that start
 * anywhere, including just before the 40-bit wrap.
 */
#include <errno.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "twr_time.h"

#define WRAP (UINT64_C(1) << 40)

static void test_diff_across_the_wrap_is_the_short_way_round(void **state)
{
	(void)state;
	assert_int_equal(twr_ts_diff(5, WRAP - 10), 15);
	assert_int_equal(twr_ts_diff(WRAP - 10, 5), -15);
	assert_int_equal(twr_ts_diff(123, 123), 0);
	/* Exactly half a period counts as positive; one tick more is negative. */
	assert_int_equal(twr_ts_diff(WRAP / 2, 0), (int64_t)(WRAP / 2));
	assert_int_equal(twr_ts_diff(WRAP / 2 + 1, 0), -(int64_t)(WRAP / 2 - 1));
	/* Only the low 40 bits of the inputs matter. */
	assert_int_equal(twr_ts_diff(WRAP + 7, 3), 4);
}

static void test_add_wraps_both_ways(void **state)
{
	(void)state;
	assert_int_equal(twr_ts_add(WRAP - 1, 2), 1);
	assert_int_equal(twr_ts_add(1, -2), WRAP - 1);
	assert_int_equal(twr_ts_add(0, -(int64_t)WRAP), 0);
	for (int64_t d = -1000; d <= 1000; d += 37) {
		uint64_t t = twr_ts_add(WRAP - 500, d);

		assert_int_equal(twr_ts_diff(t, WRAP - 500), d);
	}
}

static void test_delayed_tx_ignores_the_low_9_bits(void **state)
{
	(void)state;
	assert_int_equal(twr_ts_dx(0x1FF), 0);
	assert_int_equal(twr_ts_dx(0x200), 0x200);
	assert_int_equal(twr_ts_dx(0x12345678FFull), 0x1234567800ull);
	assert_int_equal(twr_ts_dx(0x1234567BFFull), 0x1234567A00ull);
	/* TX time = masked time + antenna delay, wrapping. */
	assert_int_equal(twr_ts_tx_time(WRAP - 1, 16436), (WRAP - 512 + 16436) % WRAP);
	assert_int_equal(twr_ts_tx_time(0x10001FF, 0), 0x1000000);
}

static void test_microseconds_and_ticks(void **state)
{
	(void)state;
	assert_int_equal(twr_us_to_ticks(10), 638976);
	assert_int_equal(twr_us_to_ticks(1), 63897);
	assert_int_equal(twr_ticks_to_us(638976), 10);
	assert_float_equal(TWR_TICK_M, 0.0046903, 1e-6);
	assert_int_equal(TWR_TICKS_PER_S, 63897600000);
}

struct clock {
	double epoch_ticks; /* counter value at t = 0 */
	double ppm;
};

static uint64_t read_clock(const struct clock *c, double t_s)
{
	double ticks = c->epoch_ticks + t_s * 63897600000.0 * (1.0 + c->ppm * 1e-6);

	return (uint64_t)llround(ticks) % WRAP;
}

/* One exchange: POLL at true time 0; beacon replies Db later (its clock), tag Da later. */
static void exchange(double d_m, const struct clock *tag, const struct clock *bcn, double db_s,
		     double da_s, struct twr_timestamps *ts)
{
	const double tof = d_m / TWR_C_AIR_M_PER_S;
	/* Reply times are set by the devices' own clocks, so in true time they stretch. */
	const double db_true = db_s / (1.0 + bcn->ppm * 1e-6);
	const double da_true = da_s / (1.0 + tag->ppm * 1e-6);

	ts->poll_tx = read_clock(tag, 0.0);
	ts->poll_rx = read_clock(bcn, tof);
	ts->resp_tx = read_clock(bcn, tof + db_true);
	ts->resp_rx = read_clock(tag, 2 * tof + db_true);
	ts->final_tx = read_clock(tag, 2 * tof + db_true + da_true);
	ts->final_rx = read_clock(bcn, 3 * tof + db_true + da_true);
}

static void test_ds_twr_gives_the_true_range_whatever_the_clocks_and_wraps(void **state)
{
	(void)state;
	const double dists[] = {0.3, 1.0, 7.5, 30.0, 150.0};
	const double ppms[][2] = {{20, -20}, {-20, 20}, {0, 0}, {40, 0}, {-3, 17}};
	const double replies[][2] = {{300e-6, 300e-6}, {300e-6, 3e-3}, {5e-3, 250e-6}};
	const double epochs[] = {0.0, (double)WRAP - 5000.0, (double)WRAP - 30000000.0, 1e11};

	for (size_t a = 0; a < 5; a++) {
		for (size_t b = 0; b < 5; b++) {
			for (size_t c = 0; c < 3; c++) {
				for (size_t e = 0; e < 4; e++) {
					struct clock tag = {epochs[e], ppms[b][0]};
					struct clock bcn = {epochs[3 - e], ppms[b][1]};
					struct twr_timestamps ts;
					double tof;

					exchange(dists[a], &tag, &bcn, replies[c][0], replies[c][1],
						 &ts);
					assert_int_equal(twr_ds_tof(&ts, &tof), 0);
					/* Integer timestamps: each rounded by half a tick at most. */
					assert_float_equal(tof * TWR_TICK_M, dists[a], 0.005);
				}
			}
		}
	}
}

static void test_single_sided_error_is_reply_time_times_clock_offset(void **state)
{
	(void)state;
	struct clock tag = {1e9, 20.0}, bcn = {WRAP - 1e6, -20.0};
	struct twr_timestamps ts;
	double ss, ds;

	exchange(10.0, &tag, &bcn, 300e-6, 300e-6, &ts);
	assert_int_equal(twr_ss_tof(&ts, &ss), 0);
	assert_int_equal(twr_ds_tof(&ts, &ds), 0);
	/* (Ra - Db) / 2 with Ra counted 40 ppm fast relative to Db: error ~ Db * 40e-6 / 2 * c. */
	const double expect = 300e-6 * 40e-6 / 2.0 * TWR_C_AIR_M_PER_S;

	assert_float_equal(ss * TWR_TICK_M - 10.0, expect, 0.01);
	assert_true(ss * TWR_TICK_M - 10.0 > 1.0);
	assert_float_equal(ds * TWR_TICK_M, 10.0, 0.005);
}

static void test_impossible_intervals_are_erange(void **state)
{
	(void)state;
	struct twr_timestamps ts = {100, 200, 300, 1000, 1100, 1200};
	double tof;

	assert_int_equal(twr_ds_tof(&ts, &tof), 0);
	ts.resp_rx = ts.poll_tx; /* Ra = 0 */
	assert_int_equal(twr_ds_tof(&ts, &tof), -ERANGE);
	assert_int_equal(twr_ss_tof(&ts, &tof), -ERANGE);
	ts.resp_rx = 200;
	ts.final_rx = ts.resp_tx + (UINT64_C(1) << 32); /* Rb ~ 67 ms: not one exchange */
	assert_int_equal(twr_ds_tof(&ts, &tof), -ERANGE);
	ts.final_rx = 1000; /* Rb negative */
	assert_int_equal(twr_ds_tof(&ts, &tof), -ERANGE);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_diff_across_the_wrap_is_the_short_way_round),
		cmocka_unit_test(test_add_wraps_both_ways),
		cmocka_unit_test(test_delayed_tx_ignores_the_low_9_bits),
		cmocka_unit_test(test_microseconds_and_ticks),
		cmocka_unit_test(test_ds_twr_gives_the_true_range_whatever_the_clocks_and_wraps),
		cmocka_unit_test(test_single_sided_error_is_reply_time_times_clock_offset),
		cmocka_unit_test(test_impossible_intervals_are_erange),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
