// SPDX-License-Identifier: BSD-3-Clause
// The particle filter's models and operations, each test run on both arithmetics (fixed point,
// the production one, and the double reference) with the tolerance each can promise.
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "../../cmocka.hpp"
#include "core/particle_filter.hpp"

using namespace lodestone;
using namespace lodestone::pf;

namespace
{

template <class T> struct Tol;
template <> struct Tol<FixedTraits> {
	static constexpr double pos = 0.002;   // [m]: Q21.10 steps and Q1.14 rotation
	static constexpr double angle = 0.002; // [rad]
};
template <> struct Tol<DoubleTraits> {
	static constexpr double pos = 1e-9;
	static constexpr double angle = 1e-9;
};

std::vector<RangeModel> one_range_model()
{
	return {RangeModel{}};
}

template <class T> ParticleFilter<T> make(std::size_t n, std::uint64_t seed = 7)
{
	return ParticleFilter<T>(n, seed, ProcessModel{}, one_range_model(), HeightModel{},
				 HeadingModel{});
}

double wrap(double a)
{
	return std::remainder(a, 2 * M_PI);
}

} // namespace

template <class T> static void test_motion_rotates_and_scales_the_vio_step(void **)
{
	auto pf = make<T>(1);
	const double th = 0.52, s = 1.05;
	pf.set(0, {1.0, 2.0, 1.2, th, s});
	pf.reset_weights();
	Motion m;
	m.dx = 0.5, m.dy = -0.2, m.dz = 0.1, m.dt = 0.1;
	pf.predict(m);
	pf.predict(m); // two steps accumulate in one epoch
	const ParticleD p = pf.get(0);
	const double ex = 1.0 + 2 * s * (std::cos(th) * 0.5 - std::sin(th) * -0.2);
	const double ey = 2.0 + 2 * s * (std::sin(th) * 0.5 + std::cos(th) * -0.2);
	expect_near(p.x, ex, Tol<T>::pos);
	expect_near(p.y, ey, Tol<T>::pos);
	expect_near(p.z, 1.4, Tol<T>::pos);
	expect_near(p.theta, th, Tol<T>::angle);
	expect_near(p.s, s, 2 * Tol<T>::angle);
}

template <class T> static void test_range_likelihood_follows_the_model_around_the_range(void **)
{
	const RangeModel rm;
	// |d ln L / de| of the mixture is at most the larger of its components' log-slopes
	auto log_slope = [&](double e) {
		const double core = std::fabs(e) / (rm.sigma_m * rm.sigma_m);
		const double nlos =
			std::fabs(e - rm.nlos_mean_m) / (rm.nlos_sigma_m * rm.nlos_sigma_m);
		return core > nlos ? core : nlos;
	};
	for (double r : {1.5, 5.0, 20.0}) {
		// particles on a line through a beacon at the floor's height, e = r - d from -1.2 m
		// (too far) to +3 m (too close, the NLOS tail), one at e = 0 as the reference
		std::vector<double> es;
		for (int ie = 0; - 1.2 + ie * 0.05 <= 3.0 + 1e-9; ie++) {
			const double e = -1.2 + ie * 0.05;
			if (r - e > 0.1) {
				es.push_back(e);
			}
		}
		es.push_back(0.0);
		const std::size_t n = es.size(), ref = n - 1;
		auto pf = make<T>(n);
		for (std::size_t i = 0; i < n; i++) {
			pf.set(i, {r - es[i], 0, 1.2, 0, 1});
		}
		pf.reset_weights();
		const double beacon[3] = {0, 0, 1.2};
		pf.predict_update(Motion{}, beacon, r, 0, false);
		for (std::size_t i = 0; i < ref; i++) {
			const double d = r - es[i];
			const double want = rm.density(es[i]) / rm.density(0);
			const double got = pf.weight(i) / pf.weight(ref);
			// fixed point: positions on the 1/1024 m grid; the squared-distance table's
			// cells (at most 2 span / K of d², i.e. half a cell of span / (2 K d) in d) and
			// its e lookup (half a unit); one Q0.16 step per factor
			const double hi = r + 1.5, lo = r > 4.5 ? r - 4.5 : 0;
			const double span = hi * hi - lo * lo;
			const double de = 1.0 / 1024 + span / (2.0 * FixedTraits::kD2Entries * d) +
					  0.5 / 1024;
			const double tol = T::fixed
						   ? want * (log_slope(es[i]) + log_slope(0)) * de +
							     2.0 / 65535
						   : 1e-9;
			if (std::fabs(got - want) > tol) {
				print_error("r %.1f e %.3f: got %.6f want %.6f tol %.6f\n", r,
					    es[i], got, want, tol);
			}
			expect_near(got, want, tol);
		}
	}
}

template <class T> static void test_height_prior_is_flat_in_the_band_and_falls_off_outside(void **)
{
	const HeightModel hm;
	const auto t = T::height_table(hm);
	auto f = [&](double z) {
		if constexpr (T::fixed) {
			return T::height_factor(
				       static_cast<std::int32_t>(fx::to_q10(z - hm.floor_z_m)), t) /
			       65535.0;
		} else {
			return T::height_factor(z - hm.floor_z_m, t);
		}
	};
	expect_near(f(1.0), 1.0, 1e-4);
	expect_near(f(0.75), 1.0, 1e-4);
	expect_near(f(1.75), 1.0, 1e-4);
	// two edge σ outside the band: exp(-2)
	expect_near(f(hm.max_m + 2 * hm.edge_sigma_m), std::exp(-2.0), 0.02);
	expect_near(f(hm.min_m - 2 * hm.edge_sigma_m), std::exp(-2.0), 0.02);
	assert_true(f(3.0) < 1e-3);
}

template <class T> static void test_heading_update_pulls_theta_across_the_wrap(void **)
{
	for (double meas : {M_PI - 0.02, -M_PI + 0.02}) {
		const std::size_t n = 4000;
		auto pf = make<T>(n, 11);
		for (std::size_t i = 0; i < n; i++) {
			pf.set(i, {0, 0, 1.2, -M_PI + 2 * M_PI * (static_cast<double>(i) + 0.5) / n,
				   1});
		}
		pf.reset_weights();
		pf.update_heading(meas, 5 * M_PI / 180);
		const double got = pf.stats().theta();
		expect_near(std::fabs(wrap(got - meas)), 0, 0.5 * M_PI / 180);
	}
}

template <class T> static void test_systematic_counts_sum_to_n_and_track_the_weights(void **)
{
	using W = typename T::wt_t;
	Rng rng(3);
	for (int trial = 0; trial < 50; trial++) {
		const std::size_t n = 1 + rng.next() % 3000;
		std::vector<W> w(n);
		double tot = 0;
		for (auto &x : w) {
			// zeros, small and large weights; the integer total stays below 2^32
			const std::uint32_t r = rng.next();
			x = static_cast<W>((r & 3) == 0 ? 0 : (r >> 12) % (1u << 20));
			tot += static_cast<double>(x);
		}
		if (tot == 0) {
			w[0] = 1, tot = 1;
		}
		const std::vector<W> before = w;
		systematic_counts(w.data(), sizeof(W), n, rng.next());
		double sum = 0;
		for (std::size_t i = 0; i < n; i++) {
			sum += static_cast<double>(w[i]);
			const double expect =
				static_cast<double>(n) * static_cast<double>(before[i]) / tot;
			assert_true(std::fabs(static_cast<double>(w[i]) - expect) < 1.0 + 1e-9);
		}
		assert_true(sum == static_cast<double>(n));
	}
}

template <class T> static void test_weights_have_an_exact_total_after_every_operation(void **)
{
	const std::size_t n = 3000;
	auto pf = make<T>(n, 5);
	Rng rng(9);
	for (std::size_t i = 0; i < n; i++) {
		pf.set(i,
		       {rng.uniform() * 6 - 3, rng.uniform() * 6 - 3, 1.2, rng.uniform() * 6, 1});
	}
	pf.reset_weights();
	const double beacon[3] = {2, 1, 2.5};
	for (int k = 0; k < 20; k++) {
		Motion m;
		m.dx = 0.05, m.dt = 0.1;
		pf.predict_update(m, beacon, 2.0 + 0.1 * k, 0, (k & 1) != 0);
		const auto &st = pf.stats();
		// the statistics' total is the exact sum of the stored weights
		assert_true(st.w_sum == static_cast<double>(pf.total()));
		if (pf.ess_fraction() < 0.5) {
			pf.resample(0.5);
			if constexpr (T::fixed) {
				assert_true(pf.total() == std::uint64_t{0xFFFFFFFFu / n} * n);
			} else {
				expect_near(pf.total(), 1.0, 1e-12);
			}
		}
	}
}

// A cloud around (3, −1) at hand height, weighed by one range of 3.3 m from a beacon at
// (0, 0, 2.5): the ring it selects leaves part of the cloud to resample.
template <class T> static void weigh_a_cloud_by_one_range(ParticleFilter<T> &pf, std::uint64_t seed)
{
	Rng rng(seed);
	for (std::size_t i = 0; i < pf.size(); i++) {
		pf.set(i, {rng.gauss() * 0.5 + 3, rng.gauss() * 0.5 - 1, 1.2 + 0.1 * rng.gauss(),
			   0.3 + 0.1 * rng.gauss(), 1});
	}
	pf.reset_weights();
	const double beacon[3] = {0, 0, 2.5};
	pf.predict_update(Motion{}, beacon, 3.3, 0, false);
}

template <class T> static void test_resampling_keeps_the_weighted_mean(void **)
{
	const std::size_t n = 10000;
	auto pf = make<T>(n, 21);
	weigh_a_cloud_by_one_range(pf, 4);
	// exact weighted means over every particle (the filter's own statistics subsample)
	auto means = [&](double &mx, double &my, double &th) {
		double sx = 0, sy = 0, sc = 0, ss = 0;
		for (std::size_t i = 0; i < n; i++) {
			const ParticleD p = pf.get(i);
			const double w = pf.weight(i);
			sx += w * p.x, sy += w * p.y, sc += w * std::cos(p.theta),
				ss += w * std::sin(p.theta);
		}
		mx = sx, my = sy, th = std::atan2(ss, sc);
	};
	double bx, by, bt, ax, ay, at;
	means(bx, by, bt);
	pf.resample(0.5);
	means(ax, ay, at);
	// systematic resampling moves the means by far less than σ/sqrt(N) (3 mm, 1 mrad here);
	// the kernel adds zero-mean noise of the same order
	expect_near(ax, bx, 0.01);
	expect_near(ay, by, 0.01);
	expect_near(at, bt, 0.004);
	assert_true(pf.last_resample_distinct() > n / 10);
}

template <class T> static void test_resampling_copies_take_distinct_kernel_steps(void **)
{
	// Resampling's copies take the kernel's steps from a codebook in turn: every copy of a
	// parent gets its own step (no two particles alike afterwards), and the steps have the
	// kernel's size, h times the weighted cloud's spread (regularized PF, Musso et al. 2001):
	// the copies add h² of that variance, and the book is centred, so nothing else changes.
	const std::size_t n = 10000;
	const double h = 0.5;
	auto pf = make<T>(n, 33);
	weigh_a_cloud_by_one_range(pf, 8);
	double sw = 0, mx = 0, my = 0;
	for (std::size_t i = 0; i < n; i++) {
		const ParticleD p = pf.get(i);
		const double w = pf.weight(i);
		sw += w, mx += w * p.x, my += w * p.y;
	}
	mx /= sw, my /= sw;
	double vw = 0; // weighted variance of x + y
	for (std::size_t i = 0; i < n; i++) {
		const ParticleD p = pf.get(i);
		vw += pf.weight(i) * ((p.x - mx) * (p.x - mx) + (p.y - my) * (p.y - my));
	}
	vw /= sw;
	pf.resample(h);
	const std::size_t distinct = pf.last_resample_distinct();
	assert_true(distinct > 100 && distinct < n / 2); // most slots are copies
	std::vector<std::array<double, 3>> st(n);
	double ax = 0, ay = 0;
	for (std::size_t i = 0; i < n; i++) {
		const ParticleD p = pf.get(i);
		st[i] = {p.x, p.y, p.theta};
		ax += p.x / static_cast<double>(n), ay += p.y / static_cast<double>(n);
	}
	double va = 0;
	for (const auto &q : st) {
		va += ((q[0] - ax) * (q[0] - ax) + (q[1] - ay) * (q[1] - ay)) /
		      static_cast<double>(n);
	}
	std::sort(st.begin(), st.end());
	assert_true(std::adjacent_find(st.begin(), st.end()) == st.end());
	const double copies = 1.0 - static_cast<double>(distinct) / static_cast<double>(n);
	const double expect = vw * (1 + copies * h * h);
	print_message("distinct %zu, spread %.4f m² before, %.4f after, %.4f expected\n", distinct,
		      vw, va, expect);
	assert_true(va > 0.85 * expect && va < 1.15 * expect);
}

template <class T>
static void test_heading_spread_is_the_headings_alone_whatever_the_scales(void **)
{
	// Particles carry s (cos θ, sin θ): the heading's spread must not read the scales'.
	const std::size_t n = 10000;
	auto pf = make<T>(n, 5);
	Rng rng(9);
	const double sigma = 0.05; // [rad]
	for (std::size_t i = 0; i < n; i++) {
		pf.set(i, {rng.gauss() * 0.3, rng.gauss() * 0.3, 1.2, 0.3 + sigma * rng.gauss(),
			   1.02 + 0.03 * rng.gauss()});
	}
	pf.reset_weights();
	// the circular σ of a wrapped normal is its σ; the spread comes from a sample of the cloud
	// (every 64th particle: ~6% relative error in σ)
	expect_near(pf.refresh_spread().theta_sigma(), sigma, 0.2 * sigma);
	// one heading, scales 3% apart: no spread (a scale mean off by 0.3% alone would read as
	// 4.4°, or, too high, as none)
	for (std::size_t i = 0; i < n; i++) {
		pf.set(i,
		       {rng.gauss() * 0.3, rng.gauss() * 0.3, 1.2, 0.3, 1.02 + 0.03 * rng.gauss()});
	}
	pf.reset_weights();
	assert_true(pf.refresh_spread().theta_sigma() < 2e-3);
	// and a range update, which reweighs the scales with the positions, does not change it
	const double beacon[3] = {0, 0, 2.5};
	pf.predict_update(Motion{}, beacon, 1.4, 0, false);
	assert_true(pf.stats().theta_sigma() < 2e-3);
	assert_true(pf.refresh_spread().theta_sigma() < 2e-3);
}

// (a template name cannot be parenthesized)
// NOLINTNEXTLINE(bugprone-macro-parentheses)
#define BOTH(name) cmocka_unit_test(name<FixedTraits>), cmocka_unit_test(name<DoubleTraits>)

int main(void)
{
	const struct CMUnitTest tests[] = {
		BOTH(test_motion_rotates_and_scales_the_vio_step),
		BOTH(test_range_likelihood_follows_the_model_around_the_range),
		BOTH(test_height_prior_is_flat_in_the_band_and_falls_off_outside),
		BOTH(test_heading_update_pulls_theta_across_the_wrap),
		BOTH(test_systematic_counts_sum_to_n_and_track_the_weights),
		BOTH(test_weights_have_an_exact_total_after_every_operation),
		BOTH(test_resampling_keeps_the_weighted_mean),
		BOTH(test_resampling_copies_take_distinct_kernel_steps),
		BOTH(test_heading_spread_is_the_headings_alone_whatever_the_scales),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
