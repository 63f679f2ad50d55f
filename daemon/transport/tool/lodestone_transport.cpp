// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone-transport: the hardware transports on their own, to exercise them on a bench, in
// the VM rig (test/vm/) and in HIL scripts (test/hil/) before they are wired into lodestoned.
//
//   lodestone-transport hid [--vid V] [--pid P] [--path /dev/hidrawN] [--count N] [--seconds S]
//   lodestone-transport usb [--vid V] [--pid P] [--count N] [--seconds S] [--answer]
//                           [--connect HOST:PORT]
//   lodestone-transport usb-phone --ffs DIR [--count N] [--rate HZ] [--seconds S]
//                           [--device-id ID] [--token TOKEN]
//   lodestone-transport can-gateway --interface IF [--beacons ID,...] [--config ID:VERSION[:TXD]]
//                           [--seconds S] [--until-acked] [--count N]
//   lodestone-transport can-beacon --interface IF --id N [--seconds S]
//   lodestone-transport ble --adapter hciN --tag ADDR [--count N] [--seconds S]
//                           [--write-config VERSION:SLOT:COUNT]
//
// Each prints one JSON line of counters at exit (and can-gateway one line per health
// message); exit status 0 when the goal (--count, --until-acked) was met or --seconds ran out
// without one, 1 when a goal was set and not met, 2 on bad usage. ble's "config_write" is 0
// when --write-config was written and read back, a negative errno when that failed, and 1 when
// it was not tried (no --write-config, or no connection).
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <poll.h>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

#include "ls_frame.h"
#include "ls_link.h"
#include "ls_msg.h"
#include "transport/ble.hpp"
#include "transport/can.hpp"
#include "transport/ffs.hpp"
#include "transport/hid.hpp"
#include "transport/usb.hpp"

extern "C" {
#include "can_backbone.h"
#include "log.h"
}

using namespace lodestone::transport;

namespace
{

volatile std::sig_atomic_t g_stop = 0;

void on_signal(int)
{
	g_stop = 1;
}

std::uint64_t now_us()
{
	return static_cast<std::uint64_t>(
		std::chrono::duration_cast<std::chrono::microseconds>(
			std::chrono::steady_clock::now().time_since_epoch())
			.count());
}

struct Args {
	std::vector<std::string> v;
	std::size_t i = 2;
	bool has(const char *name)
	{
		for (std::size_t k = 2; k < v.size(); k++) {
			if (v[k] == name) {
				return true;
			}
		}
		return false;
	}
	const char *get(const char *name)
	{
		for (std::size_t k = 2; k + 1 < v.size(); k++) {
			if (v[k] == name) {
				return v[k + 1].c_str();
			}
		}
		return nullptr;
	}
	double num(const char *name, double dflt)
	{
		const char *s = get(name);

		return s ? std::strtod(s, nullptr) : dflt;
	}
};

// "A:B:C": up to @p n unsigned decimal fields into @p v. @return how many were read; -1 when
// the text is not that (a field that is not a number, or something after the last one)
int parse_fields(const char *s, unsigned *v, int n)
{
	int k = 0;

	while (k < n && *s != '\0') {
		char *e = nullptr;

		errno = 0;
		const unsigned long x = std::strtoul(s, &e, 10);

		if (e == s || errno != 0 || x > 0xFFFFFFFFul) {
			return -1;
		}
		v[k++] = static_cast<unsigned>(x);
		s = e;
		if (*s == ':') {
			s++;
		} else if (*s != '\0') {
			return -1;
		}
	}
	return *s == '\0' ? k : -1;
}

int usage()
{
	std::fprintf(stderr,
		     "usage: lodestone-transport hid|usb|usb-phone|can-gateway|can-beacon|ble "
		     "[options] (see the source header or hw/README.md)\n");
	return 2;
}

// ---- hid -------------------------------------------------------------------------------

int cmd_hid(Args &a)
{
	HidTagOptions o;

	o.vid = static_cast<std::uint16_t>(a.num("--vid", o.vid));
	o.pid = static_cast<std::uint16_t>(a.num("--pid", o.pid));
	if (const char *p = a.get("--path")) {
		o.path = p;
	}
	const auto count = static_cast<std::uint64_t>(a.num("--count", 0));
	const std::uint64_t end =
		now_us() + static_cast<std::uint64_t>(a.num("--seconds", 10) * 1e6);
	HidTag tag(o);
	std::uint64_t ranges = 0, hellos = 0, min_mm = UINT64_MAX, max_mm = 0;

	while (!g_stop && now_us() < end && (count == 0 || ranges < count)) {
		ls_envelope env;

		if (!tag.read(env, 100, now_us())) {
			continue;
		}
		if (env.which_body == lodestone_v1_Envelope_range_tag) {
			ranges++;
			auto mm = static_cast<std::uint64_t>(std::abs(env.body.range.range_mm));

			min_mm = std::min(min_mm, mm);
			max_mm = std::max(max_mm, mm);
		} else if (env.which_body == lodestone_v1_Envelope_hello_tag) {
			hellos++;
		}
	}
	const HidTagStats &s = tag.stats();

	std::printf("{\"ranges\": %llu, \"hellos\": %llu, \"range_min_mm\": %llu, "
		    "\"range_max_mm\": %llu, \"reports\": %llu, \"short\": %llu, \"oversize\": "
		    "%llu, \"bad_length\": %llu, \"malformed\": %llu, \"duplicate\": %llu, "
		    "\"out_of_order\": %llu, \"lost\": %llu, \"opens\": %llu, \"unplugs\": %llu}\n",
		    (unsigned long long)ranges, (unsigned long long)hellos,
		    (unsigned long long)(ranges ? min_mm : 0), (unsigned long long)max_mm,
		    (unsigned long long)s.reports, (unsigned long long)s.short_reports,
		    (unsigned long long)s.oversize, (unsigned long long)s.bad_length,
		    (unsigned long long)s.malformed, (unsigned long long)s.duplicate,
		    (unsigned long long)s.out_of_order, (unsigned long long)s.lost,
		    (unsigned long long)s.opens, (unsigned long long)s.unplugs);
	return count != 0 && ranges < count ? 1 : 0;
}

// ---- usb (gateway side) -------------------------------------------------------------------

int cmd_usb(Args &a)
{
	UsbPhoneOptions o;

	o.vid = static_cast<std::uint16_t>(a.num("--vid", 0));
	o.pid = static_cast<std::uint16_t>(a.num("--pid", 0));
	const auto count = static_cast<std::uint64_t>(a.num("--count", 0));
	const std::uint64_t end =
		now_us() + static_cast<std::uint64_t>(a.num("--seconds", 10) * 1e6);
	const bool answer = a.has("--answer");
	UsbPhone phone(o);

	if (const char *d = a.get("--connect")) {
		UsbBridge bridge(phone, d);

		while (!g_stop && now_us() < end) {
			bridge.pump(50, now_us());
		}
		const UsbBridgeStats &b = bridge.stats();

		std::printf("{\"connections\": %llu, \"to_daemon\": %llu, \"to_phone\": %llu, "
			    "\"opens\": %llu, \"unplugs\": %llu}\n",
			    (unsigned long long)b.connections, (unsigned long long)b.to_daemon,
			    (unsigned long long)b.to_phone, (unsigned long long)phone.stats().opens,
			    (unsigned long long)phone.stats().unplugs);
		return 0;
	}
	static ls_frame_decoder dec;
	ls_seq seq{};
	std::uint64_t vio = 0, hello = 0, other = 0, answered = 0, conn = 0;

	ls_frame_decoder_init(&dec);
	while (!g_stop && now_us() < end && (count == 0 || vio < count)) {
		std::uint8_t buf[16384];
		std::size_t n = phone.read(buf, sizeof(buf), 50, now_us());

		if (phone.connection() != conn) {
			// A new connection: a new stream (the decoder drops any half frame).
			conn = phone.connection();
			ls_frame_decoder_init(&dec);
			ls_seq_restart(&seq);
		}
		const std::uint8_t *p = buf;

		for (;;) {
			std::size_t used = 0;
			ls_frame f;
			int ev = ls_frame_decoder_feed(&dec, p, n, &used, &f);

			p += used;
			n -= used;
			if (ev == LS_FRAME_NEED_MORE) {
				break;
			}
			ls_envelope env;

			if (ev != LS_FRAME_OK || ls_msg_decode(f.payload, f.len, &env) != 0 ||
			    ls_seq_check(&seq, env.seq) < 0) {
				continue;
			}
			if (env.which_body == lodestone_v1_Envelope_vio_tag) {
				vio++;
			} else if (env.which_body == lodestone_v1_Envelope_hello_tag) {
				hello++;
			} else {
				other++;
			}
			if (!answer) {
				continue;
			}
			// Answer as a daemon would: Welcome to Hello, a pose per VIO sample.
			ls_envelope out{};
			std::uint8_t fr[LS_FRAME_MAX_LEN];
			std::size_t len = 0;

			out.seq = static_cast<std::uint32_t>(++answered);
			if (env.which_body == lodestone_v1_Envelope_hello_tag) {
				out.which_body = lodestone_v1_Envelope_welcome_tag;
				out.body.welcome.protocol_version = 1;
				std::snprintf(out.body.welcome.server,
					      sizeof(out.body.welcome.server),
					      "lodestone-transport");
			} else if (env.which_body == lodestone_v1_Envelope_vio_tag) {
				out.which_body = lodestone_v1_Envelope_pose_tag;
				out.body.pose.time_us = env.body.vio.time_us;
				out.body.pose.has_position = true;
				out.body.pose.position = env.body.vio.position;
			} else {
				continue;
			}
			if (ls_msg_frame(&out, fr, sizeof(fr), &len) == 0) {
				(void)phone.write(fr, len);
			}
		}
	}
	const UsbPhoneStats &s = phone.stats();

	std::printf("{\"vio\": %llu, \"hello\": %llu, \"other\": %llu, \"answered\": %llu, "
		    "\"bad_frames\": %llu, \"lost\": %llu, \"opens\": %llu, \"unplugs\": %llu, "
		    "\"bytes_in\": %llu, \"write_timeouts\": %llu}\n",
		    (unsigned long long)vio, (unsigned long long)hello, (unsigned long long)other,
		    (unsigned long long)answered,
		    (unsigned long long)dec.stats.bad_header +
			    (unsigned long long)dec.stats.bad_payload +
			    (unsigned long long)dec.stats.truncated,
		    (unsigned long long)seq.lost, (unsigned long long)s.opens,
		    (unsigned long long)s.unplugs, (unsigned long long)s.bytes_in,
		    (unsigned long long)s.write_timeouts);
	return count != 0 && vio < count ? 1 : 0;
}

// ---- usb-phone (device side, FunctionFS) -----------------------------------------------------

int cmd_usb_phone(Args &a)
{
	const char *dir = a.get("--ffs");

	if (dir == nullptr) {
		return usage();
	}
	const auto count = static_cast<std::uint64_t>(a.num("--count", 100));
	const double rate = a.num("--rate", 50);
	const std::uint64_t end =
		now_us() + static_cast<std::uint64_t>(a.num("--seconds", 20) * 1e6);
	FfsPhone ffs(dir);
	if (a.get("--device-id") || a.get("--token")) {
		ffs.set_identity(a.get("--device-id") ? a.get("--device-id") : "phone-usb",
				 a.get("--token") ? a.get("--token") : "");
	}
	int r = ffs.start();

	if (r != 0) {
		std::fprintf(stderr, "lodestone-transport: %s: %s\n", dir, std::strerror(-r));
		return 1;
	}
	std::printf("{\"ready\": true}\n");
	std::fflush(stdout);
	return ffs.run(count, rate, end, g_stop);
}

// ---- can ------------------------------------------------------------------------------------

int cmd_can_gateway(Args &a)
{
	CanGatewayOptions o;
	const char *ifn = a.get("--interface");

	if (ifn == nullptr) {
		return usage();
	}
	o.interface = ifn;
	if (const char *b = a.get("--beacons")) {
		for (const char *p = b; *p;) {
			char *e;
			long id = std::strtol(p, &e, 0);

			o.beacons.push_back(static_cast<std::uint32_t>(id));
			p = *e == ',' ? e + 1 : e;
			if (e == p && *e != '\0') {
				return usage();
			}
		}
	}
	CanGateway gw(o);
	const std::uint64_t t0 = now_us();
	const std::uint64_t end = t0 + static_cast<std::uint64_t>(a.num("--seconds", 10) * 1e6);
	const bool until_acked = a.has("--until-acked");
	const auto count = static_cast<std::uint64_t>(a.num("--count", 0));
	bool pushed = false;
	lodestone_v1_BeaconConfig cfg{};

	if (const char *c = a.get("--config")) {
		unsigned f[3] = {0, 0, 0};

		if (parse_fields(c, f, 3) < 2) {
			return usage();
		}
		cfg.id = f[0];
		cfg.config_version = f[1];
		cfg.tx_antenna_delay = f[2];
	}
	CanBus last = CanBus::down;

	while (!g_stop && now_us() < end) {
		for (std::uint32_t id : gw.poll(100, now_us())) {
			const BeaconState &b = gw.beacons().at(id);

			std::printf("{\"beacon\": %u, \"status\": \"%s\", \"uptime_ms\": %llu, "
				    "\"attempts\": %u, \"config_version\": %u}\n",
				    id, gw.status(id, now_us()).c_str(),
				    (unsigned long long)b.health.uptime_ms, b.health.attempts,
				    b.health.config_version);
		}
		if (gw.bus() != last) {
			last = gw.bus();
			std::printf("{\"bus\": \"%s\"}\n", last == CanBus::up        ? "up"
							   : last == CanBus::bus_off ? "bus-off"
										     : "down");
		}
		std::fflush(stdout);
		if (cfg.id != 0 && !pushed && !gw.beacons().empty() &&
		    gw.status(cfg.id, now_us()) != "never") {
			gw.push_config(cfg, now_us());
			pushed = true;
		}
		if (until_acked && pushed && gw.status(cfg.id, now_us()) == "ok") {
			break;
		}
		if (count != 0 && gw.stats().healths >= count) {
			break;
		}
	}
	const CanGatewayStats &s = gw.stats();

	std::printf("{\"healths\": %llu, \"configs_sent\": %llu, \"configs_acked\": %llu, "
		    "\"bus_off\": %llu, \"link_down\": %llu, \"reopens\": %llu, \"malformed\": "
		    "%llu, \"discovered\": %llu}\n",
		    (unsigned long long)s.healths, (unsigned long long)s.configs_sent,
		    (unsigned long long)s.configs_acked, (unsigned long long)s.bus_off,
		    (unsigned long long)s.link_down, (unsigned long long)s.reopens,
		    (unsigned long long)s.malformed, (unsigned long long)s.discovered);
	if (until_acked) {
		return s.configs_acked > 0 ? 0 : 1;
	}
	return count != 0 && s.healths < count ? 1 : 0;
}

struct FakeBeacon {
	std::uint32_t version = 0, tx_delay = 0;
	std::uint64_t t0 = 0, polls = 0;
};

void fake_health(void *ctx, lodestone_v1_BeaconHealth *h, uint64_t now)
{
	auto *b = static_cast<FakeBeacon *>(ctx);

	h->uptime_ms = (now - b->t0) / 1000u;
	h->attempts = static_cast<std::uint32_t>(++b->polls);
	h->successes = h->attempts;
	h->config_version = b->version;
}

int fake_config(void *ctx, const lodestone_v1_BeaconConfig *c)
{
	auto *b = static_cast<FakeBeacon *>(ctx);

	b->version = c->config_version;
	b->tx_delay = c->tx_antenna_delay;
	return 0;
}

int cmd_can_beacon(Args &a)
{
	const char *ifn = a.get("--interface");
	const auto id = static_cast<std::uint32_t>(a.num("--id", 0));

	if (ifn == nullptr || id == 0) {
		return usage();
	}
	static struct can_backbone cb;
	static struct lg log;
	FakeBeacon fb;

	fb.t0 = now_us();
	lg_init(&log, STDERR_FILENO, LG_INFO, "can-beacon");
	if (can_backbone_open(&cb, ifn, id, static_cast<std::uint32_t>(a.num("--period-ms", 200)),
			      fake_health, fake_config, &fb, &log) != 0) {
		return usage();
	}
	const std::uint64_t end =
		now_us() + static_cast<std::uint64_t>(a.num("--seconds", 10) * 1e6);

	while (!g_stop && now_us() < end) {
		pollfd p[2];
		int n = can_backbone_pollfds(&cb, p, 2);

		can_backbone_service(&cb, now_us());
		::poll(p, static_cast<nfds_t>(n), 20);
	}
	std::printf(
		"{\"health_sent\": %llu, \"configs\": %llu, \"config_version\": %u, "
		"\"tx_delay\": %u, \"send_errors\": %llu, \"bus_off\": %llu, \"opens\": %llu}\n",
		(unsigned long long)cb.stats.health_sent, (unsigned long long)cb.stats.configs,
		fb.version, fb.tx_delay, (unsigned long long)cb.stats.send_errors,
		(unsigned long long)cb.stats.bus_off, (unsigned long long)cb.stats.opens);
	can_backbone_close(&cb);
	return 0;
}

// ---- ble ------------------------------------------------------------------------------------

int cmd_ble(Args &a)
{
	BleTagOptions o;

	if (const char *ad = a.get("--adapter")) {
		o.adapter = ad;
	}
	if (const char *t = a.get("--tag")) {
		o.tag = t;
	}
	if (o.tag.empty()) {
		return usage();
	}
	const auto count = static_cast<std::uint64_t>(a.num("--count", 0));
	const std::uint64_t end =
		now_us() + static_cast<std::uint64_t>(a.num("--seconds", 10) * 1e6);
	BleTag tag(o);
	std::uint64_t ranges = 0, hellos = 0;
	int config_write = 1;

	while (!g_stop && now_us() < end && (count == 0 || ranges < count)) {
		ls_envelope env;

		if (tag.read(env, 100, now_us())) {
			ranges += env.which_body == lodestone_v1_Envelope_range_tag;
			hellos += env.which_body == lodestone_v1_Envelope_hello_tag;
		}
		if (tag.connected() && config_write == 1 && a.get("--write-config")) {
			lodestone_v1_BeaconConfig c{}, back{};
			unsigned f[3] = {0, 0, 0};

			if (parse_fields(a.get("--write-config"), f, 3) < 1) {
				return usage();
			}
			c.config_version = f[0];
			c.tdma_slot = f[1];
			c.tdma_slot_count = f[2];
			config_write = tag.write_config(c, 2000);
			if (config_write == 0 && tag.read_config(back, 2000) == 0 &&
			    back.config_version != f[0]) {
				config_write = -EIO;
			}
		}
	}
	const BleTagStats &s = tag.stats();

	std::printf(
		"{\"ranges\": %llu, \"hellos\": %llu, \"mtu\": %u, \"notifications\": %llu, "
		"\"short\": %llu, \"oversize\": %llu, \"malformed\": %llu, \"duplicate\": %llu, "
		"\"out_of_order\": %llu, \"lost\": %llu, \"connects\": %llu, \"disconnects\": "
		"%llu, \"connect_failures\": %llu, \"connect_error\": %d, \"config_write\": %d}\n",
		(unsigned long long)ranges, (unsigned long long)hellos, tag.mtu(),
		(unsigned long long)s.notifications, (unsigned long long)s.short_pdus,
		(unsigned long long)s.oversize, (unsigned long long)s.malformed,
		(unsigned long long)s.duplicate, (unsigned long long)s.out_of_order,
		(unsigned long long)s.lost, (unsigned long long)s.connects,
		(unsigned long long)s.disconnects, (unsigned long long)s.connect_failures,
		s.last_connect_error, config_write);
	const bool write_missed = a.get("--write-config") != nullptr && config_write != 0;

	return (count != 0 && ranges < count) || write_missed ? 1 : 0;
}

} // namespace

int main(int argc, char **argv)
{
	Args a;

	a.v.assign(argv, argv + argc);
	if (argc < 2) {
		return usage();
	}
	std::signal(SIGTERM, on_signal);
	std::signal(SIGINT, on_signal);
	std::signal(SIGPIPE, SIG_IGN);
	const std::string cmd = argv[1];

	try {
		if (cmd == "hid") {
			return cmd_hid(a);
		}
		if (cmd == "usb") {
			return cmd_usb(a);
		}
		if (cmd == "usb-phone") {
			return cmd_usb_phone(a);
		}
		if (cmd == "can-gateway") {
			return cmd_can_gateway(a);
		}
		if (cmd == "can-beacon") {
			return cmd_can_beacon(a);
		}
		if (cmd == "ble") {
			return cmd_ble(a);
		}
	} catch (const std::exception &e) {
		std::fprintf(stderr, "lodestone-transport: %s\n", e.what());
		return 1;
	}
	return usage();
}
