// SPDX-License-Identifier: BSD-3-Clause
//
// The device calibrations a gateway's map publishes (merge_calibrations): its own fits and the
// other gateways', one per device and calibration state, averaged by observations, unless their
// residuals differ by more than the match radius: then the newer holds.
#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "service/map_service.hpp"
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
	auto at = [](DeviceCalibration c, std::uint64_t since) {
		c.since_us = since;
		return c;
	};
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

} // namespace

int main()
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(
			test_one_state_of_one_device_is_averaged_across_gateways_by_observations),
		cmocka_unit_test(test_a_newer_residual_holds_over_an_older_one_it_differs_from),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
