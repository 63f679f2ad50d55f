// SPDX-License-Identifier: BSD-3-Clause
// Two fidelities, one scenario: the radio level (the real firmware on simulated DW1000s, the
// walkers' tags moving through the floor plan) and the measurement level (ranges drawn from the
// model fitted to it) give the same range-error distributions on the same walks.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "../unit/cmocka.hpp"
#include "radio.hpp"
#include "world.hpp"

using namespace lodestone::world;

namespace
{

struct Errors {
	std::vector<double> los, nlos;
	double rate = 0, hint_los = 0, hint_nlos = 0;
};

Errors errors(const std::vector<std::vector<RangeSample>> &v, double bias, double seconds)
{
	Errors e;
	double n = 0;
	for (const auto &r : v) {
		for (const auto &x : r) {
			if (x.range_m < 0 || x.range_m > 30) {
				continue; // the measurement level's deliberate garbage
			}
			(x.nlos ? e.nlos : e.los).push_back(x.range_m - x.true_m - bias);
			(x.nlos ? e.hint_nlos : e.hint_los) += x.nlos_hint;
			n++;
		}
	}
	e.rate = n / seconds / static_cast<double>(v.size());
	e.hint_los /= static_cast<double>(std::max<std::size_t>(1, e.los.size()));
	e.hint_nlos /= static_cast<double>(std::max<std::size_t>(1, e.nlos.size()));
	return e;
}

// Two-sample Kolmogorov-Smirnov statistic.
double ks(std::vector<double> a, std::vector<double> b)
{
	std::sort(a.begin(), a.end());
	std::sort(b.begin(), b.end());
	std::size_t i = 0, j = 0;
	double d = 0;
	while (i < a.size() && j < b.size()) {
		const double x = std::min(a[i], b[j]);
		while (i < a.size() && a[i] <= x) {
			i++;
		}
		while (j < b.size() && b[j] <= x) {
			j++;
		}
		d = std::max(d, std::fabs(static_cast<double>(i) / static_cast<double>(a.size()) -
					  static_cast<double>(j) / static_cast<double>(b.size())));
	}
	return d;
}

void compare(const char *site, const char *kind, const std::vector<double> &radio,
	     const std::vector<double> &meas)
{
	if (radio.size() < 100 || meas.size() < 100) {
		fail_msg("%s %s: too few ranges (radio %zu, measurement %zu)", site, kind,
			 radio.size(), meas.size());
	}
	// quantiles agree within 2 cm or 15 %; the distributions within a KS distance that
	// two samples of this size from one distribution rarely exceed (p ~ 0.001)
	for (double q : {0.1, 0.25, 0.5, 0.75, 0.9}) {
		const double a = percentile(radio, q), b = percentile(meas, q);
		if (std::fabs(a - b) > std::max(0.02, 0.15 * std::fabs(a))) {
			fail_msg("%s %s: q%.0f radio %.4f m, measurement %.4f m", site, kind,
				 q * 100, a, b);
		}
	}
	const double n = static_cast<double>(radio.size()) * static_cast<double>(meas.size()) /
			 static_cast<double>(radio.size() + meas.size());
	const double d = ks(radio, meas), limit = 1.95 / std::sqrt(n);
	if (d > std::max(limit, 0.05)) {
		fail_msg("%s %s: KS distance %.3f > %.3f", site, kind, d, std::max(limit, 0.05));
	}
	std::fprintf(stderr, "%s %s: n %zu/%zu, median %.3f/%.3f m, p90 %.3f/%.3f m, KS %.3f\n",
		     site, kind, radio.size(), meas.size(), percentile(radio, 0.5),
		     percentile(meas, 0.5), percentile(radio, 0.9), percentile(meas, 0.9), d);
}

} // namespace

static void test_radio_and_measurement_levels_agree_on_range_errors(void **)
{
	const double seconds = 40;
	for (const char *name : {"cafe", "office"}) {
		const Scenario sc = load_scenario(find_scenario(name));
		World w(sc, 11);
		std::vector<Trajectory> walks;
		walks.reserve(3);
		for (int k = 0; k < 3; k++) {
			walks.emplace_back(w.walk(k, seconds));
		}
		std::vector<const Trajectory *> wp;
		std::vector<std::vector<RangeSample>> meas;
		for (int k = 0; k < 3; k++) {
			wp.push_back(&walks[static_cast<std::size_t>(k)]);
			meas.push_back(w.ranges(k, walks[static_cast<std::size_t>(k)], 0, seconds));
		}
		const auto radio = radio_ranges(w, wp, seconds, 11);
		const Errors r = errors(radio, sc.uwb.bias_m, seconds);
		const Errors m = errors(meas, sc.uwb.bias_m, seconds);
		compare(name, "LOS", r.los, m.los);
		compare(name, "NLOS", r.nlos, m.nlos);
		// the same exchange rate per tag (radio: firmware timing, collisions, losses)
		if (std::fabs(r.rate - m.rate) > 0.15 * m.rate) {
			fail_msg("%s: %.2f ranges/s per tag on the radio level, %.2f measured",
				 name, r.rate, m.rate);
		}
		// and the same NLOS indication from the receive powers (APS006)
		expect_near(r.hint_los, m.hint_los, 0.05);
		expect_near(r.hint_nlos, m.hint_nlos, 0.1);
	}
}

static void test_radio_level_refuses_more_beacons_than_a_tag_can_list(void **)
{
	const Scenario sc = load_scenario(find_scenario("large"));
	World w(sc, 1);
	const Trajectory t = w.walk(0, 5);
	try {
		(void)radio_ranges(w, {&t}, 5, 1);
		fail_msg("30 beacons accepted");
	} catch (const ScenarioError &e) {
		assert_non_null(std::strstr(e.what(), "TWR_MAX_BEACONS"));
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_radio_and_measurement_levels_agree_on_range_errors),
		cmocka_unit_test(test_radio_level_refuses_more_beacons_than_a_tag_can_list),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
