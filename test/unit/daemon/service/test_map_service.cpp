// SPDX-License-Identifier: BSD-3-Clause
//
// The device calibrations a gateway's map publishes (merge_calibrations): its own fits and the
// other gateways', one per device and calibration state, averaged by observations.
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

} // namespace

int main()
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(
			test_one_state_of_one_device_is_averaged_across_gateways_by_observations),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
