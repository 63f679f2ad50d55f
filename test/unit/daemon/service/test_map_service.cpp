// SPDX-License-Identifier: BSD-3-Clause
//
// The device calibrations a gateway's map publishes (merge_calibrations): its own fits and the
// other gateways', one per device and calibration state, averaged by observations, unless their
// residuals differ by more than the match radius: then the newer holds.
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include <unistd.h>

#include "service/map_service.hpp"
#include "service/store_writer.hpp"
#include "store/store.hpp"
#include "../session/cmocka_cpp.hpp"

using namespace lodestone;
using namespace lodestone::service;

namespace
{

DeviceCalibration cal(const char *device, double pbx, double bx, double n)
{
	DeviceCalibration c;
	c.device = device;
	c.platform_bias[0] = pbx, c.platform_bias[1] = -18, c.platform_bias[2] = 24;
	c.hard_iron[0] = bx, c.hard_iron[1] = -1.5, c.hard_iron[2] = 1;
	c.observations = n;
	return c;
}

DeviceCalibration at(DeviceCalibration c, std::uint64_t since)
{
	c.since_us = since;
	return c;
}

void test_one_state_of_one_device_is_averaged_across_gateways_by_observations(void **)
{
	const std::vector<DeviceCalibration> own = {cal("phone-a", 31, 2.0, 3000)};
	std::map<std::pair<std::string, std::string>, session::CalibrationState> remote;
	auto &r = remote[{"gw1", "phone-a"}];
	r.gateway = "gw1", r.device = "phone-a";
	r.slots = {cal("phone-a", 33, 3.0, 1000),  // 2 uT from the own one's platform bias: the
						   // same state
		   cal("phone-a", 50, -4.0, 500)}; // 19 uT away: another state
	auto &o = remote[{"gw2", "phone-b"}];
	o.gateway = "gw2", o.device = "phone-b";
	o.slots = {cal("phone-b", 31, 9.0, 800)}; // the same platform bias, but another device
	const auto m = merge_calibrations(own, remote, 5.0);
	assert_int_equal(m.size(), 3);
	assert_string_equal(m[0].device.c_str(), "phone-a");
	// (3000 * 2.0 + 1000 * 3.0) / 4000, and the platform bias likewise
	assert_true(std::fabs(m[0].hard_iron[0] - 2.25) < 1e-12);
	assert_true(std::fabs(m[0].platform_bias[0] - 31.5) < 1e-12);
	assert_true(std::fabs(m[0].hard_iron[1] + 1.5) < 1e-12);
	assert_true(m[0].observations == 4000);
	assert_string_equal(m[1].device.c_str(), "phone-a");
	assert_true(m[1].hard_iron[0] == -4.0 && m[1].observations == 500);
	assert_string_equal(m[2].device.c_str(), "phone-b");
	assert_true(m[2].hard_iron[0] == 9.0);
	// a gateway that has none of its own publishes the others' as they are
	const auto n = merge_calibrations({}, remote, 5.0);
	assert_int_equal(n.size(), 3);
	assert_true(n[0].hard_iron[0] == 3.0 && n[0].observations == 1000);
	// a device another gateway says has none (revoked there) adds nothing
	remote[{"gw1", "phone-a"}].slots.clear();
	const auto k = merge_calibrations(own, remote, 5.0);
	assert_int_equal(k.size(), 2);
	assert_true(k[0].hard_iron[0] == 2.0 && k[0].observations == 3000);
}

void test_a_newer_residual_holds_over_an_older_one_it_differs_from(void **)
{
	// A phone put in a magnetic case: gateway 1 saw it in the case (a residual 20 uT off
	// the old one, under the same platform state) after this gateway and gateway 2 last fitted
	// it out of the case. The average of 2 and 22 uT fits neither.
	const std::vector<DeviceCalibration> own = {at(cal("phone-a", 31, 2.0, 3000), 100)};
	std::map<std::pair<std::string, std::string>, session::CalibrationState> remote;
	auto &g1 = remote[{"gw1", "phone-a"}];
	g1.gateway = "gw1", g1.device = "phone-a";
	g1.slots = {at(cal("phone-a", 32, 22.0, 800), 300)};
	auto &g2 = remote[{"gw2", "phone-a"}];
	g2.gateway = "gw2", g2.device = "phone-a";
	g2.slots = {at(cal("phone-a", 30, 2.5, 1000), 200)}; // agrees with the own, older fit
	const auto m = merge_calibrations(own, remote, 5.0);
	assert_int_equal(m.size(), 1);
	// gateway 1's alone: gateway 2's is 19.5 uT from it and older
	assert_true(m[0].hard_iron[0] == 22.0 && m[0].observations == 800);
	assert_true(m[0].platform_bias[0] == 32 && m[0].since_us == 300);
	// out of the case again, fitted here later than gateway 1's: the own holds, and gateway
	// 2's (the same residual) is averaged into it
	const std::vector<DeviceCalibration> later = {at(cal("phone-a", 31, 2.0, 3000), 400)};
	const auto n = merge_calibrations(later, remote, 5.0);
	assert_int_equal(n.size(), 1);
	assert_true(std::fabs(n[0].hard_iron[0] - (3000 * 2.0 + 1000 * 2.5) / 4000) < 1e-12);
	assert_true(n[0].observations == 4000 && n[0].since_us == 400);
	// times not known (fits from before they were kept): no average either, the own holds
	g1.slots[0].since_us = 0;
	const auto k = merge_calibrations({cal("phone-a", 31, 2.0, 3000)}, remote, 5.0);
	assert_int_equal(k.size(), 1);
	assert_true(std::fabs(k[0].hard_iron[0] - (3000 * 2.0 + 1000 * 2.5) / 4000) < 1e-12);
}

void test_a_fit_made_after_another_is_newer_whatever_the_clock_says(void **)
{
	// Gateway 1 (its clock right: December 2025) fitted the phone in its case. This gateway
	// is a Pi that booted without network time: its clock says 5 s after 1970.
	const std::uint64_t gw1_t = 1766500000000000, now = 5000000;
	std::vector<DeviceCalibration> own = {at(cal("phone-a", 31, 2.0, 3000), 4000000)};
	std::map<std::pair<std::string, std::string>, session::CalibrationState> remote;
	auto &g1 = remote[{"gw1", "phone-a"}];
	g1.gateway = "gw1", g1.device = "phone-a";
	g1.slots = {at(cal("phone-a", 32, 22.0, 800), gw1_t),
		    at(cal("phone-a", 50, -4.0, 500), gw1_t + 9)};   // another state: not counted
	const DeviceCalibration fit = cal("phone-a", 31, 21.5, 900); // in the case here too
	// the new fit comes after every fit of its state that this gateway knows
	assert_true(fit_since(own, remote, "phone-a", fit.platform_bias, 5.0, now) == gw1_t + 1);
	// with nothing newer known, the clock
	assert_true(fit_since(own, {}, "phone-a", fit.platform_bias, 5.0, now) == now);
	assert_true(fit_since(own, remote, "phone-b", fit.platform_bias, 5.0, now) == now);
	assert_true(fit_since(own, remote, "phone-a", fit.platform_bias, 5.0, gw1_t + 50) ==
		    gw1_t + 50);
	// and its own earlier fit counts as well (a clock that went back)
	assert_true(fit_since(own, {}, "phone-a", fit.platform_bias, 5.0, 1000) == 4000001);
	// a time at the end of the range (garbage from another gateway) does not wrap to 0
	std::vector<DeviceCalibration> end = {at(cal("phone-a", 31, 2.0, 3000), UINT64_MAX)};
	assert_true(fit_since(end, {}, "phone-a", fit.platform_bias, 5.0, now) == UINT64_MAX);

	// Out of the case again, here: the fit agrees with this gateway's own, older one, which
	// gateway 1's newer fit (another residual) outranks; stamped, the own holds in the map.
	assert_true(outranked(own[0], remote, 5.0));
	assert_true(merge_calibrations(own, remote, 5.0)[0].hard_iron[0] == 22.0);
	own[0].since_us = fit_since(own, remote, "phone-a", own[0].platform_bias, 5.0, now);
	assert_true(!outranked(own[0], remote, 5.0));
	const auto m = merge_calibrations(own, remote, 5.0);
	assert_int_equal(m.size(), 2);
	assert_true(m[0].hard_iron[0] == 2.0 && m[0].observations == 3000);
	// a newer fit of the same residual does not outrank (the merge averages it), nor does
	// one of another state
	g1.slots[0] = at(cal("phone-a", 32, 2.5, 800), gw1_t + 100);
	assert_true(!outranked(own[0], remote, 5.0));
	g1.slots[0] = at(cal("phone-a", 45, 22.0, 800), gw1_t + 100);
	assert_true(!outranked(own[0], remote, 5.0));
}

// The service itself, on its thread, with a store: the times it gives its own fits.
void test_the_service_dates_its_fits_after_every_fit_of_the_state_it_knows(void **)
{
	char dir[] = "/tmp/ls-map-service-XXXXXX";
	assert_non_null(mkdtemp(dir));
	const std::string path = std::string(dir) + "/site.db";
	{
		store::Store create(path, store::Store::Mode::create);
	}
	store::Store rd(path, store::Store::Mode::existing);
	ServiceConfig cfg;
	cfg.gateway_id = "gw2";
	StoreWriter writer(path, 20, false);
	writer.start();
	std::mutex mu;
	std::condition_variable cv;
	std::vector<session::CalibrationState> said;
	MapService ms(
		cfg, rd, writer, [](std::uint64_t, std::size_t, double) {}, {},
		[&](const session::CalibrationState &st) {
			std::lock_guard<std::mutex> lk(mu);
			said.push_back(st);
			cv.notify_all();
		});
	ms.start();
	auto next = [&](std::size_t k) {
		std::unique_lock<std::mutex> lk(mu);
		assert_true(cv.wait_for(lk, std::chrono::seconds(10),
					[&] { return said.size() >= k; }));
		return said[k - 1];
	};
	// Gateway 1 fitted the phone in its case by a clock in 2100 (this machine's is behind
	// it, as a Pi's without network time is behind everyone's).
	const std::uint64_t ahead = 4102444800000000;
	auto remote = [&](std::uint64_t revision, std::uint64_t since) {
		session::CalibrationState g1;
		g1.gateway = "gw1", g1.device = "phone-a", g1.revision = revision;
		g1.slots = {at(cal("phone-a", 32, 22.0, 800), since)};
		ms.post_remote_calibrations(std::move(g1));
	};
	remote(1, ahead);
	// Out of its case here, after that: the new fit is the newer one.
	ms.post_calibration(1, cal("phone-a", 31, 2.0, 3000));
	auto st = next(1);
	assert_int_equal(st.slots.size(), 1);
	assert_true(st.slots[0].hard_iron[0] == 2.0 && st.slots[0].since_us == ahead + 1);
	// Gateway 1 sees it in the case again, later; then the phone, out of it, here again: its
	// fit is averaged into ours, which then holds again from after gateway 1's.
	remote(2, ahead + 1000);
	ms.post_calibration(2, cal("phone-a", 31, 2.2, 1000));
	st = next(2);
	assert_int_equal(st.slots.size(), 1);
	assert_true(std::fabs(st.slots[0].hard_iron[0] - (3000 * 2.0 + 1000 * 2.2) / 4000) < 1e-12);
	assert_true(st.slots[0].since_us == ahead + 1001);
	// A fit that agrees with ours while nobody else's newer one disagrees keeps its time.
	ms.post_calibration(3, cal("phone-a", 31, 2.1, 1000));
	st = next(3);
	assert_true(st.slots[0].since_us == ahead + 1001);
	ms.stop();
	writer.stop();
	unlink(path.c_str());
	for (const char *ext : {"-wal", "-shm"}) {
		unlink((path + ext).c_str());
	}
	rmdir(dir);
}

} // namespace

int main()
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(
			test_one_state_of_one_device_is_averaged_across_gateways_by_observations),
		cmocka_unit_test(test_a_newer_residual_holds_over_an_older_one_it_differs_from),
		cmocka_unit_test(test_a_fit_made_after_another_is_newer_whatever_the_clock_says),
		cmocka_unit_test(
			test_the_service_dates_its_fits_after_every_fit_of_the_state_it_knows),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
