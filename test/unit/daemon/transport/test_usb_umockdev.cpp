// SPDX-License-Identifier: BSD-3-Clause
//
// The USB phone bridge (daemon/transport/usb.hpp) through the real libusb, with the phone
// faked by umockdev: a usb_device in sysfs with the descriptors of PROTOCOL.md "USB phone
// bridge" and an in-process handler behind its usbdevfs node that plays the phone: bulk IN
// URBs get the frames the phone sends, bulk OUT URBs are what the gateway answers, discarded
// URBs (libusb's timeouts) are reaped as cancelled, and an unplug fails every ioctl with
// ENODEV mid-transfer, as the kernel does. Runs under umockdev's preload library (ctest sets
// LD_PRELOAD); skipped otherwise.
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <linux/usbdevice_fs.h>
#include <mutex>
#include <string>
#include <sys/ioctl.h>
#include <umockdev.h>
#include <vector>

#include "ls_frame.h"
#include "ls_msg.h"
#include "transport/usb.hpp"

#include "../../cmocka.hpp" // last: its fail() macro breaks <ios>

using lodestone::transport::UsbPhone;
using lodestone::transport::UsbPhoneOptions;

namespace
{

std::uint64_t mono_us()
{
	return static_cast<std::uint64_t>(
		std::chrono::duration_cast<std::chrono::microseconds>(
			std::chrono::steady_clock::now().time_since_epoch())
			.count());
}

// The phone behind the usbdevfs node.
struct Phone {
	std::mutex mu;
	std::deque<std::uint8_t> to_host;    // what the phone sends on bulk IN
	std::vector<std::uint8_t> from_host; // what came on bulk OUT
	std::vector<UMockdevIoctlData *> in_flight, done;
	bool unplugged = false;
	int claims = 0;

	// Complete pending IN URBs with what the phone has to send (mu held).
	void fill()
	{
		for (auto it = in_flight.begin(); it != in_flight.end() && !to_host.empty();) {
			auto *urb = reinterpret_cast<usbdevfs_urb *>((*it)->data);

			if (!(urb->endpoint & 0x80)) {
				++it;
				continue;
			}
			std::size_t n = std::min<std::size_t>(
				static_cast<std::size_t>(urb->buffer_length), to_host.size());

			for (std::size_t i = 0; i < n; i++) {
				static_cast<std::uint8_t *>(urb->buffer)[i] = to_host.front();
				to_host.pop_front();
			}
			urb->actual_length = static_cast<int>(n);
			urb->status = 0;
			done.push_back(*it);
			it = in_flight.erase(it);
		}
	}
	void send(const ls_envelope &e)
	{
		std::uint8_t fr[LS_FRAME_MAX_LEN];
		std::size_t n = 0;

		assert_int_equal(ls_msg_frame(&e, fr, sizeof(fr), &n), 0);
		std::lock_guard<std::mutex> g(mu);
		to_host.insert(to_host.end(), fr, fr + n);
		fill();
	}
};

gboolean on_ioctl(UMockdevIoctlBase *, UMockdevIoctlClient *c, gpointer user)
{
	auto *ph = static_cast<Phone *>(user);
	const unsigned long req = umockdev_ioctl_client_get_request(c);
	UMockdevIoctlData *arg = umockdev_ioctl_client_get_arg(c);
	std::lock_guard<std::mutex> g(ph->mu);

	if (ph->unplugged) {
		// The kernel fails everything on a disconnected device with ENODEV.
		umockdev_ioctl_client_complete(c, -1, ENODEV);
		return TRUE;
	}
	switch (req) {
	case USBDEVFS_GET_CAPABILITIES: {
		UMockdevIoctlData *d =
			umockdev_ioctl_data_resolve(arg, 0, sizeof(guint32), nullptr);

		*reinterpret_cast<guint32 *>(d->data) =
			USBDEVFS_CAP_BULK_CONTINUATION | USBDEVFS_CAP_NO_PACKET_SIZE_LIM |
			USBDEVFS_CAP_REAP_AFTER_DISCONNECT | USBDEVFS_CAP_ZERO_PACKET;
		umockdev_ioctl_data_unref(d);
		umockdev_ioctl_client_complete(c, 0, 0);
		return TRUE;
	}
	case USBDEVFS_GETDRIVER:
		umockdev_ioctl_client_complete(c, -1, ENODATA); // no kernel driver bound
		return TRUE;
	case USBDEVFS_CLAIMINTERFACE:
	case USBDEVFS_DISCONNECT_CLAIM: // libusb's auto-detach: no driver to detach here
		ph->claims++;
		umockdev_ioctl_client_complete(c, 0, 0);
		return TRUE;
	case USBDEVFS_RELEASEINTERFACE:
	case USBDEVFS_CLEAR_HALT:
	case USBDEVFS_RESETEP:
		umockdev_ioctl_client_complete(c, 0, 0);
		return TRUE;
	case USBDEVFS_SUBMITURB: {
		UMockdevIoctlData *u =
			umockdev_ioctl_data_resolve(arg, 0, sizeof(usbdevfs_urb), nullptr);
		auto *urb = reinterpret_cast<usbdevfs_urb *>(u->data);
		UMockdevIoctlData *b = umockdev_ioctl_data_resolve(
			u, G_STRUCT_OFFSET(usbdevfs_urb, buffer),
			static_cast<gsize>(urb->buffer_length), nullptr);

		if (urb->type != USBDEVFS_URB_TYPE_BULK) {
			umockdev_ioctl_client_complete(c, -1, EINVAL);
			return TRUE;
		}
		if (!(urb->endpoint & 0x80)) {
			// OUT: the phone takes it at once.
			auto *p = static_cast<std::uint8_t *>(urb->buffer);

			ph->from_host.insert(ph->from_host.end(), p, p + urb->buffer_length);
			urb->actual_length = urb->buffer_length;
			urb->status = 0;
			ph->done.push_back(u);
		} else {
			ph->in_flight.push_back(u);
			ph->fill();
		}
		(void)b;
		umockdev_ioctl_client_complete(c, 0, 0);
		return TRUE;
	}
	case USBDEVFS_DISCARDURB: {
		void *addr = *reinterpret_cast<void **>(arg->data);
		auto it = std::find_if(ph->in_flight.begin(), ph->in_flight.end(),
				       [addr](UMockdevIoctlData *d) {
					       return static_cast<std::uintptr_t>(d->client_addr) ==
						      reinterpret_cast<std::uintptr_t>(addr);
				       });

		if (it == ph->in_flight.end()) {
			umockdev_ioctl_client_complete(c, -1, EINVAL);
			return TRUE;
		}
		reinterpret_cast<usbdevfs_urb *>((*it)->data)->status = -ENOENT;
		ph->done.push_back(*it);
		ph->in_flight.erase(it);
		umockdev_ioctl_client_complete(c, 0, 0);
		return TRUE;
	}
	case USBDEVFS_REAPURB:
	case USBDEVFS_REAPURBNDELAY: {
		if (ph->done.empty()) {
			umockdev_ioctl_client_complete(c, -1, EAGAIN);
			return TRUE;
		}
		UMockdevIoctlData *u = ph->done.front();
		UMockdevIoctlData *p =
			umockdev_ioctl_data_resolve(arg, 0, sizeof(gpointer), nullptr);

		ph->done.erase(ph->done.begin());
		umockdev_ioctl_data_set_ptr(p, 0, u);
		umockdev_ioctl_data_unref(p);
		umockdev_ioctl_client_complete(c, 0, 0);
		return TRUE;
	}
	default:
		return FALSE;
	}
}

struct Bed {
	UMockdevTestbed *tb = nullptr;
	UMockdevIoctlBase *handler = nullptr;
	Phone phone;
	int devnum = 0;
	Bed()
	{
		tb = umockdev_testbed_new();
		handler = umockdev_ioctl_base_new();
		g_signal_connect(handler, "handle-ioctl", G_CALLBACK(on_ioctl), &phone);
	}
	~Bed()
	{
		g_object_unref(handler);
		g_object_unref(tb);
	}
	std::string node() const
	{
		char b[32];

		std::snprintf(b, sizeof(b), "/dev/bus/usb/001/%03d", devnum);
		return b;
	}
	std::string sys() const
	{
		return "/sys/devices/usb1/1-" + std::to_string(devnum);
	}
	// Plug the phone in as device @p num on bus 1.
	void plug(int num)
	{
		devnum = num;
		{
			std::lock_guard<std::mutex> g(phone.mu);
			phone.unplugged = false;
			phone.to_host.clear();
		}
		GError *err = nullptr;

		assert_true(umockdev_testbed_attach_ioctl(tb, node().c_str(), handler, &err));
		char d[32];

		std::snprintf(d, sizeof(d), "%03d", num);
		const std::string s =
			"P: /devices/usb1/1-" + std::to_string(num) + "\nN: bus/usb/001/" + d +
			"\nE: SUBSYSTEM=usb\nE: DRIVER=usb\nE: BUSNUM=001\nE: DEVNUM=" + d +
			"\nE: DEVNAME=/dev/bus/usb/001/" + d +
			"\nE: DEVTYPE=usb_device\nA: bConfigurationValue=1\\n\nA: busnum=1\\n\n"
			"A: devnum=" +
			std::to_string(num) +
			"\\n\nA: speed=480\\n\n"
			// device: USB 2.0, VID 1d6b PID 0105; config: one interface, class ff/4c/01,
			// bulk IN 0x81 and OUT 0x02 of 512 bytes (PROTOCOL.md "USB phone bridge")
			"H: descriptors=12010002000000406b1d050100010102030109022000010100803209"
			"04000002ff4c01000705810200020007050202000200\n";

		assert_true(umockdev_testbed_add_from_string(tb, s.c_str(), &err));
	}
	// Cable out: in-flight URBs fail, every ioctl fails with ENODEV, the device leaves sysfs.
	void unplug()
	{
		{
			std::lock_guard<std::mutex> g(phone.mu);
			phone.unplugged = true;
		}
		umockdev_testbed_remove_device(tb, sys().c_str());
	}
};

bool under_umockdev()
{
	const char *p = std::getenv("LD_PRELOAD");

	return p != nullptr && std::strstr(p, "umockdev") != nullptr;
}

ls_envelope vio(std::uint32_t seq, float x)
{
	ls_envelope e{};

	e.seq = seq;
	e.which_body = lodestone_v1_Envelope_vio_tag;
	e.body.vio.time_us = std::uint64_t{seq} * 20000u;
	e.body.vio.has_position = true;
	e.body.vio.position.x = x;
	return e;
}

// Decode every frame read from the phone for up to @p ms; VIO x values in order.
std::vector<float> read_vio(UsbPhone &u, int ms, std::size_t want)
{
	static ls_frame_decoder dec;
	std::vector<float> got;
	const std::uint64_t end = mono_us() + static_cast<std::uint64_t>(ms) * 1000u;

	ls_frame_decoder_init(&dec);
	while (mono_us() < end && got.size() < want) {
		std::uint8_t buf[4096];
		std::size_t n = u.read(buf, sizeof(buf), 50, mono_us());
		const std::uint8_t *p = buf;

		for (;;) {
			std::size_t used = 0;
			ls_frame f;
			int ev = ls_frame_decoder_feed(&dec, p, n, &used, &f);
			ls_envelope e;

			p += used;
			n -= used;
			if (ev == LS_FRAME_NEED_MORE) {
				break;
			}
			if (ev == LS_FRAME_OK && ls_msg_decode(f.payload, f.len, &e) == 0 &&
			    e.which_body == lodestone_v1_Envelope_vio_tag) {
				got.push_back(e.body.vio.position.x);
			}
		}
	}
	return got;
}

void test_frames_flow_both_ways_over_bulk_endpoints(void **)
{
	if (!under_umockdev()) {
		skip();
	}
	Bed bed;

	bed.plug(2);
	UsbPhoneOptions o;

	o.vid = 0x1d6b;
	o.pid = 0x0105;
	UsbPhone u(o);

	for (std::uint32_t k = 1; k <= 10; k++) {
		bed.phone.send(vio(k, 0.5f * static_cast<float>(k)));
	}
	auto got = read_vio(u, 3000, 10);

	assert_int_equal(got.size(), 10);
	for (std::size_t k = 0; k < 10; k++) {
		expect_near(got[k], 0.5 * static_cast<double>(k + 1), 1e-6);
	}
	assert_true(u.connected());
	assert_int_equal(bed.phone.claims, 1);
	// The gateway answers: exactly those bytes reach the phone on bulk OUT.
	const std::uint8_t answer[] = {'L', 'S', 1, 0, 0, 0, 0xAA, 0x55};

	assert_int_equal(u.write(answer, sizeof(answer)), 0);
	std::lock_guard<std::mutex> g(bed.phone.mu);
	assert_int_equal(bed.phone.from_host.size(), sizeof(answer));
	assert_memory_equal(bed.phone.from_host.data(), answer, sizeof(answer));
}

void test_a_device_without_the_interface_is_ignored(void **)
{
	if (!under_umockdev()) {
		skip();
	}
	Bed bed;

	bed.plug(2);
	UsbPhoneOptions o;

	o.pid = 0x0999; // not this product
	UsbPhone u(o);
	std::uint8_t buf[64];

	for (int i = 0; i < 5; i++) {
		assert_int_equal(u.read(buf, sizeof(buf), 20, mono_us()), 0);
	}
	assert_false(u.connected());
	assert_int_equal(u.write(buf, 1), -ENOTCONN);
}

void test_unplug_mid_transfer_is_reported_and_replug_reconnects(void **)
{
	if (!under_umockdev()) {
		skip();
	}
	Bed bed;

	bed.plug(2);
	UsbPhoneOptions o;

	o.rescan_ms = 50;
	UsbPhone u(o);

	bed.phone.send(vio(1, 1.0f));
	assert_int_equal(read_vio(u, 3000, 1).size(), 1);
	const std::string first = u.where();
	// Cable out while the gateway waits on bulk IN: the transfer fails, nothing crashes.
	bed.unplug();
	std::uint8_t buf[64];

	for (int i = 0; i < 20 && u.connected(); i++) {
		(void)u.read(buf, sizeof(buf), 20, mono_us());
	}
	assert_false(u.connected());
	assert_int_equal(u.stats().unplugs, 1);
	assert_int_equal(u.write(buf, 1), -ENOTCONN);
	// Back in, as a new device number: found again, and the stream goes on.
	bed.plug(3);
	bed.phone.send(vio(1, 2.0f));
	auto got = read_vio(u, 3000, 1);

	assert_int_equal(got.size(), 1);
	expect_near(got[0], 2.0, 1e-6);
	assert_int_equal(u.stats().opens, 2);
	assert_string_not_equal(u.where().c_str(), first.c_str());
}

} // namespace

int main()
{
	const CMUnitTest tests[] = {
		cmocka_unit_test(test_frames_flow_both_ways_over_bulk_endpoints),
		cmocka_unit_test(test_a_device_without_the_interface_is_ignored),
		cmocka_unit_test(test_unplug_mid_transfer_is_reported_and_replug_reconnects),
	};

	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
