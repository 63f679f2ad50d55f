// SPDX-License-Identifier: BSD-3-Clause
// The fixed-point primitives against the mathematics they stand for.
#include <cmath>

#include "../../cmocka.hpp"
#include "core/fixed.hpp"
#include "core/rng.hpp"

using namespace lodestone;
namespace det = fx::det;

static void test_sin_cos_tables_match_the_functions_to_their_resolution(void **)
{
	for (int i = 0; i < 65536; i += 7) {
		const auto a = static_cast<fx::bam16>(i);
		const double rad = fx::from_bam(a);
		// one table step (2π/4096) of angle plus half an LSB of Q14
		const double tol = 2 * M_PI / 4096 + 0.5 / fx::kTrigOne;
		expect_near(fx::sin_q14(a) / double(fx::kTrigOne), std::sin(rad), tol);
		expect_near(fx::cos_q14(a) / double(fx::kTrigOne), std::cos(rad), tol);
	}
	assert_int_equal(fx::sin_q14(0), 0);
	assert_int_equal(fx::cos_q14(0), fx::kTrigOne);
	assert_int_equal(fx::sin_q14(0x4000), fx::kTrigOne); // 90°
}

static void test_binary_angles_wrap_around_the_circle(void **)
{
	assert_int_equal(fx::bam_diff(0x0001, 0xFFFF), 2);
	assert_int_equal(fx::bam_diff(0xFFFF, 0x0001), -2);
	assert_int_equal(fx::bam_diff(0x8000, 0x0000), -32768);
	assert_int_equal(fx::to_bam(M_PI / 2), 0x4000);
	assert_int_equal(fx::to_bam(-M_PI / 2), 0xC000);
	assert_int_equal(fx::to_bam(2 * M_PI + 0.1), fx::to_bam(0.1));
	expect_near(fx::from_bam(fx::to_bam(-3.0)), -3.0, M_PI / 32768);
}

static void test_rounding_takes_halves_away_from_zero(void **)
{
	assert_int_equal(fx::round_to_i64(2.5), 3);
	assert_int_equal(fx::round_to_i64(-2.5), -3);
	assert_int_equal(fx::round_to_i64(2.4999), 2);
	assert_int_equal(fx::to_q10(1.0), 1024);
	assert_int_equal(fx::to_q10(-0.0004), 0);
}

static void test_gaussian_table_is_a_symmetric_unit_normal(void **)
{
	const auto &g = fx::tables().gauss;
	double sum = 0, sum2 = 0;
	for (std::size_t i = 0; i < g.size(); i++) {
		assert_int_equal(g[i], -g[g.size() - 1 - i]); // exact symmetry: zero mean
		if (i > 0) {
			assert_true(g[i] >= g[i - 1]); // a quantile function increases
		}
		const double x = g[i] / double(fx::kGaussOne);
		sum += x;
		sum2 += x * x;
	}
	expect_near(sum, 0.0, 1e-9);
	// the variance of 4,096 mid-cell quantiles (tails cut at 3.5 σ) is just below 1
	expect_near(sum2 / g.size(), 1.0, 0.01);
	// the median cell and the quartiles sit where N(0, 1) has them
	expect_near(g[3072] / double(fx::kGaussOne), 0.6745, 0.002);
}

static void test_deterministic_functions_agree_with_libm(void **)
{
	for (int ix = 0; - 20 + ix * 0.37 <= 20; ix++) {
		const double x = -20 + ix * 0.37;
		double s = 0, c = 0;
		det::sincos(x, s, c);
		expect_near(s, std::sin(x), 1e-14);
		expect_near(c, std::cos(x), 1e-14);
		expect_near(det::exp(x), std::exp(x), 1e-14 * std::exp(x));
		if (x > 0) {
			expect_near(det::log(x), std::log(x), 1e-14);
			expect_near(det::sqrt(x), std::sqrt(x), 1e-14 * x);
		}
		for (int iy = 0; - 3 + iy * 1.1 <= 3; iy++) {
			const double y = -3 + iy * 1.1;
			expect_near(det::atan2(y, x), std::atan2(y, x), 1e-14);
		}
	}
	expect_near(det::atan2(0, -1), M_PI, 1e-15);
	assert_true(det::atan2(0, 0) == 0);
}

static void test_random_stream_is_reproducible_and_uniform(void **)
{
	Rng a(42), b(42), c(43);
	int differ = 0;
	double mean = 0;
	for (int i = 0; i < 100000; i++) {
		const std::uint32_t x = a.next();
		assert_int_equal(x, b.next());
		differ += x != c.next();
		mean += x / 4294967296.0;
	}
	assert_true(differ > 99000);
	expect_near(mean / 100000, 0.5, 0.005); // σ of the mean ≈ 0.0009
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_sin_cos_tables_match_the_functions_to_their_resolution),
		cmocka_unit_test(test_binary_angles_wrap_around_the_circle),
		cmocka_unit_test(test_rounding_takes_halves_away_from_zero),
		cmocka_unit_test(test_gaussian_table_is_a_symmetric_unit_normal),
		cmocka_unit_test(test_deterministic_functions_agree_with_libm),
		cmocka_unit_test(test_random_stream_is_reproducible_and_uniform),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
