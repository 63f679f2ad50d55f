// SPDX-License-Identifier: BSD-3-Clause
#include "transport/ffs.hpp"

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <endian.h>
#include <fcntl.h>
#include <linux/usb/ch9.h>
#include <linux/usb/functionfs.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/time.h>
#include <thread>
#include <unistd.h>

#include "ls_frame.h"
#include "ls_msg.h"
#include "transport/usb.hpp"

namespace lodestone::transport
{

namespace
{

std::uint64_t mono_us()
{
	return static_cast<std::uint64_t>(
		std::chrono::duration_cast<std::chrono::microseconds>(
			std::chrono::steady_clock::now().time_since_epoch())
			.count());
}

struct __attribute__((packed)) Speed {
	usb_interface_descriptor intf;
	usb_endpoint_descriptor_no_audio in, out;
};

struct __attribute__((packed)) Descriptors {
	usb_functionfs_descs_head_v2 head;
	__le32 fs_count, hs_count;
	Speed fs, hs;
};

struct __attribute__((packed)) Strings {
	usb_functionfs_strings_head head;
	__le16 lang;
	char str[16];
};

Speed speed(std::uint16_t packet)
{
	Speed s{};

	s.intf.bLength = sizeof(s.intf);
	s.intf.bDescriptorType = USB_DT_INTERFACE;
	s.intf.bNumEndpoints = 2;
	s.intf.bInterfaceClass = kUsbClass;
	s.intf.bInterfaceSubClass = kUsbSubclass;
	s.intf.bInterfaceProtocol = kUsbProtocol;
	s.intf.iInterface = 1;
	s.in.bLength = sizeof(s.in);
	s.in.bDescriptorType = USB_DT_ENDPOINT;
	s.in.bEndpointAddress = 1 | USB_DIR_IN;
	s.in.bmAttributes = USB_ENDPOINT_XFER_BULK;
	s.in.wMaxPacketSize = htole16(packet);
	s.out = s.in;
	s.out.bEndpointAddress = 2 | USB_DIR_OUT;
	return s;
}

void on_alarm(int)
{
}

// A bulk IN write blocks until the host reads it; a host that stopped reading (or a bus that
// went away without telling) must not hang the phone: give up after a second (EINTR).
bool write_all(int fd, const std::uint8_t *p, std::size_t n)
{
	while (n > 0) {
		itimerval t{{0, 0}, {1, 0}}, off{};

		setitimer(ITIMER_REAL, &t, nullptr);
		ssize_t w = ::write(fd, p, n);

		setitimer(ITIMER_REAL, &off, nullptr);

		if (w <= 0) {
			return false;
		}
		p += w;
		n -= static_cast<std::size_t>(w);
	}
	return true;
}

} // namespace

FfsPhone::FfsPhone(std::string dir) : dir_(std::move(dir))
{
}

FfsPhone::~FfsPhone()
{
	if (ep0_ >= 0) {
		close(ep0_);
	}
}

int FfsPhone::start() noexcept
{
	struct sigaction sa {
	};

	// SIGALRM interrupts blocked endpoint I/O (no SA_RESTART): write timeouts, and the
	// reader thread's read() when a stream ends (FunctionFS endpoints cannot be polled).
	sa.sa_handler = on_alarm;
	sigaction(SIGALRM, &sa, nullptr);
	ep0_ = open((dir_ + "/ep0").c_str(), O_RDWR | O_CLOEXEC);
	if (ep0_ < 0) {
		return -errno;
	}
	Descriptors d{};

	d.head.magic = htole32(FUNCTIONFS_DESCRIPTORS_MAGIC_V2);
	d.head.flags = htole32(FUNCTIONFS_HAS_FS_DESC | FUNCTIONFS_HAS_HS_DESC);
	d.head.length = htole32(sizeof(d));
	d.fs_count = htole32(3);
	d.hs_count = htole32(3);
	d.fs = speed(64);
	d.hs = speed(512);
	Strings s{};

	s.head.magic = htole32(FUNCTIONFS_STRINGS_MAGIC);
	s.head.length = htole32(sizeof(s));
	s.head.str_count = htole32(1);
	s.head.lang_count = htole32(1);
	s.lang = htole16(0x0409);
	std::snprintf(s.str, sizeof(s.str), "Lodestone phone");
	if (!write_all(ep0_, reinterpret_cast<std::uint8_t *>(&d), sizeof(d)) ||
	    !write_all(ep0_, reinterpret_cast<std::uint8_t *>(&s), sizeof(s))) {
		return -errno;
	}
	return 0;
}

int FfsPhone::run(std::uint64_t count, double rate, std::uint64_t end_us,
		  volatile std::sig_atomic_t &stop) noexcept
{
	std::uint64_t sent = 0, streams = 0, write_errors = 0;
	std::atomic<std::uint64_t> poses{0}, welcomes{0};
	int in = -1;
	std::atomic<int> out{-1};
	std::thread reader;
	std::atomic<bool> quit{false}, reader_done{true};
	std::uint32_t seq = 0;
	const std::uint64_t period = static_cast<std::uint64_t>(1e6 / (rate > 0 ? rate : 50));
	std::uint64_t next = 0;

	auto end_stream = [&]() {
		if (in >= 0) {
			close(in);
			in = -1;
		}
		quit = true;
		if (reader.joinable()) {
			// A blocked read() returns EINTR on SIGALRM; repeat in case it was not yet
			// blocked when the first one came.
			while (!reader_done) {
				pthread_kill(reader.native_handle(), SIGALRM);
				std::this_thread::sleep_for(std::chrono::milliseconds(5));
			}
			reader.join();
		}
		int o = out.exchange(-1);

		if (o >= 0) {
			close(o);
		}
	};
	auto send = [&](ls_envelope &env) {
		std::uint8_t fr[LS_FRAME_MAX_LEN];
		std::size_t len = 0;

		env.seq = ++seq;
		if (ls_msg_frame(&env, fr, sizeof(fr), &len) != 0 || !write_all(in, fr, len)) {
			write_errors++;
			end_stream();
			return false;
		}
		return true;
	};
	while (!stop && mono_us() < end_us && sent < count) {
		pollfd p{ep0_, POLLIN, 0};

		if (::poll(&p, 1, in >= 0 ? 0 : 50) > 0) {
			usb_functionfs_event ev{};

			if (::read(ep0_, &ev, sizeof(ev)) == sizeof(ev)) {
				if (ev.type == FUNCTIONFS_ENABLE && in < 0) {
					in = open((dir_ + "/ep1").c_str(), O_WRONLY | O_CLOEXEC);
					int o = open((dir_ + "/ep2").c_str(), O_RDONLY | O_CLOEXEC);

					out = o;
					streams++;
					seq = 0;
					quit = false;
					reader_done = false;
					reader = std::thread([&, o]() {
						ls_frame_decoder dec;
						std::uint8_t buf[4096];

						ls_frame_decoder_init(&dec);
						for (;;) {
							ssize_t n =
								o >= 0 ? ::read(o, buf, sizeof(buf))
								       : -1;

							if (n <= 0 && errno == EINTR && !quit) {
								continue;
							}
							if (n <= 0) {
								reader_done = true;
								return;
							}
							const std::uint8_t *q = buf;
							auto left = static_cast<std::size_t>(n);

							for (;;) {
								std::size_t used = 0;
								ls_frame f;
								int e = ls_frame_decoder_feed(
									&dec, q, left, &used, &f);
								ls_envelope env;

								q += used;
								left -= used;
								if (e == LS_FRAME_NEED_MORE) {
									break;
								}
								if (e != LS_FRAME_OK ||
								    ls_msg_decode(f.payload, f.len,
										  &env) != 0) {
									continue;
								}
								poses +=
									env.which_body ==
									lodestone_v1_Envelope_pose_tag;
								welcomes +=
									env.which_body ==
									lodestone_v1_Envelope_welcome_tag;
							}
						}
					});
					ls_envelope h{};

					h.which_body = lodestone_v1_Envelope_hello_tag;
					h.body.hello.protocol_version = 1;
					std::snprintf(h.body.hello.device_id,
						      sizeof(h.body.hello.device_id), "%s",
						      device_.c_str());
					std::snprintf(h.body.hello.token,
						      sizeof(h.body.hello.token), "%s",
						      token_.c_str());
					h.body.hello.capabilities = 1 | 2 | 4 | 16;
					std::snprintf(h.body.hello.software,
						      sizeof(h.body.hello.software),
						      "lodestone-usb-phone/0.1.0");
					if (in < 0 || o < 0 || !send(h)) {
						end_stream();
					}
					next = mono_us();
				} else if (ev.type == FUNCTIONFS_DISABLE ||
					   ev.type == FUNCTIONFS_UNBIND) {
					end_stream();
				}
			}
		}
		if (in < 0 || mono_us() < next) {
			if (in >= 0) {
				std::this_thread::sleep_for(std::chrono::microseconds(
					std::min<std::uint64_t>(next - mono_us(), 20000)));
			}
			continue;
		}
		next += period;
		ls_envelope v{};

		v.sent_us = mono_us();
		v.which_body = lodestone_v1_Envelope_vio_tag;
		v.body.vio.time_us = v.sent_us;
		v.body.vio.has_position = true;
		v.body.vio.position.x = static_cast<float>(sent) * 0.01f; // walking along x
		v.body.vio.has_orientation = true;
		v.body.vio.orientation.w = 1.0f;
		v.body.vio.tracking = lodestone_v1_TrackingState_TRACKING_NORMAL;
		if (send(v)) {
			sent++;
		}
	}
	// Give the host a moment to answer the last samples.
	std::this_thread::sleep_for(std::chrono::milliseconds(300));
	end_stream();
	std::printf("{\"sent_vio\": %llu, \"streams\": %llu, \"write_errors\": %llu, \"poses\": "
		    "%llu, \"welcomes\": %llu}\n",
		    (unsigned long long)sent, (unsigned long long)streams,
		    (unsigned long long)write_errors, (unsigned long long)poses.load(),
		    (unsigned long long)welcomes.load());
	return sent >= count ? 0 : 1;
}

} // namespace lodestone::transport
