// SPDX-License-Identifier: BSD-3-Clause
//
// lodestoned's hardware transports (service/hw_links.hpp): the configuration it pushes to each
// beacon over CAN is the store's entry, completed by the gateway's defaults, under a version
// that changes with every field a beacon applies; the transports' configuration keys.
#include <cstring>
#include <string>
#include <vector>

#include "service/config.hpp"
#include "service/hw_links.hpp"
#include "../session/cmocka_cpp.hpp"

using namespace lodestone::service;

namespace
{

lodestone_v1_BeaconInfo info(std::uint32_t id, float x, float y)
{
	lodestone_v1_BeaconInfo b{};
	b.id = id;
	b.has_position = true;
	b.position.x = x;
	b.position.y = y;
	b.position.z = 2.5f;
	return b;
}

void test_config_carries_the_store_entry_and_the_gateway_defaults(void **)
{
	std::vector<lodestone_v1_BeaconInfo> all = {info(3, 1, 2), info(7, 4, 5)};
	all[1].tx_antenna_delay = 16450; // calibrated: kept
	const auto c = beacon_configs(all, 16400, 40000, 5);
	assert_int_equal(c.size(), 2);
	assert_int_equal(c[0].id, 3);
	assert_true(c[0].has_position);
	assert_true(c[0].position.x == 1.0f && c[0].position.y == 2.0f && c[0].position.z == 2.5f);
	assert_int_equal(c[0].tx_antenna_delay, 16400); // none in the store: the default
	assert_int_equal(c[0].rx_antenna_delay, 16400);
	assert_int_equal(c[1].tx_antenna_delay, 16450);
	assert_int_equal(c[1].rx_antenna_delay, 16400);
	// no slots in the store: one each, in the store's order, of as many as there are beacons
	assert_int_equal(c[0].tdma_slot, 0);
	assert_int_equal(c[1].tdma_slot, 1);
	assert_int_equal(c[0].tdma_slot_count, 2);
	assert_int_equal(c[0].tdma_slot_us, 40000);
	assert_int_equal(c[0].channel, 5);
	assert_true(c[0].config_version != 0 && c[1].config_version != 0);
	assert_true(c[0].config_version != c[1].config_version);
}

void test_slots_from_the_store_are_kept(void **)
{
	std::vector<lodestone_v1_BeaconInfo> all = {info(1, 0, 0), info(2, 1, 0)};
	all[0].tdma_slot = 4;
	const auto c = beacon_configs(all, 16436, 40000, 2);
	assert_int_equal(c[0].tdma_slot, 4);
	assert_int_equal(c[1].tdma_slot, 0); // the store assigns slots: 0 is its value
}

void test_version_is_stable_and_changes_with_every_applied_field(void **)
{
	const std::vector<lodestone_v1_BeaconInfo> base = {info(3, 1, 2), info(4, 3, 2)};
	const std::uint32_t v = beacon_configs(base, 16400, 40000, 5)[0].config_version;
	// the same entry gives the same version (a restart does not re-push applied configs)
	assert_int_equal(beacon_configs(base, 16400, 40000, 5)[0].config_version, v);
	auto changed = [&](auto edit, std::uint32_t delay, std::uint32_t slot_us,
			   std::uint32_t ch) {
		auto b = base;
		edit(b[0]);
		return beacon_configs(b, delay, slot_us, ch)[0].config_version != v;
	};
	auto same = [](lodestone_v1_BeaconInfo &) {};
	assert_true(changed([](lodestone_v1_BeaconInfo &b) { b.position.x += 0.01f; }, 16400, 40000,
			    5));
	assert_true(changed([](lodestone_v1_BeaconInfo &b) { b.position.y += 0.01f; }, 16400, 40000,
			    5));
	assert_true(changed([](lodestone_v1_BeaconInfo &b) { b.position.z += 0.01f; }, 16400, 40000,
			    5));
	assert_true(changed([](lodestone_v1_BeaconInfo &b) { b.tx_antenna_delay = 16401; }, 16400,
			    40000, 5));
	assert_true(changed([](lodestone_v1_BeaconInfo &b) { b.rx_antenna_delay = 16401; }, 16400,
			    40000, 5));
	assert_true(changed([](lodestone_v1_BeaconInfo &b) { b.tdma_slot = 3; }, 16400, 40000, 5));
	assert_true(changed(same, 16401, 40000, 5));
	assert_true(changed(same, 16400, 40001, 5));
	assert_true(changed(same, 16400, 40000, 3));
	// one more beacon: every slot count changes
	auto more = base;
	more.push_back(info(9, 0, 0));
	assert_true(beacon_configs(more, 16400, 40000, 5)[0].config_version != v);
}

void test_transport_keys_set_what_they_name(void **)
{
	ServiceConfig c;
	assert_true(c.hid_device.empty() && c.can_interface.empty() && !c.usb_bridge);
	assert_string_equal(set_config(c, "usb.bridge", "1").c_str(), "");
	assert_string_equal(set_config(c, "usb.vid", "7531").c_str(), "");
	assert_string_equal(set_config(c, "hid.device", "phone-7").c_str(), "");
	assert_string_equal(set_config(c, "hid.path", "/dev/hidraw3").c_str(), "");
	assert_string_equal(set_config(c, "can.interface", "can0").c_str(), "");
	assert_string_equal(set_config(c, "can.antenna_delay", "16400").c_str(), "");
	assert_string_equal(set_config(c, "can.channel", "5").c_str(), "");
	assert_true(c.usb_bridge);
	assert_int_equal(c.usb_vid, 7531);
	assert_string_equal(c.hid_device.c_str(), "phone-7");
	assert_string_equal(c.hid_path.c_str(), "/dev/hidraw3");
	assert_string_equal(c.can_interface.c_str(), "can0");
	assert_int_equal(c.can_antenna_delay, 16400);
	assert_int_equal(c.can_channel, 5);
	// the firmware takes channels up to 7 (firmware/app/config.c); USB ids are 16 bits
	assert_false(set_config(c, "can.channel", "8").empty());
	assert_false(set_config(c, "usb.pid", "65536").empty());
	assert_int_equal(c.can_channel, 5);
}

} // namespace

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_config_carries_the_store_entry_and_the_gateway_defaults),
		cmocka_unit_test(test_slots_from_the_store_are_kept),
		cmocka_unit_test(test_version_is_stable_and_changes_with_every_applied_field),
		cmocka_unit_test(test_transport_keys_set_what_they_name),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
