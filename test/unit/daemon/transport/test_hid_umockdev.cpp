// SPDX-License-Identifier: BSD-3-Clause
//
// The HID tag reader (daemon/transport/hid.hpp) through the real hidapi (hidraw backend) and
// libudev, with the device faked by umockdev: a HID device (HID_ID 0003:1D6B:0104, the vendor
// report descriptor of PROTOCOL.md) and its hidraw node, whose reads replay a script written
// here from the protocol's rules: good reports, then every kind of bad one, then the device
// goes away (unplug) and comes back (replug). Runs under umockdev's preload library (ctest
// sets LD_PRELOAD); skipped otherwise.
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <linux/hidraw.h>
#include <mutex>
#include <sys/ioctl.h>
#include <string>
#include <thread>
#include <umockdev.h>
#include <unistd.h>
#include <vector>

#include "ls_link.h"
#include "service/hw_links.hpp"
#include "transport/hid.hpp"

#include "../../cmocka.hpp" // last: its fail() macro breaks <ios>

using lodestone::transport::HidTag;
using lodestone::transport::HidTagOptions;

namespace
{

const char *const kHid = "/sys/devices/virtual/misc/uhid/0003:1D6B:0104.0001";

std::uint64_t mono_us()
{
	return static_cast<std::uint64_t>(
		std::chrono::duration_cast<std::chrono::microseconds>(
			std::chrono::steady_clock::now().time_since_epoch())
			.count());
}

// A script line that makes the device send @p bytes after @p delay_ms (script-format.txt:
// bytes below 32 and "^" are escaped: "^`" is "^", so a space stays a space).
std::string script_read(int delay_ms, const std::vector<std::uint8_t> &bytes)
{
	std::string s = "r " + std::to_string(delay_ms) + " ";

	for (std::uint8_t b : bytes) {
		if (b == '^') {
			s += "^`";
		} else if (b < 32) {
			s += '^';
			s += static_cast<char>(b + 64);
		} else {
			s += static_cast<char>(b);
		}
	}
	return s + "\n";
}

std::vector<std::uint8_t> report(std::uint32_t seq, std::int32_t mm, bool hello = false)
{
	ls_envelope e{};
	std::vector<std::uint8_t> r(LS_HID_REPORT_LEN);

	e.seq = seq;
	if (hello) {
		e.which_body = lodestone_v1_Envelope_hello_tag;
		e.body.hello.protocol_version = 1;
		std::snprintf(e.body.hello.device_id, sizeof(e.body.hello.device_id), "tag-256");
	} else {
		e.which_body = lodestone_v1_Envelope_range_tag;
		e.body.range.tag_id = 256;
		e.body.range.beacon_id = 1;
		e.body.range.seq = seq;
		e.body.range.range_mm = mm;
	}
	assert_int_equal(ls_hid_encode(&e, r.data(), nullptr), 0);
	return r;
}

// hid_open_path() checks the node answers HIDIOCGRDESCSIZE; a script alone cannot, so an
// in-process handler answers the ioctls (the report descriptor's size) beside the script.
gboolean on_ioctl(UMockdevIoctlBase *, UMockdevIoctlClient *c, gpointer)
{
	if (umockdev_ioctl_client_get_request(c) != HIDIOCGRDESCSIZE) {
		return FALSE;
	}
	UMockdevIoctlData *a = umockdev_ioctl_data_resolve(umockdev_ioctl_client_get_arg(c), 0,
							   sizeof(int), nullptr);

	*reinterpret_cast<int *>(a->data) = 21;
	umockdev_ioctl_client_complete(c, 0, 0);
	return TRUE;
}

struct Bed {
	UMockdevTestbed *tb = nullptr;
	UMockdevIoctlBase *handler = nullptr;
	std::string dir;
	Bed()
	{
		tb = umockdev_testbed_new();
		char tmpl[] = "/tmp/lodestone-hid-XXXXXX";

		assert_non_null(mkdtemp(tmpl));
		dir = tmpl;
	}
	~Bed()
	{
		if (handler != nullptr) {
			g_object_unref(handler);
		}
		g_object_unref(tb);
		std::string cmd = "rm -rf " + dir;

		(void)std::system(cmd.c_str());
	}
	int n = 0; // hidrawN of the current plug
	std::string raw() const
	{
		return std::string(kHid) + "/hidraw/hidraw" + std::to_string(n);
	}
	std::string node() const
	{
		return "/dev/hidraw" + std::to_string(n);
	}
	// Plug the tag in as hidraw@p num (the kernel numbers a replugged device anew). It sends
	// nothing until play().
	void plug(int num = 0)
	{
		GError *err = nullptr;
		const std::string N = std::to_string(num);

		n = num;
		assert_true(umockdev_testbed_add_from_string(
			tb,
			"P: /devices/virtual/misc/uhid/0003:1D6B:0104.0001\n"
			"E: SUBSYSTEM=hid\nE: HID_ID=0003:00001D6B:00000104\n"
			"A: uevent=DRIVER=hid-generic\\nHID_ID=0003:00001D6B:00000104\\n"
			"HID_NAME=Lodestone Lodestone tag\\nHID_UNIQ=tag-0001\\n\n"
			/* Usage Page 0xFF00, Usage 1, Collection, 64 x 8-bit Input, End */
			"H: report_descriptor=0600ff0901a101150026ff007508954009018102c0\n",
			&err));
		const std::string rawdev =
			"P: /devices/virtual/misc/uhid/0003:1D6B:0104.0001/hidraw/hidraw" + N +
			"\nN: hidraw" + N + "\nE: DEVNAME=/dev/hidraw" + N +
			"\nE: SUBSYSTEM=hidraw\nA: dev=243:" + N + "\\n\n";

		assert_true(umockdev_testbed_add_from_string(tb, rawdev.c_str(), &err));
		umockdev_testbed_set_attribute_link(tb, raw().c_str(), "device",
						    "../../../0003:1D6B:0104.0001");
		handler = umockdev_ioctl_base_new();
		g_signal_connect(handler, "handle-ioctl", G_CALLBACK(on_ioctl), nullptr);
		assert_true(umockdev_testbed_attach_ioctl(tb, node().c_str(), handler, &err));
	}
	// The tag sends @p script from now. umockdev's node is a pty whose script runs on its own
	// clock from here, and bytes written while no reader has the node open are lost (as a
	// kernel hidraw node drops reports for a file nobody holds), so a test plays its script
	// only once the reader is connected: played at plug time, a reader slower than the
	// script's first 40 ms lost it all (1 run in 5 with six test processes at once).
	void play(const std::string &script)
	{
		GError *err = nullptr;
		std::string path = dir + "/tag" + std::to_string(n) + ".script";
		FILE *f = std::fopen(path.c_str(), "w");

		assert_non_null(f);
		std::fputs(script.c_str(), f);
		std::fclose(f);
		assert_true(umockdev_testbed_load_script(tb, node().c_str(), path.c_str(), &err));
	}
	void unplug()
	{
		umockdev_testbed_detach_ioctl(tb, node().c_str(), nullptr);
		g_object_unref(handler);
		handler = nullptr;
		umockdev_testbed_remove_device(tb, raw().c_str());
		umockdev_testbed_remove_device(tb, kHid);
	}
};

bool under_umockdev()
{
	const char *p = std::getenv("LD_PRELOAD");

	return p != nullptr && std::strstr(p, "umockdev") != nullptr;
}

// What a reader saw, for a failure's message.
std::string seen(const HidTag &t)
{
	const auto &x = t.stats();
	char b[320];

	std::snprintf(
		b, sizeof b,
		"opens %llu open failures %llu unplugs %llu reports %llu short %llu over %llu "
		"len %llu bad %llu dup %llu ooo %llu, connected %d path '%s'",
		(unsigned long long)x.opens, (unsigned long long)x.open_failures,
		(unsigned long long)x.unplugs, (unsigned long long)x.reports,
		(unsigned long long)x.short_reports, (unsigned long long)x.oversize,
		(unsigned long long)x.bad_length, (unsigned long long)x.malformed,
		(unsigned long long)x.duplicate, (unsigned long long)x.out_of_order,
		t.connected() ? 1 : 0, t.path().c_str());
	return b;
}

// Read envelopes for up to @p ms; their range_mm in order (hellos as -1).
std::vector<std::int32_t> read_for(HidTag &t, int ms, std::size_t want)
{
	std::vector<std::int32_t> got;
	const std::uint64_t end = mono_us() + static_cast<std::uint64_t>(ms) * 1000u;

	while (mono_us() < end && got.size() < want) {
		ls_envelope e;

		if (t.read(e, 20, mono_us())) {
			got.push_back(e.which_body == lodestone_v1_Envelope_hello_tag
					      ? -1
					      : e.body.range.range_mm);
		}
	}
	return got;
}

// Let @p t find and open the plugged tag (within @p ms), then have the tag play @p script.
void connect_then_play(HidTag &t, Bed &bed, const std::string &script, int ms = 3000)
{
	const std::uint64_t end = mono_us() + static_cast<std::uint64_t>(ms) * 1000u;

	while (!t.connected() && mono_us() < end) {
		ls_envelope e;

		assert_false(t.read(e, 20, mono_us())); // nothing is sent yet
		if (!t.connected()) {
			usleep(5000);
		}
	}
	if (!t.connected()) {
		fail_msg("the tag was not opened within %d ms: %s", ms, seen(t).c_str());
	}
	bed.play(script);
}

void test_enumeration_finds_the_tag_by_ids_and_usage_page(void **)
{
	if (!under_umockdev()) {
		skip();
	}
	Bed bed;

	bed.plug();
	HidTag t(HidTagOptions{});
	connect_then_play(t, bed, script_read(0, report(1, 0, true)));
	auto got = read_for(t, 2000, 1);

	assert_int_equal(got.size(), 1);
	assert_int_equal(got[0], -1);
	assert_true(t.connected());
	assert_string_equal(t.path().c_str(), "/dev/hidraw0");
	// Another product id: not ours, never opened.
	HidTagOptions other;

	other.pid = 0x0105;
	HidTag u(other);

	assert_int_equal(read_for(u, 300, 1).size(), 0);
	assert_false(u.connected());
}

void test_bad_reports_are_counted_and_skipped_and_unplug_replug_recovers(void **)
{
	if (!under_umockdev()) {
		skip();
	}
	Bed bed;
	std::string s;
	const int gap = 40; // ms between reports, so no two reach one read()

	s += script_read(0, report(1, 0, true));
	for (std::uint32_t k = 2; k <= 4; k++) {
		s += script_read(gap, report(k, static_cast<std::int32_t>(1000 * k)));
	}
	auto shorter = report(5, 5000);

	shorter.resize(40); // short report
	s += script_read(gap, shorter);
	auto zero = report(5, 5000);

	zero[0] = 0; // length byte 0
	s += script_read(gap, zero);
	auto junk = report(5, 5000);

	junk[0] = 10;
	std::memset(&junk[1], 0xFF, 10); // not an Envelope
	s += script_read(gap, junk);
	s += script_read(gap, report(4, 4444)); // duplicate
	s += script_read(gap, report(3, 3333)); // out of order
	s += script_read(gap, report(7, 7000)); // 5 and 6 lost
	auto big = report(8, 8000);

	big.resize(LS_HID_REPORT_LEN + 16); // oversize report
	s += script_read(gap, big);
	s += script_read(gap, report(9, 9000));
	bed.plug();
	HidTagOptions o;

	o.rescan_ms = 50;
	HidTag t(o);
	connect_then_play(t, bed, s);
	auto got = read_for(t, 3000, 5);

	if (got.size() != 5) {
		fail_msg("got %zu: %s", got.size(), seen(t).c_str());
	}
	const std::int32_t want[] = {-1, 2000, 3000, 4000, 7000};

	for (std::size_t i = 0; i < 5; i++) {
		assert_int_equal(got[i], want[i]);
	}
	got = read_for(t, 1500, 1);
	assert_int_equal(got.size(), 1);
	assert_int_equal(got[0], 9000);
	const auto &st = t.stats();

	assert_int_equal(st.short_reports, 1);
	assert_int_equal(st.bad_length, 1);
	assert_int_equal(st.malformed, 1);
	assert_int_equal(st.duplicate, 1);
	assert_int_equal(st.out_of_order, 1);
	assert_int_equal(st.oversize, 1);
	assert_int_equal(st.lost, 3); /* 5 and 6, and 8 (the oversize report) */
	assert_int_equal(st.opens, 1);
	// Unplugged mid-stream: the reader notices, counts it, and never fails.
	bed.unplug();
	for (int i = 0; i < 20 && t.connected(); i++) {
		(void)read_for(t, 50, 1);
	}
	assert_false(t.connected());
	assert_int_equal(t.stats().unplugs, 1);
	// Replugged: a new stream, from seq 1 again.
	bed.plug(1);
	connect_then_play(t, bed,
			  script_read(0, report(1, 0, true)) + script_read(gap, report(2, 1234)));
	got = read_for(t, 3000, 2);
	if (got.size() != 2) {
		fail_msg("after the replug got %zu: %s", got.size(), seen(t).c_str());
	}
	assert_int_equal(got[1], 1234);
	assert_int_equal(t.stats().opens, 2);
	assert_string_equal(t.path().c_str(), "/dev/hidraw1");
}

// lodestoned's HID link (service/hw_links.hpp, `hid.device`): the same reader on its own thread
// hands every good range to the service and reports what it skipped in the daemon's stats.
void test_lodestoneds_hid_link_hands_on_good_ranges_and_counts_the_rest(void **)
{
	if (!under_umockdev()) {
		skip();
	}
	Bed bed;
	const int gap = 40;
	std::string s = script_read(0, report(1, 0, true));

	s += script_read(gap, report(2, 2000));
	auto shorter = report(3, 3000);

	shorter.resize(40);
	s += script_read(gap, shorter);
	s += script_read(gap, report(2, 2222)); // duplicate
	s += script_read(gap, report(4, 4000));
	bed.plug();
	std::mutex mu;
	std::vector<std::int32_t> got;
	std::string json;
	{
		lodestone::service::HwLinksOptions o;

		o.hid = true;
		lodestone::service::HwLinks links(
			o,
			[&](const lodestone_v1_RangeReport &r) {
				std::lock_guard<std::mutex> lk(mu);
				got.push_back(r.range_mm);
			},
			[](const lodestone_v1_BeaconHealth &) {});
		std::uint64_t end = mono_us() + 3000000;

		// the link's thread opens the tag first (Bed::play says why)
		while (links.stats_json().find("\"connected\": true") == std::string::npos) {
			if (mono_us() > end) {
				fail_msg("the link did not open the tag: %s",
					 links.stats_json().c_str());
			}
			usleep(5000);
		}
		bed.play(s);
		end = mono_us() + 3000000;

		for (;;) {
			{
				std::lock_guard<std::mutex> lk(mu);
				if (got.size() >= 2 || mono_us() > end) {
					break;
				}
			}
			usleep(20000);
		}
		usleep(200000); // the thread's counters after its last read
		json = links.stats_json();
	}
	assert_int_equal(got.size(), 2);
	assert_int_equal(got[0], 2000);
	assert_int_equal(got[1], 4000);
	for (const char *want : {"\"ranges\": 2,", "\"short\": 1,", "\"duplicate\": 1,",
				 "\"opens\": 1,", "\"connected\": true"}) {
		if (json.find(want) == std::string::npos) {
			fail_msg("%s not in %s", want, json.c_str());
		}
	}
}

} // namespace

int main()
{
	const CMUnitTest tests[] = {
		cmocka_unit_test(test_enumeration_finds_the_tag_by_ids_and_usage_page),
		cmocka_unit_test(
			test_bad_reports_are_counted_and_skipped_and_unplug_replug_recovers),
		cmocka_unit_test(
			test_lodestoneds_hid_link_hands_on_good_ranges_and_counts_the_rest),
	};

	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
