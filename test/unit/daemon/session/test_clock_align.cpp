// SPDX-License-Identifier: BSD-3-Clause
//
// ClockAlign: ranges put on the phone's clock from stream order alone. Inputs are built from a
// known clock relation (tag = p·(1 + drift) + offset) and a relay latency, as a tag relaying
// over BLE produces them; the estimate must recover the relation within the relay latency.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "session/clock_align.hpp"
#include "cmocka_cpp.hpp"

using lodestone::session::ClockAlign;

namespace
{

// A phone streaming VIO at 60 Hz and relaying ranges at 50/s that were measured `latency_us`
// before they reached it. Returns the worst |p̂ − p| after `warmup` ranges.
std::int64_t run(ClockAlign &a, double offset_s, double drift, std::int64_t latency_us,
		 double seconds, int warmup, std::int64_t *worst_early = nullptr,
		 double start_s = 0)
{
	std::int64_t worst = 0, early = 0;
	const std::uint64_t t0 =
		1'700'000'000'000'000ull + static_cast<std::uint64_t>(start_s * 1e6);
	std::uint64_t next_vio = t0, next_range = t0 + 3'000;
	int n = 0;
	while (next_range < t0 + static_cast<std::uint64_t>(seconds * 1e6)) {
		const std::uint64_t arrive = next_range + static_cast<std::uint64_t>(latency_us);
		if (next_vio <= arrive) {
			a.on_phone_time(next_vio);
			next_vio += 16'667;
			continue;
		}
		const double p_s = static_cast<double>(next_range) / 1e6;
		const auto tag = static_cast<std::uint64_t>(
			std::llround((p_s * (1.0 + drift) + offset_s) * 1e6));
		std::int64_t est = 0;
		assert_true(a.to_phone(tag, est));
		const std::int64_t err = std::llabs(est - static_cast<std::int64_t>(next_range));
		if (n++ >= warmup) {
			worst = err > worst ? err : worst;
		} else {
			early = err > early ? err : early;
		}
		next_range += 20'000;
	}
	if (worst_early) {
		*worst_early = early;
	}
	return worst;
}

void test_a_range_before_any_phone_time_cannot_be_placed(void **)
{
	ClockAlign a;
	std::int64_t p = 0;
	assert_false(a.to_phone(123, p));
	a.on_phone_time(1000);
	assert_true(a.to_phone(5000, p));
}

void test_shared_clock_places_each_range_between_its_neighbours(void **)
{
	// A recorded trace stamps ranges on the phone's clock: p̂ must stay in [p_prev, tag].
	ClockAlign a;
	a.on_phone_time(1'000'000);
	std::int64_t p = 0;
	assert_true(a.to_phone(1'004'000, p));
	assert_int_equal(p, 1'000'000);
	a.on_phone_time(1'016'667);
	assert_true(a.to_phone(1'017'000, p)); // 333 µs after its VIO: the window's best gap
	assert_int_equal(p, 1'016'667);
	a.on_phone_time(1'033'334);
	assert_true(a.to_phone(1'040'000, p));
	assert_true(p >= 1'033'334 && p <= 1'040'000);
}

void test_constant_offset_is_recovered_within_the_vio_period(void **)
{
	// No latency: a range arrives at most one VIO period (16.7 ms) after a phone sample.
	ClockAlign a;
	const std::int64_t worst = run(a, 3.7, 0.0, 0, 30, 60);
	assert_true(worst <= 17'000);
}

void test_known_relay_latency_is_taken_out(void **)
{
	ClockAlign with(20'000), without(0);
	const std::int64_t w = run(with, -120.0, 0.0, 20'000, 30, 60);
	const std::int64_t wo = run(without, -120.0, 0.0, 20'000, 30, 60);
	assert_true(w <= 17'000);
	assert_true(wo > w); // ignoring the latency places ranges up to ℓ late
}

void test_crystal_drift_is_followed(void **)
{
	// 20 ppm for 10 minutes is 12 ms of drift; the window (256 ranges, 5 s) follows it.
	ClockAlign a;
	const std::int64_t worst = run(a, 50.0, 20e-6, 0, 600, 300);
	assert_true(worst <= 17'000 + 200);
}

void test_a_tag_reboot_starts_a_new_window(void **)
{
	ClockAlign a;
	(void)run(a, 1000.0, 0.0, 0, 5, 0);
	assert_int_equal(a.resets(), 0);
	// the tag restarts its clock near zero: one reset, then the new relation holds
	std::int64_t early = 0;
	const std::int64_t worst = run(a, -1'700'000'000.0 + 2.0, 0.0, 0, 10, 5, &early, 6);
	assert_int_equal(a.resets(), 1);
	assert_true(worst <= 17'000);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_a_range_before_any_phone_time_cannot_be_placed),
		cmocka_unit_test(test_shared_clock_places_each_range_between_its_neighbours),
		cmocka_unit_test(test_constant_offset_is_recovered_within_the_vio_period),
		cmocka_unit_test(test_known_relay_latency_is_taken_out),
		cmocka_unit_test(test_crystal_drift_is_followed),
		cmocka_unit_test(test_a_tag_reboot_starts_a_new_window),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
