// SPDX-License-Identifier: BSD-3-Clause
#include "service/hw_links.hpp"

#include <cstdio>
#include <cstring>
#include <time.h>

#include "service/log.hpp"
#include "transport/can.hpp"
#include "transport/hid.hpp"
#include "transport/usb.hpp"

namespace lodestone::service
{

namespace
{

std::uint64_t mono_us()
{
	timespec ts{};
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return static_cast<std::uint64_t>(ts.tv_sec) * 1000000u +
	       static_cast<std::uint64_t>(ts.tv_nsec) / 1000u;
}

unsigned long long u(std::uint64_t v)
{
	return static_cast<unsigned long long>(v);
}

const char *bus_name(transport::CanBus b)
{
	switch (b) {
	case transport::CanBus::up:
		return "up";
	case transport::CanBus::bus_off:
		return "bus-off";
	default:
		return "down";
	}
}

// FNV-1a over the fields a beacon applies: a new version whenever one of them changes.
std::uint32_t config_hash(const lodestone_v1_BeaconConfig &c)
{
	std::uint32_t h = 2166136261u;
	auto mix = [&h](std::uint32_t v) {
		for (int i = 0; i < 4; i++) {
			h ^= (v >> (8 * i)) & 0xFFu;
			h *= 16777619u;
		}
	};
	auto mixf = [&mix](float f) {
		std::uint32_t v = 0;
		static_assert(sizeof(v) == sizeof(f));
		std::memcpy(&v, &f, sizeof(v));
		mix(v);
	};
	mix(c.id);
	mixf(c.position.x);
	mixf(c.position.y);
	mixf(c.position.z);
	mix(c.tx_antenna_delay);
	mix(c.rx_antenna_delay);
	mix(c.tdma_slot);
	mix(c.tdma_slot_count);
	mix(c.tdma_slot_us);
	mix(c.channel);
	return h == 0 ? 1 : h;
}

} // namespace

std::vector<lodestone_v1_BeaconConfig>
beacon_configs(const std::vector<lodestone_v1_BeaconInfo> &all, std::uint32_t default_delay,
	       std::uint32_t slot_us, std::uint32_t channel)
{
	bool any_slot = false;
	for (const auto &b : all) {
		any_slot = any_slot || b.tdma_slot != 0;
	}
	std::vector<lodestone_v1_BeaconConfig> v;
	std::uint32_t k = 0;
	for (const auto &b : all) {
		lodestone_v1_BeaconConfig c{};
		c.id = b.id;
		c.has_position = b.has_position;
		c.position = b.position;
		c.tx_antenna_delay = b.tx_antenna_delay ? b.tx_antenna_delay : default_delay;
		c.rx_antenna_delay = b.rx_antenna_delay ? b.rx_antenna_delay : default_delay;
		c.tdma_slot = any_slot ? b.tdma_slot : k;
		c.tdma_slot_count = static_cast<std::uint32_t>(all.size());
		c.tdma_slot_us = slot_us;
		c.channel = channel;
		c.config_version = config_hash(c);
		v.push_back(c);
		k++;
	}
	return v;
}

HwLinks::HwLinks(const HwLinksOptions &o, RangeFn on_range, HealthFn on_health)
    : o_(o), on_range_(std::move(on_range)), on_health_(std::move(on_health))
{
	// Construct the transports here so that an init failure is a start-up error.
	if (o_.usb_bridge) {
		threads_.emplace_back([this] { run_usb(); });
	}
	if (o_.hid) {
		threads_.emplace_back([this] { run_hid(); });
	}
	if (!o_.can_interface.empty()) {
		threads_.emplace_back([this] { run_can(); });
	}
}

HwLinks::~HwLinks()
{
	stop_ = true;
	for (auto &t : threads_) {
		t.join();
	}
}

void HwLinks::push_configs(std::vector<lodestone_v1_BeaconConfig> c)
{
	std::lock_guard<std::mutex> lk(mu_);
	configs_ = std::move(c);
	configs_new_ = true;
}

std::string HwLinks::stats_json() const
{
	std::lock_guard<std::mutex> lk(mu_);
	std::string s = "{";
	for (const std::string *j : {&usb_json_, &hid_json_, &can_json_}) {
		if (!j->empty()) {
			s += (s.size() > 1 ? ", " : "") + *j;
		}
	}
	return s + "}";
}

void HwLinks::run_usb()
{
	try {
		transport::UsbPhoneOptions po;
		po.vid = o_.usb_vid;
		po.pid = o_.usb_pid;
		transport::UsbPhone phone(po);
		transport::UsbBridge bridge(phone, o_.daemon);
		std::uint64_t opens = 0, unplugs = 0;
		while (!stop_) {
			bridge.pump(100, mono_us());
			const auto &p = phone.stats();
			const auto &b = bridge.stats();
			if (p.opens != opens) {
				log(Level::info, "usb: phone at %s (connection %llu)",
				    phone.where().c_str(), u(p.opens));
			}
			if (p.unplugs != unplugs) {
				log(Level::info, "usb: phone gone (unplugged or reset)");
			}
			opens = p.opens;
			unplugs = p.unplugs;
			char j[512];
			std::snprintf(
				j, sizeof(j),
				"\"usb\": {\"connected\": %s, \"opens\": %llu, \"unplugs\": %llu, "
				"\"transfer_errors\": %llu, \"write_timeouts\": %llu, "
				"\"connections\": %llu, \"connect_failures\": %llu, "
				"\"to_daemon\": %llu, \"to_phone\": %llu, \"daemon_closed\": %llu}",
				phone.connected() ? "true" : "false", u(p.opens), u(p.unplugs),
				u(p.transfer_errors), u(p.write_timeouts), u(b.connections),
				u(b.connect_failures), u(b.to_daemon), u(b.to_phone),
				u(b.daemon_closed));
			std::lock_guard<std::mutex> lk(mu_);
			usb_json_ = j;
		}
	} catch (const std::exception &e) {
		log(Level::error, "usb: %s (the USB phone bridge is off)", e.what());
	}
}

void HwLinks::run_hid()
{
	try {
		transport::HidTagOptions ho;
		ho.vid = o_.hid_vid;
		ho.pid = o_.hid_pid;
		ho.path = o_.hid_path;
		transport::HidTag tag(ho);
		std::uint64_t opens = 0, unplugs = 0, ranges = 0;
		while (!stop_) {
			ls_envelope env{};
			if (tag.read(env, 100, mono_us()) &&
			    env.which_body == lodestone_v1_Envelope_range_tag) {
				ranges++;
				on_range_(env.body.range);
			}
			const auto &s = tag.stats();
			if (s.opens != opens) {
				log(Level::info, "hid: tag at %s", tag.path().c_str());
			}
			if (s.unplugs != unplugs) {
				log(Level::info, "hid: tag gone (unplugged)");
			}
			opens = s.opens;
			unplugs = s.unplugs;
			char j[512];
			std::snprintf(
				j, sizeof(j),
				"\"hid\": {\"connected\": %s, \"ranges\": %llu, \"reports\": %llu, "
				"\"short\": %llu, \"oversize\": %llu, \"bad_length\": %llu, "
				"\"malformed\": %llu, \"duplicate\": %llu, \"out_of_order\": %llu, "
				"\"lost\": %llu, \"opens\": %llu, \"unplugs\": %llu}",
				tag.connected() ? "true" : "false", u(ranges), u(s.reports),
				u(s.short_reports), u(s.oversize), u(s.bad_length), u(s.malformed),
				u(s.duplicate), u(s.out_of_order), u(s.lost), u(s.opens),
				u(s.unplugs));
			std::lock_guard<std::mutex> lk(mu_);
			hid_json_ = j;
		}
	} catch (const std::exception &e) {
		log(Level::error, "hid: %s (the HID tag reader is off)", e.what());
	}
}

void HwLinks::run_can()
{
	try {
		run_can_loop();
	} catch (const std::exception &e) {
		log(Level::error, "can: %s (the CAN gateway is off)", e.what());
	}
}

void HwLinks::run_can_loop()
{
	transport::CanGatewayOptions co;
	co.interface = o_.can_interface;
	co.discover = o_.can_discover;
	transport::CanGateway gw(co);
	transport::CanBus last = transport::CanBus::down;
	bool first = true;
	std::uint64_t acked = 0;
	std::vector<lodestone_v1_BeaconConfig> want; // the store's, as last handed over
	while (!stop_) {
		const std::uint64_t now = mono_us();
		{
			std::lock_guard<std::mutex> lk(mu_);
			if (configs_new_) {
				want = configs_;
				configs_new_ = false;
			}
		}
		for (const auto &c : want) {
			const auto it = gw.beacons().find(c.id);
			const bool heard = it != gw.beacons().end() && it->second.have_health;
			// With discovery, only to beacons heard on the bus (one that is not there, a
			// TCP-connected one say, would fail every resend); without, to every one.
			if (o_.can_discover && !heard) {
				continue;
			}
			// applied (its health echoes the version), or on its way (the gateway resends)
			if (heard && it->second.health.config_version == c.config_version) {
				continue;
			}
			if (it != gw.beacons().end() && it->second.config_pending &&
			    it->second.config.config_version == c.config_version) {
				continue;
			}
			gw.push_config(c, now);
		}
		for (std::uint32_t id : gw.poll(100, now)) {
			const auto it = gw.beacons().find(id);
			if (it != gw.beacons().end() && it->second.have_health) {
				on_health_(it->second.health);
			}
		}
		const auto &s = gw.stats();
		if (first || gw.bus() != last) {
			log(gw.bus() == transport::CanBus::up ? Level::info : Level::error,
			    "can: %s is %s (bus-off %llu, link down %llu, reopens %llu)",
			    o_.can_interface.c_str(), bus_name(gw.bus()), u(s.bus_off),
			    u(s.link_down), u(s.reopens));
		}
		if (s.configs_acked != acked) {
			log(Level::info, "can: %llu beacon configuration(s) acknowledged",
			    u(s.configs_acked));
		}
		first = false;
		last = gw.bus();
		acked = s.configs_acked;
		std::string j;
		char b[640];
		std::snprintf(
			b, sizeof(b),
			"\"can\": {\"interface\": \"%s\", \"bus\": \"%s\", \"healths\": %llu, "
			"\"malformed\": %llu, \"configs_sent\": %llu, \"configs_acked\": %llu, "
			"\"send_errors\": %llu, \"bus_off\": %llu, \"bus_errors\": %llu, "
			"\"link_down\": %llu, \"reopens\": %llu, \"discovered\": %llu, "
			"\"beacons\": [",
			o_.can_interface.c_str(), bus_name(gw.bus()), u(s.healths), u(s.malformed),
			u(s.configs_sent), u(s.configs_acked), u(s.send_errors), u(s.bus_off),
			u(s.bus_errors), u(s.link_down), u(s.reopens), u(s.discovered));
		j = b;
		bool comma = false;
		for (const auto &[id, st] : gw.beacons()) {
			std::snprintf(
				b, sizeof(b),
				"%s{\"id\": %u, \"status\": \"%s\", \"age_ms\": %lld, "
				"\"healths\": %llu, \"config_version\": %u, "
				"\"config_pushed\": %u, \"uptime_ms\": %llu, \"attempts\": %u, "
				"\"successes\": %u, \"timeouts\": %u, \"rx_errors\": %u, "
				"\"resets\": %u}",
				comma ? ", " : "", id, gw.status(id, now).c_str(),
				st.have_health ? static_cast<long long>((now - st.health_us) / 1000)
					       : -1ll,
				u(st.healths), st.health.config_version, st.config.config_version,
				u(st.health.uptime_ms), st.health.attempts, st.health.successes,
				st.health.timeouts, st.health.rx_errors, st.health.resets);
			j += b;
			comma = true;
		}
		j += "]}";
		std::lock_guard<std::mutex> lk(mu_);
		can_json_ = std::move(j);
	}
}

} // namespace lodestone::service
